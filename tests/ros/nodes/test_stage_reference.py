"""The /stage node follows the reference its request carries (``trajectory``), not its scenario's: the whole
trajectory's length, its closed-form position and its feedforward; no trajectory runs the scenario's; a bad one
is refused naming the field; a batch with a bad field anywhere is refused whole, before any item runs."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
from ift_ros_msgs.msg import ExperimentRequest
from ift_ros_msgs.srv import RunExperiment, RunExperiments
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter

from ift_ros.core.model.reference import ReferenceSpec
from ift_ros.core.scenario import load_scenario
from ift_ros.core.tune.feedforward import feedforward_force
from ift_ros.ros import convert
from ift_ros.ros.nodes.controller import ControllerNode
from ift_ros.ros.nodes.stage import StageNode
from ift_ros.testing.graphs import InProcessGraph

pytestmark = pytest.mark.ros

SCENARIO = "wafer_stage_experimental"  # its own reference: point_to_point, 0.25 m/s
REQUESTED = ReferenceSpec("scan_and_return", 0.05, 2.0, 200.0, 0.05, lead_time_s=0.01, dwell_time_s=0.02)


@pytest.fixture
def graph(domain_id: int) -> Iterator[InProcessGraph]:
    with InProcessGraph(domain_id, [StageNode, ControllerNode], {"scenario": SCENARIO}) as g:
        yield g


def _run(graph: InProcessGraph, **fields: object) -> RunExperiment.Response:
    return graph.call(RunExperiment, "stage/run_experiment", RunExperiment.Request(**fields), timeout_s=60.0)


def test_the_stage_runs_the_requests_trajectory_whole(graph: InProcessGraph) -> None:
    resp = _run(graph, experiment_id=5, controller_version=1, trajectory=convert.reference_to_msg(REQUESTED))
    assert resp.success, resp.message
    trace = convert.trace_from_msg(resp.trace)
    profile = REQUESTED.profile()
    n = round(profile.duration_s / trace.ts_s) + 1
    assert len(trace) == n != round(load_scenario(SCENARIO).trajectory.duration_s / trace.ts_s) + 1
    t = np.arange(n, dtype=np.float64) * trace.ts_s
    np.testing.assert_allclose(trace.r_m, profile.sample(t).pos_m, rtol=0.0, atol=1e-12)
    controller = graph.node(StageNode).testbed.controller  # the set the controller node published
    np.testing.assert_allclose(trace.u_ff_n, feedforward_force(controller, profile, t), rtol=0.0, atol=1e-9)
    assert np.max(np.abs(trace.r_m)) > 0.9 * 0.05 * 0.05  # it moved


def test_lockstep_follows_the_requests_trajectory_too(graph: InProcessGraph) -> None:
    req = SetParameters.Request(parameters=[Parameter("loop_mode", value="lockstep").to_parameter_msg()])
    assert graph.call(SetParameters, "stage/set_parameters", req).results[0].successful
    resp = _run(
        graph, experiment_id=6, controller_version=1, duration_s=0.03, trajectory=convert.reference_to_msg(REQUESTED)
    )
    assert resp.success, resp.message
    trace = convert.trace_from_msg(resp.trace)
    np.testing.assert_allclose(trace.r_m, REQUESTED.profile().sample(trace.t_s).pos_m, rtol=0.0, atol=1e-12)


def test_no_trajectory_runs_the_scenarios(graph: InProcessGraph) -> None:
    resp = _run(graph, experiment_id=7, controller_version=1, signals=["t_s", "r_m"])
    assert resp.success, resp.message
    own = load_scenario(SCENARIO).trajectory
    t = np.asarray(resp.trace.t_s)
    assert len(t) == round(own.duration_s / float(resp.trace.ts_s)) + 1
    np.testing.assert_allclose(np.asarray(resp.trace.r_m), own.sample(t).pos_m, rtol=0.0, atol=1e-12)


def test_a_bad_trajectory_is_refused_naming_the_field_and_nothing_changes(graph: InProcessGraph) -> None:
    bad = convert.reference_to_msg(REQUESTED)
    bad.j_max_m_s3 = -5.0
    resp = _run(graph, experiment_id=8, controller_version=1, trajectory=bad)
    assert not resp.success and "trajectory.j_max_m_s3" in resp.message, resp.message
    assert len(resp.trace.t_s) == 0
    assert _run(graph, experiment_id=9, controller_version=1, duration_s=0.01).success


def test_a_batch_with_a_bad_field_anywhere_is_refused_before_any_item_runs(graph: InProcessGraph) -> None:
    stage = graph.node(StageNode)
    before = stage.health().values["last_experiment"]
    good = {"kind": "ift_I", "controller_version": 1, "duration_s": 0.01}
    items = [
        ExperimentRequest(experiment_id=20, **good),
        ExperimentRequest(experiment_id=21, **good, u_aux_from=0),
        ExperimentRequest(experiment_id=22, **{**good, "signals": ["bogus"]}),
    ]
    resp = graph.call(RunExperiments, "stage/run_experiments", RunExperiments.Request(experiments=items))
    assert not resp.success and len(resp.traces) == 0
    assert "experiment 22" in resp.message and "batch item 2" in resp.message and "signals" in resp.message
    assert stage.health().values["last_experiment"] == before  # experiments 20 and 21 never ran
    items[2].signals = []
    resp = graph.call(RunExperiments, "stage/run_experiments", RunExperiments.Request(experiments=items))
    assert resp.success and [int(t.experiment_id) for t in resp.traces] == [20, 21, 22], resp.message

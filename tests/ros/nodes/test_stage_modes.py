"""The /stage node: embedded and lockstep give the same trace; real-time pacing; requests it refuses; batches."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
from ift_ros_msgs.msg import ExperimentRequest
from ift_ros_msgs.srv import RunExperiment, RunExperiments
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter

from ift_ros.core.emulate.trace import TRACE_SIGNALS
from ift_ros.ros import convert
from ift_ros.ros.nodes.controller import ControllerNode
from ift_ros.ros.nodes.stage import StageNode
from ift_ros.testing.graphs import InProcessGraph

pytestmark = pytest.mark.ros


@pytest.fixture
def graph(domain_id: int) -> Iterator[InProcessGraph]:
    with InProcessGraph(domain_id, [StageNode, ControllerNode], {"scenario": "wafer_stage_experimental"}) as g:
        yield g


def _set_stage(graph: InProcessGraph, **values: object) -> None:
    req = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
    results = graph.call(SetParameters, "stage/set_parameters", req).results
    assert all(r.successful for r in results), [r.reason for r in results]


def _run(graph: InProcessGraph, **fields: object) -> RunExperiment.Response:
    resp = graph.call(RunExperiment, "stage/run_experiment", RunExperiment.Request(**fields), timeout_s=60.0)
    assert resp.success, resp.message
    return resp


def test_embedded_and_lockstep_give_the_same_trace(graph: InProcessGraph) -> None:
    """Experimental scenario: five notches, force ripple and cable force all in the per-sample arithmetic."""
    fields = {"experiment_id": 11, "kind": "nominal", "duration_s": 0.05, "controller_version": 1}
    embedded = convert.trace_from_msg(_run(graph, **fields).trace)
    _set_stage(graph, loop_mode="lockstep")
    resp = _run(graph, **fields)
    lockstep = convert.trace_from_msg(resp.trace)
    assert len(lockstep) == len(embedded) == 501
    for name in TRACE_SIGNALS:  # 1e-12 relative to each signal's largest magnitude
        a, b = getattr(embedded, name), getattr(lockstep, name)
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-12 * max(np.max(np.abs(a)), 1e-300), err_msg=name)
    assert np.any(embedded.u_fb_n != 0.0)
    rate = len(lockstep) / resp.wall_time_s
    print(f"lockstep: {rate:.0f} samples/s")
    assert rate > 200.0


def test_real_time_factor_one_paces_the_loop(graph: InProcessGraph) -> None:
    """Paced at real time: 1.2 s of samples take about 1.2 s. The band is generous (a loaded 2-core machine falls
    behind; an unpaced loop runs at > 200x real time, see the lockstep figure above)."""
    _set_stage(graph, real_time_factor=1.0)
    resp = _run(graph, experiment_id=3, duration_s=1.2)
    print(f"achieved real-time factor {resp.real_time_factor:.3f} over {resp.wall_time_s:.3f} s")
    assert 0.5 < resp.real_time_factor <= 1.2
    assert resp.wall_time_s >= 1.2 / 1.2


@pytest.mark.parametrize(
    ("fields", "match"),
    [({"u_aux_m": [1.0, 2.0]}, "u_aux_m"), ({"controller_version": 99}, "controller realisation 99")],
    ids=["u_aux-length", "missing-version"],
)
def test_bad_requests_are_refused_not_fatal(graph: InProcessGraph, fields: dict[str, object], match: str) -> None:
    _set_stage(graph, controller_timeout_s=0.5)
    resp = graph.call(RunExperiment, "stage/run_experiment", RunExperiment.Request(experiment_id=1, **fields))
    assert not resp.success and match in resp.message
    assert _run(graph, experiment_id=2, duration_s=0.01).success  # still serving


def test_bad_loop_mode_is_refused(graph: InProcessGraph) -> None:
    req = SetParameters.Request(parameters=[Parameter("loop_mode", value="async").to_parameter_msg()])
    result = graph.call(SetParameters, "stage/set_parameters", req).results[0]
    assert not result.successful and "loop_mode" in result.reason
    assert graph.node(StageNode).get_parameter("loop_mode").value == "embedded"


def test_the_stage_makes_the_identification_excitation_it_is_asked_for(graph: InProcessGraph) -> None:
    """An FRF request carries the excitation's numbers, not the signal: the stage's run equals one given the
    excitation sample for sample; a request that gives both, or a bad RMS, is refused and runs nothing."""
    from ift_ros.core.identify.frf import identification_excitation

    ts = 1e-4  # the scenario's sample time
    fields = {"experiment_id": 21, "kind": "frf", "duration_s": 0.2, "reference": False, "controller_version": 1}
    d = identification_excitation(21, duration_s=0.2, rms_m=1e-6, f_max_hz=4500.0, ts_s=ts)
    made = convert.trace_from_msg(_run(graph, **fields, excitation_rms_m=1e-6, excitation_f_max_hz=4500.0).trace)
    given = convert.trace_from_msg(_run(graph, **fields, u_aux_m=convert.to_array(d)).trace)
    assert len(made) == len(d) == 2001
    for name in TRACE_SIGNALS:
        np.testing.assert_array_equal(getattr(made, name), getattr(given, name), err_msg=name)
    assert np.any(made.y_m != 0.0)
    for bad, named in (
        ({"u_aux_m": convert.to_array(d), "excitation_rms_m": 1e-6, "excitation_f_max_hz": 4500.0}, "u_aux_m"),
        ({"excitation_rms_m": -1e-6, "excitation_f_max_hz": 4500.0}, "amplitude_m"),
        ({"excitation_rms_m": 1e-6, "excitation_f_max_hz": 6000.0}, "f_max_hz"),
    ):
        resp = graph.call(RunExperiment, "stage/run_experiment", RunExperiment.Request(**fields, **bad), timeout_s=60.0)
        assert not resp.success and named in resp.message, resp.message


def _batch(graph: InProcessGraph, *items: ExperimentRequest) -> RunExperiments.Response:
    req = RunExperiments.Request(experiments=list(items))
    return graph.call(RunExperiments, "stage/run_experiments", req, timeout_s=60.0)


@pytest.mark.parametrize("loop_mode", ["embedded", "lockstep"])
def test_a_batch_runs_its_experiments_in_order_as_single_requests_would(graph: InProcessGraph, loop_mode: str) -> None:
    """I, II taking I's error (``u_aux_from``) and III in one batch give the traces of three single requests, II
    given I's error, bit for bit (embedded: in the executor thread; lockstep: in a worker)."""
    _set_stage(graph, loop_mode=loop_mode)
    common = {"duration_s": 0.05, "controller_version": 1}
    resp = _batch(
        graph,
        ExperimentRequest(experiment_id=31, kind="ift_I", signals=["e_m", "y_m"], **common),
        ExperimentRequest(experiment_id=32, kind="ift_II", u_aux_from=0, **common),
        ExperimentRequest(experiment_id=33, kind="ift_III", signals=["y_m"], **common),
    )
    assert resp.success, resp.message
    assert [int(t.experiment_id) for t in resp.traces] == [31, 32, 33] and len(resp.wall_time_s) == 3
    e_i = convert.from_array(resp.traces[0].e_m)
    singles = [
        _run(graph, experiment_id=31, kind="ift_I", **common).trace,
        _run(graph, experiment_id=32, kind="ift_II", u_aux_m=convert.to_array(e_i), **common).trace,
        _run(graph, experiment_id=33, kind="ift_III", **common).trace,
    ]
    assert np.any(np.asarray(singles[1].u_aux_m) != 0.0)
    for name in TRACE_SIGNALS:  # II carries every signal; I and III only those asked for
        np.testing.assert_array_equal(getattr(resp.traces[1], name), getattr(singles[1], name), err_msg=name)
    np.testing.assert_array_equal(resp.traces[0].y_m, singles[0].y_m)
    np.testing.assert_array_equal(resp.traces[2].y_m, singles[2].y_m)
    assert not len(resp.traces[0].r_m) and not len(resp.traces[2].e_m)
    telemetry = dict(zip(resp.published_topics, resp.published_counts, strict=True))
    assert set(telemetry) == {"/stage/telemetry", "/stage/trace"}  # summed over the three


def test_a_batch_refuses_a_bad_source_and_stops_at_the_first_failure(graph: InProcessGraph) -> None:
    _set_stage(graph, controller_timeout_s=0.5)
    one = {"duration_s": 0.01, "controller_version": 1}
    for items, named in (
        ((ExperimentRequest(experiment_id=1, u_aux_from=0, **one),), "u_aux_from"),  # no earlier one
        (
            (
                ExperimentRequest(experiment_id=1, **one),
                ExperimentRequest(experiment_id=2, u_aux_from=0, u_aux_m=[0.0] * 101, **one),
            ),
            "u_aux_from",
        ),
        ((), "experiments: 0 given"),
    ):
        resp = _batch(graph, *items)
        assert not resp.success and named in resp.message, resp.message
    resp = _batch(
        graph,
        ExperimentRequest(experiment_id=5, **one),
        ExperimentRequest(experiment_id=6, controller_version=99),  # refused: never published
        ExperimentRequest(experiment_id=7, **one),
    )
    assert not resp.success and "experiment 6 (nominal) refused: controller realisation 99" in resp.message
    assert [int(t.experiment_id) for t in resp.traces] == [5]  # 7 did not run
    assert _run(graph, experiment_id=8, duration_s=0.01).success  # still serving

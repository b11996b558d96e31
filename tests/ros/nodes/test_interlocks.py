"""Stage interlocks through the graph: an abort (following error, force, non-finite value) puts the stage in its safe
state until /stage/reset; nothing non-finite is ever published or recorded; a campaign that trips fails cleanly."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from ift_ros_msgs.msg import TelemetryBatch
from ift_ros_msgs.msg import Trace as TraceMsg
from ift_ros_msgs.srv import ResetStage, RunExperiment, StartBag, StopBag, Tune
from rclpy.serialization import deserialize_message

from ift_ros.bag.reader import scan_bag
from ift_ros.core.emulate.trace import TRACE_SIGNALS
from ift_ros.core.scenario import load_scenario
from ift_ros.ros import convert
from ift_ros.ros.nodes.controller import ControllerNode
from ift_ros.ros.nodes.stage import StageNode
from ift_ros.ros.runtime import STREAM, TELEMETRY
from ift_ros.ros.tools.client import tune_request
from ift_ros.testing.graphs import InProcessGraph, full_graph, set_param, wait_until

pytestmark = pytest.mark.ros

N_SAMPLES = round(load_scenario("wafer_stage").trajectory.duration_s / 1e-4) + 1
E_LIMIT = "interlocks.following_error_limit_m"
F_LIMIT = "interlocks.force_limit_n"


@pytest.fixture
def graph(domain_id: int, tmp_path: Path) -> Iterator[InProcessGraph]:
    with full_graph(domain_id, tmp_path / "bags") as g:
        yield g


def _listen(graph: InProcessGraph) -> tuple[list[Any], list[Any]]:
    traces: list[Any] = []
    telemetry: list[Any] = []
    graph.client.create_subscription(TraceMsg, "stage/trace", traces.append, STREAM)
    graph.client.create_subscription(TelemetryBatch, "stage/telemetry", telemetry.append, TELEMETRY)
    stage = graph.node(StageNode)
    assert wait_until(lambda: stage._trace_pub.get_subscription_count() >= 1, 5.0)
    return traces, telemetry


def _run(graph: InProcessGraph, experiment_id: int, **fields: Any) -> Any:
    req = RunExperiment.Request(experiment_id=experiment_id, **fields)
    return graph.call(RunExperiment, "orchestrator/run_experiment", req, 60.0)


def _finite(m: Any) -> bool:
    names = TRACE_SIGNALS if isinstance(m, TraceMsg) else ("r_m", "y_m", "e_m", "force_n")
    return all(np.all(np.isfinite(convert.from_array(getattr(m, n)))) for n in names)


@pytest.mark.parametrize(
    ("limit", "value", "reason"),
    [(E_LIMIT, 1e-9, "following error above limit"), (F_LIMIT, 1.0, "force above actuator limit")],
    ids=["following-error", "force"],
)
def test_an_abort_trips_the_safe_state_until_reset(
    graph: InProcessGraph, limit: str, value: float, reason: str
) -> None:
    traces, _ = _listen(graph)
    assert set_param(graph, "stage", limit, value).successful
    resp = _run(graph, 1)
    assert not resp.success and reason in resp.message and "safe state until /stage/reset" in resp.message
    assert wait_until(lambda: bool(traces), 5.0)
    published = traces[-1]
    assert published.status == "aborted" and reason in published.message and _finite(published)
    assert 0 < len(published.t_s) < N_SAMPLES  # the trace ends at the aborting sample
    stage = graph.node(StageNode)
    assert reason in stage.fault
    machine = {E_LIMIT: 1e-3, F_LIMIT: 2e4}[limit]
    assert set_param(graph, "stage", limit, machine).successful  # back to the machine limit: still tripped
    resp = _run(graph, 2)
    assert not resp.success and "safe state" in resp.message and "call /stage/reset" in resp.message
    reset = graph.call(ResetStage, "stage/reset", ResetStage.Request())
    assert reset.success and "left the safe state" in reset.message and reason in reset.message
    assert stage.fault == ""
    resp = _run(graph, 3)
    assert resp.success, resp.message
    assert resp.trace.controller_version == graph.node(ControllerNode).version  # reset kept the controller


def test_a_non_finite_value_is_never_published_or_recorded(graph: InProcessGraph, tmp_path: Path) -> None:
    traces, telemetry = _listen(graph)
    start = graph.call(StartBag, "/recorder/start", StartBag.Request(name="nonfinite"))
    assert start.success, start.message
    u_aux = np.zeros(N_SAMPLES)
    u_aux[100] = 1e308  # finite, but the feedback force overflows: a glitch the loop must not pass on
    resp = _run(graph, 7, u_aux_m=convert.to_array(u_aux))
    assert not resp.success and "non-finite value in the loop at t=0.010000 s (sample 100)" in resp.message
    assert wait_until(lambda: bool(traces) and bool(telemetry), 5.0)
    assert len(traces[-1].t_s) == 100 and _finite(traces[-1])  # cut before the non-finite sample
    assert all(_finite(t) for t in telemetry) and sum(len(t.e_m) for t in telemetry) == 100
    stop = graph.call(StopBag, "/recorder/stop", StopBag.Request(), 30.0)
    assert stop.success, stop.message
    scan = scan_bag(Path(stop.bag_path))
    assert scan.complete, scan.problem
    recorded = [deserialize_message(m.data, TraceMsg) for m in scan.on("/stage/trace")]
    recorded += [deserialize_message(m.data, TelemetryBatch) for m in scan.on("/stage/telemetry")]
    assert any(isinstance(m, TraceMsg) and m.status == "aborted" for m in recorded)
    assert recorded and all(_finite(m) for m in recorded)


def test_a_campaign_that_trips_fails_cleanly_and_the_next_runs_after_reset(graph: InProcessGraph) -> None:
    controller = graph.node(ControllerNode)
    before = (controller.version, controller.controller)
    assert set_param(graph, "stage", E_LIMIT, 1e-9).successful
    resp = graph.call(Tune, "tuner/tune", tune_request(mode="feedforward", iterations=3), 120.0)
    assert not resp.success and "following error above limit" in resp.message
    assert "keeps its last accepted set (version 1)" in resp.message
    assert (controller.version, controller.controller) == before
    assert resp.bag_path and (Path(resp.bag_path) / "metadata.yaml").is_file()  # the bag was closed
    assert set_param(graph, "stage", E_LIMIT, 1e-3).successful
    resp = graph.call(Tune, "tuner/tune", tune_request(mode="feedforward", iterations=3), 120.0)
    assert not resp.success and "safe state" in resp.message
    assert graph.call(ResetStage, "stage/reset", ResetStage.Request()).success
    resp = graph.call(Tune, "tuner/tune", tune_request(mode="feedforward", iterations=3), 120.0)
    assert resp.success, resp.message


def test_lockstep_a_controller_that_stops_answering_trips_the_stage(domain_id: int) -> None:
    g = InProcessGraph(domain_id, [StageNode, ControllerNode])
    try:
        assert set_param(g, "stage", "loop_mode", "lockstep").successful
        assert set_param(g, "stage", "lockstep_timeout_s", 0.3).successful
        controller = g.node(ControllerNode)
        controller._control_pub.publish = lambda _m: None  # the controller goes silent (its answers are lost)
        req = RunExperiment.Request(experiment_id=1, duration_s=0.01)
        resp = g.call(RunExperiment, "stage/run_experiment", req, 30.0)
        assert not resp.success and "lockstep: no control for experiment 1 sample 0 within 0.3 s" in resp.message
        assert "no control" in g.node(StageNode).fault
        resp = g.call(RunExperiment, "stage/run_experiment", req, 30.0)
        assert not resp.success and "safe state" in resp.message
        assert g.call(ResetStage, "stage/reset", ResetStage.Request()).success
    finally:
        g.close()

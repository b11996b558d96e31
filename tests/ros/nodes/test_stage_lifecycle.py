"""The stage as a managed node: the requests the stock ``ros2 lifecycle get/set /stage`` sends (``GetState``;
``GetAvailableTransitions``, then ``ChangeState`` with the transition found by its label), experiments only when
active, and a deactivate that stops an experiment in flight, which the orchestrator reports."""

from __future__ import annotations

import threading
from typing import Any

import pytest

pytestmark = pytest.mark.ros

from ift_ros_msgs.msg import TelemetryBatch  # noqa: E402
from ift_ros_msgs.srv import RunExperiment  # noqa: E402
from lifecycle_msgs.msg import State  # noqa: E402
from lifecycle_msgs.srv import ChangeState, GetAvailableTransitions, GetState  # noqa: E402

from ift_ros.ros.nodes.controller import ControllerNode  # noqa: E402
from ift_ros.ros.nodes.orchestrator import OrchestratorNode  # noqa: E402
from ift_ros.ros.nodes.stage import StageNode  # noqa: E402
from ift_ros.ros.runtime import TELEMETRY  # noqa: E402
from ift_ros.ros.tools.client import GraphClient  # noqa: E402
from ift_ros.ros.tools.launch_options import LaunchOptions  # noqa: E402
from ift_ros.ros.tools.launcher import Launcher  # noqa: E402
from ift_ros.testing.graphs import InProcessGraph, launched, wait_until  # noqa: E402


def lifecycle_get(g: InProcessGraph) -> str:
    """``ros2 lifecycle get /stage``."""
    return str(g.call(GetState, "stage/get_state", GetState.Request()).current_state.label)


def lifecycle_set(g: InProcessGraph, label: str) -> bool:
    """``ros2 lifecycle set /stage LABEL``: the available transitions, then the one named ``label``."""
    available = g.call(GetAvailableTransitions, "stage/get_available_transitions", GetAvailableTransitions.Request())
    found = [t.transition for t in available.available_transitions if t.transition.label == label]
    if not found:
        return False
    return bool(g.call(ChangeState, "stage/change_state", ChangeState.Request(transition=found[0])).success)


def experiment(g: InProcessGraph, experiment_id: int, **kw: Any) -> Any:
    return g.call(RunExperiment, "stage/run_experiment", RunExperiment.Request(experiment_id=experiment_id, **kw))


def test_experiments_run_only_when_active_through_the_stock_lifecycle_requests(domain_id: int) -> None:
    with InProcessGraph(domain_id, [StageNode, ControllerNode], {"autostart": False}) as g:
        stage = g.node(StageNode)
        assert wait_until(lambda: stage.version > 0, 10.0)  # its controller is loaded: only the state refuses
        assert lifecycle_get(g) == "unconfigured"
        refused = experiment(g, 1, duration_s=0.01)
        assert not refused.success and "unconfigured" in refused.message and not len(refused.trace.t_s)
        assert not lifecycle_set(g, "activate")  # not a transition of unconfigured: refused, state unchanged
        assert lifecycle_get(g) == "unconfigured"
        assert lifecycle_set(g, "configure")
        assert lifecycle_get(g) == "inactive"
        refused = experiment(g, 2, duration_s=0.01)
        assert not refused.success and "inactive" in refused.message
        assert lifecycle_set(g, "activate")
        assert g.call(GetState, "stage/get_state", GetState.Request()).current_state.id == State.PRIMARY_STATE_ACTIVE
        ran = experiment(g, 3, duration_s=0.01)
        assert ran.success, ran.message
        assert len(ran.trace.t_s) == 101
        assert lifecycle_set(g, "deactivate") and lifecycle_get(g) == "inactive"
        assert not experiment(g, 4, duration_s=0.01).success
        assert lifecycle_set(g, "activate")
        assert experiment(g, 5, duration_s=0.01).success  # deactivation is no trip: no reset needed
        assert stage.fault == ""


def test_deactivate_stops_an_experiment_in_flight_and_the_orchestrator_reports_it(domain_id: int) -> None:
    duration_s = 4.0
    overrides = {"real_time_factor": 1.0, "telemetry_batch": 200}
    with InProcessGraph(domain_id, [StageNode, ControllerNode, OrchestratorNode], overrides) as g:
        stage = g.node(StageNode)
        orch = g.node(OrchestratorNode)
        assert wait_until(lambda: stage.version > 0 and orch._stage_peer.ready(), 20.0)
        batches: list[int] = []

        def on_batch(m: Any) -> None:
            batches.append(int(m.first_index))

        g.client.create_subscription(TelemetryBatch, "stage/telemetry", on_batch, TELEMETRY)
        assert wait_until(lambda: stage._telemetry_pub.get_subscription_count() > 0, 10.0)
        answers: list[Any] = []
        req = RunExperiment.Request(experiment_id=7, kind="long", duration_s=duration_s, reference=False)

        def run_long() -> None:  # from a client of its own: a Caller is waited on by one thread at a time
            with GraphClient(domain_id=domain_id) as other:
                answers.append(other.call(RunExperiment, "orchestrator/run_experiment", req, 60.0))

        worker = threading.Thread(target=run_long)
        worker.start()
        assert wait_until(lambda: len(batches) >= 2, 30.0)  # it is running, paced
        assert lifecycle_set(g, "deactivate")  # returns once the experiment has stopped
        worker.join(30.0)
        assert answers, "the orchestrator did not answer"
        resp = answers[0]
        assert not resp.success
        assert "deactivated" in resp.message and "experiment 7 (long)" in resp.message, resp.message
        n_total = round(duration_s / 1e-4) + 1
        assert max(batches) + 200 < n_total  # stopped before its end
        assert lifecycle_get(g) == "inactive" and stage.fault == ""
        assert lifecycle_set(g, "activate")
        again = g.call(
            RunExperiment, "orchestrator/run_experiment", RunExperiment.Request(experiment_id=8, duration_s=0.01)
        )
        assert again.success, again.message


def test_the_launcher_brings_the_stage_from_unconfigured_to_active(domain_id: int) -> None:
    with launched(domain_id, "--nodes", "stage,controller", "--no-record") as g:
        line = next(x for x in g.lines if "/stage: configure, activate: active in" in x)
        print(line)
        assert "autostart:=false" in " ".join(Launcher(LaunchOptions(nodes=("stage",))).plan.commands()["stage"])
        with GraphClient(domain_id=domain_id) as client:
            state = client.call(
                GetState, "stage/get_state", GetState.Request(), 30.0
            ).current_state  # discovery under load
            assert state.label == "active"
            ran = client.call(
                RunExperiment, "stage/run_experiment", RunExperiment.Request(experiment_id=1, duration_s=0.01), 30.0
            )
            assert ran.success, ran.message


def test_the_readme_lifecycle_lines_name_transitions_the_stage_has(domain_id: int) -> None:
    from tests.ros.test_readme_commands import ros2_lines

    lines = [cmd for cmd in ros2_lines() if cmd[1] == "lifecycle"]
    assert {tuple(cmd[1:3]) for cmd in lines} == {("lifecycle", "get"), ("lifecycle", "set")}
    with InProcessGraph(domain_id, [StageNode]) as g:
        graph = g.call(GetAvailableTransitions, "stage/get_transition_graph", GetAvailableTransitions.Request())
        labels = {t.transition.label for t in graph.available_transitions}
        for cmd in lines:
            assert cmd[3] == "/stage", cmd
            if cmd[2] == "set":
                assert cmd[4] in labels, (cmd, labels)

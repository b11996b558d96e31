"""The orchestrator waits for the stage's answers in its executor thread only when that executor does not spin the
stage too (``--single-process``: the stage could not answer meanwhile), and a triple through it is one batch on the
stage, I, II, III in order, II taking I's error there: the traces of II given I's error."""

from __future__ import annotations

import pytest
from ift_ros_msgs.srv import RunExperiment, RunIftTriple

from ift_ros.ros.nodes.controller import ControllerNode
from ift_ros.ros.nodes.orchestrator import OrchestratorNode
from ift_ros.ros.nodes.stage import StageNode
from ift_ros.testing.graphs import InProcessGraph, wait_until

pytestmark = pytest.mark.ros


def test_one_executor_for_stage_and_orchestrator_never_waits_inline(domain_id: int) -> None:
    with InProcessGraph(domain_id, [StageNode, ControllerNode, OrchestratorNode]) as g:
        orch = g.node(OrchestratorNode)
        assert wait_until(lambda: orch._stage_peer.ready(), 10.0)  # the stage beats and has settled
        assert not orch.may_wait_inline()
        resp = g.call(RunIftTriple, "orchestrator/run_ift_triple", RunIftTriple.Request(first_experiment_id=1))
        assert resp.success, resp.message


def test_a_stage_in_another_executor_is_waited_for_inline_and_the_triple_is_one_batch(domain_id: int) -> None:
    with (
        InProcessGraph(domain_id, [StageNode, ControllerNode]) as plant,
        InProcessGraph(domain_id, [OrchestratorNode]) as g,
    ):
        orch = g.node(OrchestratorNode)
        assert wait_until(lambda: orch._stage_peer.ready(), 10.0)
        assert orch.may_wait_inline()
        stage = plant.node(StageNode)
        assert wait_until(lambda: stage.version > 0, 10.0)  # its controller loaded: it runs each one as it comes
        ran: list[int] = []
        run = stage.runner.run

        def recording_run(**kw: object) -> object:
            ran.append(int(kw["experiment_id"]))  # type: ignore[call-overload]
            return run(**kw)  # type: ignore[arg-type]

        stage.runner.run = recording_run  # type: ignore[method-assign]
        req = RunIftTriple.Request(first_experiment_id=40, signals=["t_s", "e_m", "y_m"])
        resp = g.call(RunIftTriple, "orchestrator/run_ift_triple", req)
        assert resp.success, resp.message
        assert [int(t.experiment_id) for t in (resp.trace_i, resp.trace_ii, resp.trace_iii)] == [40, 41, 42]
        assert ran == [40, 41, 42]  # one batch, in order
        ii = RunExperiment.Request(
            experiment_id=41, kind="ift_II", u_aux_m=resp.trace_i.e_m, controller_version=stage.version
        )
        given = plant.call(RunExperiment, "stage/run_experiment", ii)
        assert given.success, given.message
        assert list(resp.trace_ii.y_m) == list(given.trace.y_m)  # bit for bit
        assert len(resp.trace_ii.y_m) == len(resp.trace_i.t_s) and not len(resp.trace_i.r_m)  # only what was asked

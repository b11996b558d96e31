"""ift_ros.ros.runtime.parameters: ``peer_restart_wait_s`` is declared with its range and its calls follow a set."""

from __future__ import annotations

import math

import pytest
from ift_ros_msgs.srv import RunExperiment

from ift_ros.core.emulate.trace import TRACE_SIGNALS
from ift_ros.ros import convert
from ift_ros.ros.nodes.controller import ControllerNode
from ift_ros.ros.nodes.orchestrator import OrchestratorNode
from ift_ros.ros.nodes.stage import StageNode
from ift_ros.ros.runtime.calls import DEFAULT_RESTART_WAIT_S
from ift_ros.testing.domains import fresh_domain_id
from ift_ros.testing.graphs import InProcessGraph, set_param

pytestmark = pytest.mark.ros


def test_the_restart_wait_follows_its_parameter() -> None:
    with InProcessGraph(fresh_domain_id(), [OrchestratorNode]) as g:
        caller = g.node(OrchestratorNode)._caller
        assert caller.restart_wait_s == DEFAULT_RESTART_WAIT_S
        assert set_param(g, "orchestrator", "peer_restart_wait_s", 2.5).successful
        assert caller.restart_wait_s == 2.5
        refused = set_param(g, "orchestrator", "peer_restart_wait_s", math.nan)
        assert not refused.successful and "peer_restart_wait_s" in refused.reason
        assert caller.restart_wait_s == 2.5


def test_a_request_for_some_signals_gets_only_those() -> None:
    with InProcessGraph(fresh_domain_id(), [StageNode, ControllerNode]) as g:
        whole = g.call(RunExperiment, "stage/run_experiment", RunExperiment.Request(experiment_id=7), 30.0)
        part = g.call(
            RunExperiment, "stage/run_experiment", RunExperiment.Request(experiment_id=7, signals=["y_m", "u_fb_n"])
        )
        assert whole.success and part.success, (whole.message, part.message)
        got = convert.signals_from_msg(part.trace, ["y_m", "u_fb_n"])
        full = convert.trace_from_msg(whole.trace)
        assert (got["y_m"] == full.y_m).all() and (got["u_fb_n"] == full.u_fb_n).all()
        assert all(len(getattr(part.trace, n)) == 0 for n in TRACE_SIGNALS if n not in ("y_m", "u_fb_n"))

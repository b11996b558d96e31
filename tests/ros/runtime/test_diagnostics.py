"""Every node's health on ``/diagnostics`` (``diagnostic_msgs/DiagnosticArray``, what rqt_robot_monitor and
Foxglove read): one status per node, named by its full name, with the keys every node reports; the stage's follows
its lifecycle state and counts an interlock trip."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

pytestmark = pytest.mark.ros

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from ift_ros_msgs.srv import ResetStage, RunExperiment  # noqa: E402

from ift_ros.ros.nodes.controller import ControllerNode  # noqa: E402
from ift_ros.ros.nodes.stage import StageNode  # noqa: E402
from ift_ros.ros.runtime import STREAM  # noqa: E402
from ift_ros.ros.runtime.diagnostics import KEYS  # noqa: E402
from ift_ros.testing.graphs import full_graph, set_param, wait_until  # noqa: E402

NODES = ("/stage", "/controller", "/orchestrator", "/tuner", "/recorder")


def level(s: DiagnosticStatus) -> str:
    """The status's level by name (the message's constants are bytes)."""
    return {DiagnosticStatus.OK: "OK", DiagnosticStatus.WARN: "WARN", DiagnosticStatus.ERROR: "ERROR"}[s.level]


def test_every_node_reports_its_health_and_the_stage_its_trips(domain_id: int, tmp_path: Path) -> None:
    with full_graph(domain_id, tmp_path) as g:
        latest: dict[str, Any] = {}

        def on_array(m: DiagnosticArray) -> None:
            for s in m.status:
                latest[s.name] = s

        g.client.create_subscription(DiagnosticArray, "diagnostics", on_array, STREAM)
        assert wait_until(lambda: all(n in latest for n in NODES), 30.0), sorted(latest)
        for name in NODES:
            keys = [kv.key for kv in latest[name].values]
            assert keys[: len(KEYS)] == list(KEYS), (name, keys)

        def value(name: str, key: str) -> str:
            return str(next(kv.value for kv in latest[name].values if kv.key == key))

        controller = g.node(ControllerNode)
        assert value("/controller", "controller_version") == str(controller.version)
        assert value("/stage", "state") == "active" and level(latest["/stage"]) == "OK"
        assert value("/stage", "interlock_trips") == "0"

        set_param(g, "stage", "interlocks.following_error_limit_m", 1e-7)
        step = [0.0] * 20 + [1e-5] * 81
        resp = g.call(
            RunExperiment,
            "stage/run_experiment",
            RunExperiment.Request(experiment_id=5, duration_s=0.01, reference=False, u_aux_m=step),
        )
        assert not resp.success and g.node(StageNode).fault
        assert wait_until(lambda: value("/stage", "interlock_trips") == "1", 10.0)
        assert level(latest["/stage"]) == "ERROR" and "safe state" in latest["/stage"].message
        assert value("/stage", "last_experiment").startswith("5 (nominal): aborted")
        assert g.call(ResetStage, "stage/reset", ResetStage.Request()).success
        assert wait_until(lambda: level(latest["/stage"]) == "OK", 10.0)

"""The controller's durable state: every accepted set is kept in ``state_file``; a controller started with
``resume`` comes back with that set and version, and refuses to start from anything else. The campaign lock's claim
names the tuner instance, and a claim whose instance never beats is dropped."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

pytestmark = pytest.mark.ros

from ift_ros_msgs.msg import ControllerRealisation  # noqa: E402
from rcl_interfaces.srv import SetParametersAtomically  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from ift_ros.errors import InvalidParameterError  # noqa: E402
from ift_ros.ros import convert, params  # noqa: E402
from ift_ros.ros.errors import ControllerStateError  # noqa: E402
from ift_ros.ros.nodes import controller_state  # noqa: E402
from ift_ros.ros.nodes.controller import ControllerNode  # noqa: E402
from ift_ros.ros.nodes.controller_lock import CLAIM_HEARD_WITHIN_S  # noqa: E402
from ift_ros.ros.runtime import LATCHED  # noqa: E402
from ift_ros.testing.graphs import InProcessGraph, wait_until  # noqa: E402


def _set(graph: InProcessGraph, values: dict[str, Any]) -> Any:
    req = SetParametersAtomically.Request(
        parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
    )
    return graph.call(SetParametersAtomically, "controller/set_parameters_atomically", req).result


def _published(graph: InProcessGraph) -> list[Any]:
    got: list[Any] = []
    graph.client.create_subscription(ControllerRealisation, "controller/realisation", got.append, LATCHED)
    return got


def test_a_resumed_controller_comes_back_with_its_last_accepted_set_and_version(domain_id: int, tmp_path: Path) -> None:
    state = tmp_path / "state" / "controller.json"
    with InProcessGraph(domain_id, [ControllerNode], {"state_file": str(state)}) as g:
        assert json.loads(state.read_text())["version"] == 1  # the start is kept at once
        assert _set(g, {"kp": 9.0e6, "fd_hz": 85.0}).successful
        assert _set(g, {"ff_acc": 18.5}).successful
        assert not _set(g, {"kp": -1.0}).successful  # refused: not kept
        kept = json.loads(state.read_text())
    assert kept["version"] == 3 and kept["values"]["kp"] == 9.0e6 and kept["values"]["ff_acc"] == 18.5
    with InProcessGraph(domain_id, [ControllerNode], {"state_file": str(state), "resume": True}) as g:
        node = g.node(ControllerNode)
        assert node.version == 3
        c = node.controller
        assert (c.kp, c.fd_hz, c.ff_acc) == (9.0e6, 85.0, 18.5)
        got = _published(g)
        assert wait_until(lambda: bool(got), 10.0)
        assert got[-1].version == 3
        assert convert.params_from_msg(got[-1].params, ts_s=got[-1].ts_s) == c
        assert _set(g, {"kp": 9.5e6}).successful and node.version == 4  # and goes on from there
    assert json.loads(state.read_text())["version"] == 4


@pytest.mark.parametrize(
    ("content", "why"),
    [
        (None, "cannot be read"),
        ("{not json", "cannot be read"),
        (json.dumps({"format": 1, "version": 0, "scenario": "wafer_stage", "values": {}}), "version=0"),
        (json.dumps({"format": 1, "version": 2, "scenario": "mass_damper", "values": {}}), "scenario"),
        (json.dumps({"format": 1, "version": 2, "scenario": "wafer_stage", "values": {"kp": 1.0}}), "exactly"),
    ],
)
def test_a_controller_asked_to_resume_from_a_bad_state_does_not_start(
    tmp_path: Path, content: str | None, why: str
) -> None:
    state = tmp_path / "controller.json"
    if content is not None:
        state.write_text(content)
    with pytest.raises(ControllerStateError, match=why):
        controller_state.load(state, scenario="wafer_stage")


@pytest.fixture
def context(domain_id: int) -> Iterator[Any]:
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
    try:
        yield ctx
    finally:
        rclpy.shutdown(context=ctx)


def test_a_resumed_controller_validates_the_kept_values(context: Any, tmp_path: Path) -> None:
    """A kept set the core refuses (kp = 0) stops the node from starting: never the scenario's set instead."""
    ros_context = context
    state = tmp_path / "controller.json"
    ControllerNode(context=ros_context, parameter_overrides=[Parameter("state_file", value=str(state))]).destroy_node()
    kept = json.loads(state.read_text())
    kept["values"]["kp"] = 0.0
    state.write_text(json.dumps(kept))
    overrides = [Parameter("state_file", value=str(state)), Parameter("resume", value=True)]
    with pytest.raises(InvalidParameterError, match="kp"):
        ControllerNode(context=ros_context, parameter_overrides=overrides)
    missing = [Parameter("state_file", value=str(tmp_path / "none.json")), Parameter("resume", value=True)]
    with pytest.raises(ControllerStateError, match="cannot be read"):
        ControllerNode(context=ros_context, parameter_overrides=missing)


def test_a_claim_whose_tuner_instance_never_beats_is_dropped(domain_id: int) -> None:
    with InProcessGraph(domain_id, [ControllerNode]) as g:
        node = g.node(ControllerNode)
        assert _set(g, {params.CAMPAIGN_ID: "c-1", params.CAMPAIGN_OWNER: "4242-1"}).successful
        assert not _set(g, {"kp": 9.0e6}).successful  # locked
        assert wait_until(lambda: node.get_parameter(params.CAMPAIGN_ID).value == "", CLAIM_HEARD_WITHIN_S + 10.0)
        assert _set(g, {"kp": 9.0e6}).successful

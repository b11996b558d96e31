"""Parameter declarations every node uses: bounded numbers, and how long to wait for a restarting peer."""

from __future__ import annotations

from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter

from ift_ros.ros.runtime.calls import DEFAULT_RESTART_WAIT_S, Caller

PEER_RESTART_WAIT = "peer_restart_wait_s"


def declare_bounded(
    node: Node, name: str, default: float, description: str, lo: float, hi: float, *, read_only: bool = False
) -> Any:
    """Declare a number parameter with its description (units) and inclusive range ``[lo, hi]``, which rclpy
    enforces on every set: an integer range when ``default`` is an ``int``, a floating-point one otherwise.
    Returns the value in force (an override from the command line, or ``default``)."""
    d = ParameterDescriptor(description=description, read_only=read_only)
    if isinstance(default, int) and not isinstance(default, bool):
        d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
    else:
        d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
    return node.declare_parameter(name, default, d).value


def declare_restart_wait(node: Node, caller: Caller) -> None:
    """Declare ``peer_restart_wait_s`` (how long a call waits for a peer that is gone, the launcher restarting it,
    before it fails naming the peer, s) and keep ``caller.restart_wait_s`` equal to it, also after a set."""
    caller.restart_wait_s = float(
        declare_bounded(
            node,
            PEER_RESTART_WAIT,
            DEFAULT_RESTART_WAIT_S,
            "how long a call waits for a node that is gone (being restarted) to come back, s (0 = fail at once)",
            0.0,
            3600.0,
        )
    )

    def follow(changes: list[Parameter]) -> None:
        for p in changes:
            if p.name == PEER_RESTART_WAIT:
                caller.restart_wait_s = float(p.value)

    node.add_post_set_parameters_callback(follow)


def declare_typed(node: Node, name: str, value: Any, descriptor: ParameterDescriptor) -> Any:
    """Declare ``name`` with ``value`` and ``descriptor``, whose ``type`` says the parameter's type: an empty list
    would otherwise be declared as a byte array. Returns the value in force (an override, or ``value``)."""
    if isinstance(value, list | tuple) and not value:
        kind = Parameter.Type(descriptor.type)
        node.declare_parameter(name, kind, descriptor)
        try:
            return node.get_parameter(name).value
        except Exception:  # not overridden: uninitialised
            node.set_parameters([Parameter(name, kind, [])])
            return []
    return node.declare_parameter(name, value, descriptor).value

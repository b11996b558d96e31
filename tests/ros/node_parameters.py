"""Helpers of the graph tests that restart, stop or deafen nodes: each node's last constructor line, and its
parameters read and set through a client, retried across a restart."""

from __future__ import annotations

from typing import Any

from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.parameter import Parameter

from ift_ros.ros.errors import GraphError
from ift_ros.ros.tools.client import GraphClient

READY_LINE = {
    "stage": "loop_mode=",
    "orchestrator": "FRF FrfSettings",
    "tuner": "next experiment id",
    "recorder": "ready: bags under",
}
"""A line each node logs at the end of its constructor (services up)."""


def call_retried(client: GraphClient, srv: Any, name: str, req: Any, *, tries: int = 12) -> Any:
    """A short, idempotent call, retried: right after a restart a long-lived client may still send to the dead
    server's endpoint, which DDS discovery keeps until its lease ends (5 s in the project's profile; the request is
    then lost)."""
    for attempt in range(tries):
        try:
            return client.call(srv, name, req, 5.0)
        except GraphError:
            if attempt == tries - 1:
                raise
    raise AssertionError("unreachable")


def set_parameters(client: GraphClient, node: str, **values: Any) -> None:
    req = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
    results = call_retried(client, SetParameters, f"{node}/set_parameters", req).results
    assert all(r.successful for r in results), [r.reason for r in results]


def get_parameters(client: GraphClient, node: str, *names: str) -> list[Any]:
    from rclpy.parameter import parameter_value_to_python

    resp = call_retried(client, GetParameters, f"{node}/get_parameters", GetParameters.Request(names=list(names)))
    return [parameter_value_to_python(v) for v in resp.values]

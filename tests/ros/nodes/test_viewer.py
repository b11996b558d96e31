"""The viewer node refuses a bad setting by name at start-up and keeps its settings fixed while it runs."""

from __future__ import annotations

from typing import Any

import pytest
from rclpy.parameter import Parameter

from ift_ros.errors import InvalidParameterError
from ift_ros.ros.nodes.viewer import ViewerNode

pytestmark = pytest.mark.ros


@pytest.mark.parametrize(
    ("name", "value"), [("port", -1), ("port", 70000), ("telemetry_hz", 0.0), ("queue_size", 0), ("backlog", 0)]
)
def test_a_bad_setting_is_refused_by_name(ros_context: Any, name: str, value: Any) -> None:
    with pytest.raises(InvalidParameterError, match=name):
        ViewerNode(context=ros_context, parameter_overrides=[Parameter(name, value=value)])


def test_its_settings_are_fixed_while_it_serves(ros_context: Any) -> None:
    node = ViewerNode(context=ros_context, parameter_overrides=[Parameter("port", value=0)])
    try:
        result = node.set_parameters([Parameter("telemetry_hz", value=5.0)])[0]
        assert not result.successful and "start-up" in result.reason
        assert node.get_parameter("telemetry_hz").value == 20.0
    finally:
        node.destroy_node()


def test_a_taken_port_is_refused_by_name(ros_context: Any) -> None:
    first = ViewerNode(context=ros_context, parameter_overrides=[Parameter("port", value=0)])
    try:
        taken = first.server.port
        with pytest.raises(InvalidParameterError, match=f"127.0.0.1:{taken}' is invalid: cannot serve there"):
            ViewerNode(context=ros_context, parameter_overrides=[Parameter("port", value=taken)])
    finally:
        first.destroy_node()

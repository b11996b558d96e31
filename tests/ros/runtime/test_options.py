"""ift_ros.ros.runtime.options: a node's parameters declared from a small options class on a real rclpy node, their
descriptors, the options in force after a set, and a bad value refused by name at start-up and while it runs."""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import pytest
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter

from ift_ros.core.declare import check_declared, setting
from ift_ros.errors import InvalidParameterError
from ift_ros.ros.runtime.options import Options, declare_options

pytestmark = pytest.mark.ros


@dataclass(frozen=True, kw_only=True)
class Probe:
    rate_hz: float = setting(20.0, description="how often it looks", unit="Hz", lo=0.0, lo_open=True, hi=100.0)
    count: int = setting(5, description="how many at once", lo=1, hi=10, read_only=True)
    mode: str = setting("fast", description="how it runs", choices=("fast", "slow"))
    names: tuple[str, ...] = setting(description="what it leaves out")

    def __post_init__(self) -> None:
        check_declared(self)


@pytest.fixture
def make(ros_context: Any) -> Iterator[Any]:
    from rclpy.node import Node

    nodes: list[Node] = []

    def make(*overrides: Parameter) -> tuple[Node, Options[Probe]]:
        node = Node("probe", context=ros_context, parameter_overrides=list(overrides))
        nodes.append(node)
        return node, declare_options(node, Probe, defaults={"names": ["/rosout"]})

    yield make
    for node in nodes:
        node.destroy_node()


def test_the_descriptors_say_the_declarations(make: Any) -> None:
    node, options = make()
    rate, count, mode, names = node.describe_parameters(["rate_hz", "count", "mode", "names"])
    assert rate.type == ParameterType.PARAMETER_DOUBLE
    assert rate.description == "how often it looks, Hz, in (0, 100]"
    assert (rate.floating_point_range[0].from_value, rate.floating_point_range[0].to_value) == (0.0, 100.0)
    assert not rate.read_only and not rate.integer_range
    assert count.type == ParameterType.PARAMETER_INTEGER and count.read_only
    assert (count.integer_range[0].from_value, count.integer_range[0].to_value, count.integer_range[0].step) == (
        1,
        10,
        1,
    )
    assert mode.description == "how it runs: fast | slow" and mode.additional_constraints == "one of: fast | slow"
    assert names.type == ParameterType.PARAMETER_STRING_ARRAY
    assert options.current == Probe(names=("/rosout",))
    assert node.get_parameter("names").value == ["/rosout"]


def test_the_options_in_force_follow_a_set(make: Any) -> None:
    node, options = make(Parameter("rate_hz", value=3))  # an integer for a double: taken as 3.0
    assert options.current.rate_hz == 3.0 and node.get_parameter("rate_hz").type_ == Parameter.Type.DOUBLE
    assert all(r.successful for r in node.set_parameters([Parameter("rate_hz", value=50.0)]))
    assert options.current == Probe(rate_hz=50.0, names=("/rosout",))


@pytest.mark.parametrize(
    ("name", "value", "says"),
    [
        ("rate_hz", 150.0, "rate_hz=150.0 is invalid: must lie in (0, 100] Hz"),
        ("rate_hz", 0.0, "rate_hz=0.0 is invalid: must lie in (0, 100] Hz"),  # the open end, not rclpy's range
        ("rate_hz", "often", "rate_hz='often' is invalid: must be a number"),
        ("count", 11, "count=11 is invalid: must lie in [1, 10]"),
        ("count", 2.0, "count=2.0 is invalid: must be an integer"),
        ("mode", "steady", "mode='steady' is invalid: must be one of ('fast', 'slow')"),
    ],
)
def test_a_bad_value_at_start_up_is_refused_naming_it(make: Any, name: str, value: Any, says: str) -> None:
    with pytest.raises(InvalidParameterError, match="^" + re.escape(says)):
        make(Parameter(name, value=value))


@pytest.mark.parametrize(
    ("name", "value", "says"),
    [
        ("rate_hz", 150.0, "Parameter rate_hz out of range Min: 0.0, Max: 100.0"),  # rclpy's, from the descriptor
        ("rate_hz", 0.0, "rate_hz=0.0 is invalid: must lie in (0, 100] Hz"),
        ("mode", "steady", "mode='steady' is invalid: must be one of ('fast', 'slow')"),
        ("count", 3, "Trying to set a read-only parameter: count."),
    ],
)
def test_a_bad_set_is_refused_naming_it_and_changes_nothing(make: Any, name: str, value: Any, says: str) -> None:
    node, options = make()
    (result,) = node.set_parameters([Parameter(name, value=value)])
    assert not result.successful and result.reason.startswith(says), result.reason
    assert options.current == Probe(names=("/rosout",))
    assert node.get_parameter(name).value == getattr(Probe(names=()), name)


def test_a_field_without_a_default_needs_the_nodes(ros_context: Any) -> None:
    from rclpy.node import Node

    node = Node("probe", context=ros_context)
    try:
        with pytest.raises(TypeError, match=re.escape("Probe.names: its default is the node's")):
            declare_options(node, Probe)
    finally:
        node.destroy_node()

"""The /controller node: parameters with descriptors, validated on set, atomic, published latched with a version."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest

pytestmark = pytest.mark.ros

from ift_ros_msgs.msg import ControllerRealisation  # noqa: E402
from rcl_interfaces.msg import ParameterType  # noqa: E402
from rcl_interfaces.srv import DescribeParameters, SetParameters, SetParametersAtomically  # noqa: E402

from ift_ros.core.scenario import load_scenario  # noqa: E402
from ift_ros.ros import convert, params  # noqa: E402
from ift_ros.ros.nodes.controller import ControllerNode  # noqa: E402
from ift_ros.ros.runtime import LATCHED  # noqa: E402
from tests.ros.graphs import InProcessGraph, wait_until  # noqa: E402


@pytest.fixture
def graph(domain_id: int) -> Iterator[InProcessGraph]:
    with InProcessGraph(domain_id, [ControllerNode]) as g:
        yield g


def _latest(graph: InProcessGraph) -> list[Any]:
    got: list[Any] = []
    graph.client.create_subscription(ControllerRealisation, "controller/realisation", got.append, LATCHED)
    return got


def _set_atomic(graph: InProcessGraph, values: dict[str, Any]) -> Any:
    req = SetParametersAtomically.Request(parameters=params.to_parameter_msgs(values))
    return graph.call(SetParametersAtomically, "controller/set_parameters_atomically", req).result


def test_every_parameter_is_declared_with_a_descriptor(graph: InProcessGraph) -> None:
    req = DescribeParameters.Request(names=list(params.NAMES))
    descs = graph.call(DescribeParameters, "controller/describe_parameters", req).descriptors
    by_name = {d.name: d for d in descs}
    assert set(by_name) == set(params.NAMES)
    assert by_name["kp"].type == ParameterType.PARAMETER_DOUBLE and "N/m" in by_name["kp"].description
    assert by_name["fd_hz"].floating_point_range[0].to_value == 5000.0  # Nyquist at 10 kHz
    assert by_name["notch_fz_hz"].type == ParameterType.PARAMETER_DOUBLE_ARRAY
    assert all(d.description for d in descs)


def test_initial_publication_is_the_scenario_controller(graph: InProcessGraph) -> None:
    got = _latest(graph)
    assert wait_until(lambda: bool(got), 10.0)
    assert got[-1].version == 1
    assert convert.params_from_msg(got[-1].params, ts_s=got[-1].ts_s) == load_scenario("wafer_stage").controller


def test_valid_atomic_set_applies_all_and_bumps_the_version_once(graph: InProcessGraph) -> None:
    got = _latest(graph)
    assert wait_until(lambda: bool(got), 10.0)
    result = _set_atomic(graph, {"kp": 9e6, "fd_hz": 85.0, "notch_fz_hz": [1000.0], "notch_fp_hz": [950.0]})
    assert result.successful, result.reason
    assert wait_until(lambda: got[-1].version == 2, 10.0)
    p = convert.params_from_msg(got[-1].params, ts_s=got[-1].ts_s)
    assert (p.kp, p.fd_hz, p.notches[0].fz_hz, p.notches[0].fp_hz) == (9e6, 85.0, 1000.0, 950.0)
    node = graph.node(ControllerNode)
    assert node.version == 2 and node.get_parameter("kp").value == 9e6


@pytest.mark.parametrize(
    ("values", "reason"),
    [
        ({"kp": -1.0}, "kp"),  # out of the descriptor's range
        ({"kp": 1e7, "fd_hz": 0.0}, "fd_hz"),  # valid kp, invalid fd: nothing of it applies
        ({"notch_fz_hz": [1100.0, 500.0]}, "notch"),  # one notch array longer than the others
        ({"lp_zeta": 0.0}, "lp_zeta"),
        ({"ripple_enabled": True, "ripple_a": [0.1], "ripple_b": []}, "ripple_b"),
        ({"notch_fz_hz": [5000.0]}, "notch1.fz_hz"),  # a filter frequency at Nyquist
        ({"notch_zeta_p": [0.0]}, "notch1.zeta_p"),
        ({"notch_zeta_z": [1e-13]}, "notch1 (zeta_z)"),  # notch zeros on the unit circle in float64
        ({"lp_f_hz": 5000.0}, "lp_f_hz"),
    ],
    ids=[
        "range",
        "atomic",
        "notch-lengths",
        "lowpass",
        "ripple-lengths",
        "notch-nyquist",
        "notch-damping",
        "notch-zeros",
        "lowpass-nyquist",
    ],
)
def test_refused_set_changes_nothing(graph: InProcessGraph, values: dict[str, Any], reason: str) -> None:
    got = _latest(graph)
    assert wait_until(lambda: bool(got), 10.0)
    node = graph.node(ControllerNode)
    before = {n: node.get_parameter(n).value for n in params.NAMES}
    result = _set_atomic(graph, values)
    assert not result.successful and reason in result.reason
    assert {n: node.get_parameter(n).value for n in params.NAMES} == before
    assert node.version == 1 and node.controller == load_scenario("wafer_stage").controller
    assert got[-1].version == 1 and len(got) == 1  # nothing was published


def test_non_atomic_set_refuses_only_the_bad_one(graph: InProcessGraph) -> None:
    req = SetParameters.Request(parameters=params.to_parameter_msgs({"kp": 1e7, "fi_hz": -5.0}))
    results = graph.call(SetParameters, "controller/set_parameters", req).results
    assert [r.successful for r in results] == [True, False]
    node = graph.node(ControllerNode)
    assert node.controller.kp == 1e7 and node.controller.fi_hz == load_scenario("wafer_stage").controller.fi_hz
    assert node.version == 2

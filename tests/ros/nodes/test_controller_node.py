"""The /controller node: parameters with descriptors, validated on set, atomic, published latched with a version."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest
from ift_ros_msgs.msg import ControllerRealisation
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import DescribeParameters, SetParameters, SetParametersAtomically

from ift_ros.core.scenario import load_scenario
from ift_ros.ros import convert, params
from ift_ros.ros.nodes.controller import ControllerNode
from ift_ros.ros.runtime import LATCHED
from ift_ros.testing.graphs import InProcessGraph, wait_until

pytestmark = pytest.mark.ros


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


def test_a_set_whose_answer_is_lost_is_known_applied_from_the_realisation(graph: InProcessGraph) -> None:
    """As DDS lost experiment answers for seconds (ift_ros.ros.runtime.serve): the tuner's set cannot be sent
    again, and it need not be: the realisation shows it. A refusal still comes as the answer."""
    from rclpy.callback_groups import ReentrantCallbackGroup

    from ift_ros.ros.errors import ControllerRefusedError
    from ift_ros.ros.nodes.graph_rig import GraphRig

    node = graph.node(ControllerNode)
    srv = next(s for s in node.services if s.srv_name.endswith("/set_parameters_atomically"))
    send = srv.send_response
    dropped: list[Any] = []

    def lossy(response: Any, header: Any) -> None:
        if response.result.successful:
            dropped.append(response)
            return
        send(response, header)

    srv.send_response = lossy  # type: ignore[method-assign]
    sc = load_scenario("wafer_stage")
    ex = GraphRig(graph.client, sc.trajectory, caller=graph.caller, callback_group=ReentrantCallbackGroup())
    p0 = ex.current_controller()
    assert ex.version == 1
    ex.apply_controller(p0.with_feedback([1.1 * p0.kp, p0.fd_hz, p0.fi_hz]))
    assert len(dropped) == 1 and ex.version == 2 and node.version == 2
    from rclpy.parameter import Parameter

    assert node.set_parameters([Parameter(params.CAMPAIGN_ID, value="another")])[0].successful  # a campaign owns it
    with pytest.raises(ControllerRefusedError, match="belongs to campaign another"):
        ex.apply_controller(p0)
    assert node.version == 2

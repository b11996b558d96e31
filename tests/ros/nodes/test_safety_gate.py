"""The controller's safety gate through the graph: once an FRF is measured, no feedback set reaches the loop unless
the FRF says it is stable and (``safety.check_bound``) within the bound; malformed FRFs are ignored; the tuner's
own sets pass the same gate, and an unconstrained campaign needs the bound switched off on purpose."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from ift_ros_msgs.msg import Frf
from ift_ros_msgs.srv import IdentifyFrf, Tune

from ift_ros.core.scenario import load_scenario
from ift_ros.ros import convert
from ift_ros.ros.nodes.controller import ControllerNode
from ift_ros.ros.nodes.tuner import TunerNode
from ift_ros.ros.runtime import LATCHED
from ift_ros.ros.tools.client import tune_request
from ift_ros.testing.graphs import InProcessGraph, full_graph, set_param, wait_until

pytestmark = pytest.mark.ros

KP0 = load_scenario("wafer_stage").controller.kp
KP_BEYOND_BOUND = 1.4e7  # stable on the wafer stage, max|S| ~ 17 dB: g ~ 7.3 dB
KP_UNSTABLE = 5e7  # two closed-loop poles outside the unit circle


@pytest.fixture
def graph(domain_id: int, tmp_path: Path) -> Iterator[InProcessGraph]:
    with full_graph(domain_id, tmp_path / "bags") as g:
        yield g


def _identify(graph: InProcessGraph, experiment_id: int = 1) -> Any:
    resp = graph.call(IdentifyFrf, "orchestrator/identify_frf", IdentifyFrf.Request(experiment_id=experiment_id), 60.0)
    assert resp.success, resp.message
    node = graph.node(ControllerNode)
    assert wait_until(lambda: node.frf is not None and node.frf.experiment_id == experiment_id, 10.0)
    return resp.frf


def test_the_gate_acts_once_an_frf_exists_and_says_why(graph: InProcessGraph) -> None:
    node = graph.node(ControllerNode)
    assert node.frf is None
    r = set_param(graph, "controller", "kp", KP_BEYOND_BOUND)  # no FRF yet: the gate cannot judge, validation only
    assert r.successful, r.reason
    assert set_param(graph, "controller", "kp", KP0).successful
    version = node.version
    _identify(graph)
    r = set_param(graph, "controller", "kp", KP_BEYOND_BOUND)
    assert not r.successful
    assert "violates the sensitivity bound" in r.reason and "g = 7.3" in r.reason and "modulus margin 0.14" in r.reason
    r = set_param(graph, "controller", "kp", KP_UNSTABLE)
    assert not r.successful and "unstable on the measured FRF" in r.reason and "closed-loop pole" in r.reason
    assert node.version == version and node.controller.kp == KP0 and node.get_parameter("kp").value == KP0
    assert node.refusals == 2
    assert set_param(graph, "controller", "kp", 9e6).successful  # a safe change still goes through
    assert set_param(graph, "controller", "ff_acc", 18.0).successful  # feedforward changes are not gated


def test_check_bound_off_checks_stability_only_and_enforce_off_checks_nothing(graph: InProcessGraph) -> None:
    _identify(graph)
    assert set_param(graph, "controller", "safety.check_bound", False).successful
    assert set_param(graph, "controller", "kp", KP_BEYOND_BOUND).successful
    r = set_param(graph, "controller", "kp", KP_UNSTABLE)
    assert not r.successful and "unstable" in r.reason and "g = n/a" in r.reason
    assert set_param(graph, "controller", "kp", KP0).successful
    assert set_param(graph, "controller", "safety.check_bound", True).successful
    assert not set_param(graph, "controller", "kp", KP_BEYOND_BOUND).successful
    assert set_param(graph, "controller", "safety.enforce", False).successful
    assert set_param(graph, "controller", "kp", KP_BEYOND_BOUND).successful


def _bad_frf(good: Frf, kind: str) -> Frf:
    f, re, im = (convert.from_array(getattr(good, n)) for n in ("f_hz", "re", "im"))
    m = Frf(experiment_id=666, method=good.method, quantity=good.quantity)
    if kind == "too-few-points":
        f, re, im = f[:3], re[:3], im[:3]
    elif kind == "lengths-differ":
        re = re[:-1]
    elif kind == "nan":
        re = re.copy()
        re[10] = np.nan
    elif kind == "not-increasing":
        f = f[::-1].copy()
    elif kind == "not-a-plant":
        m.quantity = "sensitivity -"
    m.f_hz, m.re, m.im = convert.to_array(f), convert.to_array(re), convert.to_array(im)
    return m


@pytest.mark.parametrize("kind", ["too-few-points", "lengths-differ", "nan", "not-increasing", "not-a-plant"])
def test_a_malformed_frf_is_ignored_and_the_last_good_one_kept(graph: InProcessGraph, kind: str) -> None:
    good = _identify(graph)
    node = graph.node(ControllerNode)
    # on the caller's node, which only this thread spins: destroying an entity of a node another thread spins
    # can end that thread's executor (rclpy raises InvalidHandle while it builds its wait set; seen under load)
    pub = graph.caller.node.create_publisher(Frf, "orchestrator/frf", LATCHED)
    try:
        assert wait_until(lambda: pub.get_subscription_count() >= 1, 5.0)
        pub.publish(_bad_frf(good, kind))
        assert wait_until(lambda: node.frf_ignored == 1, 5.0)  # it arrived and was ignored (a warning in the log)
    finally:
        graph.caller.node.destroy_publisher(pub)
    assert node.frf is not None and node.frf.experiment_id == 1
    assert not set_param(graph, "controller", "kp", KP_BEYOND_BOUND).successful  # still judged on the good FRF
    assert set_param(graph, "controller", "kp", 9e6).successful  # the node is alive and serving


def _tune(graph: InProcessGraph, **fields: Any) -> Any:
    return graph.call(Tune, "tuner/tune", tune_request(**fields), 300.0)


def test_unconstrained_ift_needs_the_bound_off_on_purpose(graph: InProcessGraph, tmp_path: Path) -> None:
    tuner = graph.node(TunerNode)
    ids = tuner.next_experiment_id
    resp = _tune(graph, constrained=False, iterations=2)
    assert not resp.success and resp.message.startswith("constrained=False is invalid")
    assert "safety.check_bound" in resp.message and "ros2 param set /controller" in resp.message
    resp = _tune(graph, sb_db=12.0, iterations=2)
    assert not resp.success and resp.message.startswith("sb_db=12.0 is invalid") and "<= 10 dB" in resp.message
    assert tuner.next_experiment_id == ids and not resp.bag_path  # nothing ran, nothing was recorded
    assert not any((tmp_path / "bags").glob("*"))
    assert set_param(graph, "controller", "safety.check_bound", False).successful
    resp = _tune(graph, constrained=False, iterations=2)
    assert resp.success, resp.message
    assert "unconstrained: plain IFT, the sensitivity bound is not enforced" in resp.message
    assert "checks stability only" in resp.message
    assert graph.node(ControllerNode).refusals == 0


def test_every_set_of_a_constrained_campaign_passes_the_gate(graph: InProcessGraph) -> None:
    node = graph.node(ControllerNode)
    resp = _tune(graph, iterations=4)
    assert resp.success, resp.message
    assert node.frf is not None  # the campaign's FRF reached the gate before the first update
    assert node.refusals == 0 and node.version == 1 + sum(r.accepted for r in resp.history)
    verdict_bound = [r.g_next_db for r in resp.history if r.accepted]
    assert verdict_bound and max(verdict_bound) <= 0.5
    np.testing.assert_array_equal(node.controller.rho_feedback, convert.from_array(resp.final_parameters))

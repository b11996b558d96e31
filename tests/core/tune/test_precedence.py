"""defaults < scenario < parameters < request, and the gate's comparison of bounds (hand-worked values)."""

from __future__ import annotations

import pytest

from ift_ros.core.tune.campaign import CampaignSettings
from ift_ros.core.tune.ift import FeedbackSettings, SensitivityBound, bound_excess_db
from ift_ros.core.tune.precedence import resolve
from ift_ros.core.tune.safety import GateSettings, campaign_within_gate
from ift_ros.errors import InvalidParameterError

SCENARIO = CampaignSettings(iterations=7, feedback=FeedbackSettings(bound=SensitivityBound(7.5), epsilon_db=0.3))
KEYS = frozenset({"iterations", "feedback.sb_db", "feedback.epsilon_db"})


def test_nothing_named_is_the_scenario() -> None:
    r = resolve(SCENARIO, KEYS)
    assert r.settings == SCENARIO
    assert r.sources["feedback.sb_db"] == "scenario" and r.sources["feedback.alpha_m2"] == "default"


def test_each_layer_overrides_the_one_below_for_its_own_names() -> None:
    r = resolve(
        SCENARIO,
        KEYS,
        parameters={"feedback.sb_db": 8.0, "feedback.gamma0": 0.5, "iterations": 7},
        request={"feedback.gamma0": 0.25, "mode": "feedforward"},
    )
    fb = r.settings.feedback
    assert (fb.bound.sb_db, fb.epsilon_db, fb.gamma0, r.settings.iterations, r.settings.mode) == (
        8.0,
        0.3,
        0.25,
        7,
        "feedforward",
    )
    assert [
        r.sources[n] for n in ("feedback.sb_db", "feedback.epsilon_db", "feedback.gamma0", "iterations", "mode")
    ] == [
        "parameter",
        "scenario",
        "request",
        "scenario",  # a parameter equal to the scenario's value is not an override
        "request",
    ]
    assert (
        r.line(("feedback.sb_db", "feedback.gamma0"))
        == "feedback.sb_db 8 dB (parameter), feedback.gamma0 0.25 (request)"
    )


def test_a_curve_is_kept_and_reported_as_a_curve() -> None:
    curve = ((1.0, 7.0), (1000.0, 9.0))
    r = resolve(SCENARIO, KEYS, request={"feedback.sb_db": SensitivityBound(curve)})
    assert r.settings.feedback.bound.sb_db == curve
    assert r.report()["feedback.sb_db"] == {"value": [[1.0, 7.0], [1000.0, 9.0]], "source": "request"}


def test_a_bad_value_is_named_and_changes_nothing() -> None:
    with pytest.raises(InvalidParameterError) as err:
        resolve(SCENARIO, KEYS, request={"feedback.epsilon_db": 30.0})
    assert "epsilon_db" in err.value.name
    with pytest.raises(InvalidParameterError):
        resolve(SCENARIO, KEYS, request={"no.such": 1})


def test_the_worst_excess_of_one_bound_over_another_is_at_a_breakpoint() -> None:
    # inner: 7 dB at 1 Hz rising to 9 dB at 1 kHz (+0.5); outer: 8.5 dB (+0.5): the inner is 0.5 dB above at 1 kHz
    inner = SensitivityBound(((1.0, 7.0), (1000.0, 9.0)))
    assert bound_excess_db(inner, 0.5, SensitivityBound(8.5), 0.5) == pytest.approx((0.5, 1000.0))
    assert bound_excess_db(SensitivityBound(7.5), 0.5, SensitivityBound(9.5), 0.5)[0] == pytest.approx(-2.0)


def test_a_campaign_looser_than_the_gate_is_refused_naming_both() -> None:
    gate = GateSettings(sb_db=9.5, epsilon_db=0.5)
    campaign_within_gate(SensitivityBound(9.5), 0.5, gate, what="sb_db")  # equal: allowed
    with pytest.raises(InvalidParameterError) as err:
        campaign_within_gate(SensitivityBound(((1.0, 6.0), (2000.0, 10.5))), 0.5, gate, what="sb_db")
    assert err.value.name == "sb_db" and "safety.sb_db 9.5" in err.value.allowed and "at 2000 Hz" in err.value.allowed
    campaign_within_gate(SensitivityBound(12.0), 0.5, GateSettings(check_bound=False), what="sb_db")  # gate off

"""defaults < scenario < parameters < request, and the gate's comparison of bounds (hand-worked values)."""

from __future__ import annotations

import pytest

from ift_ros.core.tune.campaign import CampaignSettings
from ift_ros.core.tune.ift import FeedbackSettings, SensitivityBound, bound_excess_db
from ift_ros.core.tune.precedence import SOURCES, campaign_names, resolve, with_values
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
        request={"feedback.gamma0": 0.25, "mode": "feedforward+feedback"},
    )
    fb = r.settings.feedback
    assert (fb.bound.sb_db, fb.epsilon_db, fb.gamma0, r.settings.iterations, r.settings.mode) == (
        8.0,
        0.3,
        0.25,
        7,
        "feedforward+feedback",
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


def test_the_sources_from_lowest_to_highest() -> None:
    assert SOURCES == ("default", "scenario", "parameter", "request")


@pytest.mark.parametrize(
    ("parameters", "asked", "name"),
    [
        ({}, {"iterations": 7}, "iterations"),  # the scenario's value
        ({}, {"feedback.sb_db": SensitivityBound(7.5)}, "feedback.sb_db"),  # the scenario's bound
        ({}, {"feedback.sb_db": 7.5}, "feedback.sb_db"),  # the same bound as plain data
        ({}, {"feedback.alpha_m2": 1e-17}, "feedback.alpha_m2"),  # the declared default, not in the scenario file
        ({"feedback.gamma0": 0.5}, {"feedback.gamma0": 0.5}, "feedback.gamma0"),  # the parameter's value
    ],
)
def test_a_request_is_the_source_of_every_name_it_sets_whatever_its_value(
    parameters: dict[str, object], asked: dict[str, object], name: str
) -> None:
    r = resolve(SCENARIO, KEYS, parameters=parameters, request=asked)
    assert r.sources[name] == "request"
    assert r.report()[name]["source"] == "request"
    assert r.settings == resolve(SCENARIO, KEYS, parameters=parameters).settings  # the value itself is unchanged


def test_a_name_the_request_leaves_unset_keeps_the_source_below_it() -> None:
    r = resolve(SCENARIO, KEYS, parameters={"feedback.gamma0": 0.5}, request={"mode": "feedforward"})
    assert {n: r.sources[n] for n in ("mode", "feedback.gamma0", "iterations", "feedback.alpha_m2")} == {
        "mode": "request",
        "feedback.gamma0": "parameter",
        "iterations": "scenario",
        "feedback.alpha_m2": "default",
    }
    assert (r.settings.feedback.gamma0, r.settings.iterations, r.settings.feedback.alpha_m2) == (0.5, 7, 1e-17)
    assert set(r.sources) == set(campaign_names())
    assert resolve(SCENARIO, KEYS, request={}).sources == resolve(SCENARIO, KEYS).sources


@pytest.mark.parametrize(
    ("name", "value", "source"),
    [
        ("feedback.alpha_m2", 1e-17, "default"),  # equal to the declared default
        ("feedback.alpha_m2", 2e-17, "parameter"),
        ("iterations", 7.0, "scenario"),  # 7.0 == 7
        ("iterations", 8, "parameter"),
        ("feedback.window", ("acceleration", "scan"), "default"),  # a tuple equal to the list, element by element
        ("feedback.window", ["scan", "acceleration"], "parameter"),
        ("feedback.window", ["acceleration"], "parameter"),
        ("feedback.constrained", True, "default"),
        ("feedback.constrained", False, "parameter"),
    ],
)
def test_a_parameter_overrides_only_where_it_differs_from_the_scenario(name: str, value: object, source: str) -> None:
    assert resolve(SCENARIO, KEYS, parameters={name: value}).sources[name] == source


def test_a_number_is_not_the_same_as_a_bool() -> None:
    """1 is not ``true``: it is an override, and the bool setting refuses it."""
    with pytest.raises(InvalidParameterError):
        resolve(SCENARIO, KEYS, parameters={"feedback.constrained": 1})


def test_an_unknown_name_is_refused_naming_it_in_each_layer() -> None:
    for layer in ("parameters", "request"):
        with pytest.raises(InvalidParameterError) as err:
            resolve(SCENARIO, KEYS, **{layer: {"no.such": 1}})  # type: ignore[arg-type]
        assert (err.value.name, err.value.value, err.value.allowed) == ("no.such", 1, "not a campaign setting")
    with pytest.raises(InvalidParameterError) as err:
        with_values(SCENARIO, {"no.such": 1})
    assert err.value.name == "no.such" and err.value.value == 1
    assert err.value.allowed.startswith("not a campaign setting (mode, iterations, ")


@pytest.mark.parametrize("layer", ["parameters", "request"])
def test_a_number_given_for_a_list_setting_is_refused_as_a_value(layer: str) -> None:
    """A scalar for a list setting (``feedback.parameters: 3.0``) is a bad value, refused as one, not a crash."""
    with pytest.raises(InvalidParameterError, match="must be a list of names"):
        resolve(SCENARIO, KEYS, **{layer: {"feedback.parameters": 3.0}})  # type: ignore[arg-type]


def test_a_bad_bound_is_refused_naming_its_flat_name() -> None:
    with pytest.raises(InvalidParameterError) as err:
        resolve(SCENARIO, KEYS, request={"feedback.sb_db": -1.0})
    assert err.value.name == "feedback.sb_db"
    assert with_values(SCENARIO, {"feedback.sb_db": 8.25}).feedback.bound == SensitivityBound(8.25)


def test_the_line_shows_each_kind_of_value_with_its_source() -> None:
    r = resolve(SCENARIO, KEYS, parameters={"feedback.constrained": False}, request={"mode": "feedforward"})
    names = ("iterations", "mode", "feedback.alpha_m2", "feedback.gamma0", "feedback.sb_db", "feedback.constrained")
    assert r.line(names) == (
        "iterations 7 (scenario), mode feedforward (request), feedback.alpha_m2 1e-17 (default), "
        "feedback.gamma0 1 (default), feedback.sb_db 7.5 dB (scenario), feedback.constrained False (parameter)"
    )
    rep = r.report()
    assert list(rep) == list(campaign_names())
    assert rep["feedback.sb_db"] == {"value": 7.5, "source": "scenario"}
    assert rep["iterations"] == {"value": 7, "source": "scenario"}

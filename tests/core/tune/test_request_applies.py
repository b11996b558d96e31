"""A request names only settings its campaign's mode reads: the others are refused, naming the request field and the
mode, not silently ignored. The oracles: which fields each mode uses, read off the papers' algorithms (a hand table),
and, for the fields a mode is said not to read, an offline campaign that comes out bit for bit the same whatever
their value."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from ift_ros.core.emulate.rig import InProcessRig
from ift_ros.core.scenario import load_scenario
from ift_ros.core.tune.campaign import CampaignSettings, run_campaign
from ift_ros.core.tune.ift import SensitivityBound
from ift_ros.core.tune.modes import CAMPAIGN_MODES
from ift_ros.core.tune.precedence import resolve, with_values
from ift_ros.core.tune.tuning import CampaignResult
from ift_ros.errors import InvalidParameterError

FIELDS: dict[str, tuple[str, Any]] = {
    "sb_db": ("feedback.sb_db", 8.0),
    "epsilon_db": ("feedback.epsilon_db", 0.25),
    "alpha_m2": ("feedback.alpha_m2", 1e-15),
    "gamma0": ("feedback.gamma0", 0.3),
    "constrained": ("feedback.constrained", False),
    "feedback_parameters": ("feedback.parameters", ("kp",)),
    "frf_margin_db": ("feedback.frf_margin_db", 0.2),
    "feedforward_parameters": ("feedforward.parameters", ("ff_acc",)),
}
"""Request field -> (flat name, a valid value other than the default)."""
FEEDBACK = {"sb_db", "epsilon_db", "alpha_m2", "gamma0", "constrained", "feedback_parameters", "frf_margin_db"}
USES = {
    "feedback": FEEDBACK,  # paper 1's constrained IFT: every feedback setting
    "feedforward": {"feedforward_parameters"},  # paper 2's feedforward: its gains only
    "ripple": set(),  # the ripple table's own settings, none a request names
    "feedforward+feedback": FEEDBACK | {"feedforward_parameters"},
    "autotune": {"sb_db", "epsilon_db", "constrained"},  # the bound it keeps; its own step and gains
}


def test_every_mode_is_in_the_table() -> None:
    assert set(USES) == set(CAMPAIGN_MODES)


@pytest.mark.parametrize("mode", CAMPAIGN_MODES)
@pytest.mark.parametrize("field", sorted(FIELDS))
def test_a_field_is_taken_by_the_modes_that_read_it_and_refused_by_the_others(mode: str, field: str) -> None:
    flat, value = FIELDS[field]
    request = {"mode": mode, flat: value}
    if field in USES[mode]:
        r = resolve(CampaignSettings(), frozenset(), request=request)
        assert r.sources[flat] == "request"
        return
    with pytest.raises(InvalidParameterError) as err:
        resolve(CampaignSettings(), frozenset(), request=request)
    assert err.value.name == field
    assert err.value.allowed.startswith(f"does not apply to mode {mode}: ")
    readers = [m for m in CAMPAIGN_MODES if field in USES[m]]
    assert f"(modes {', '.join(readers)} do)" in err.value.allowed


def test_a_feedback_parameter_in_a_feedforward_request_is_refused_naming_it() -> None:
    with pytest.raises(InvalidParameterError) as err:
        resolve(
            CampaignSettings(), frozenset(), request={"mode": "feedforward", "feedback.parameters": ("notch9.zeta_z",)}
        )
    assert str(err.value) == (
        "feedback_parameters=['notch9.zeta_z'] is invalid: does not apply to mode feedforward: a feedforward campaign "
        "does not read feedback.parameters (modes feedback, feedforward+feedback do); leave it unset"
    )


def test_the_mode_of_the_layers_below_decides() -> None:
    """A request that leaves the mode unset is judged by the mode the scenario or the parameters give."""
    feedforward = CampaignSettings(mode="feedforward")
    with pytest.raises(InvalidParameterError, match="does not apply to mode feedforward"):
        resolve(feedforward, frozenset({"mode"}), request={"feedback.gamma0": 0.5})
    r = resolve(feedforward, frozenset({"mode"}), parameters={"mode": "feedback"}, request={"feedback.gamma0": 0.5})
    assert r.settings.feedback.gamma0 == 0.5


def test_the_layers_below_a_request_may_hold_every_setting() -> None:
    """The scenario and the tuner's parameters carry every setting, whatever the mode."""
    r = resolve(CampaignSettings(mode="feedforward"), frozenset(), parameters={"feedback.gamma0": 0.5})
    assert r.settings.feedback.gamma0 == 0.5 and r.sources["feedback.gamma0"] == "parameter"


def _campaign(settings: CampaignSettings) -> CampaignResult:
    sc = load_scenario("mass_damper")
    return run_campaign(InProcessRig(sc.testbed(), sc.frf), settings)


def _same(a: CampaignResult, b: CampaignResult) -> bool:
    return (
        a.final == b.final
        and a.final_cost_e == b.final_cost_e
        and a.rho_history.shape == b.rho_history.shape
        and bool(np.array_equal(a.rho_history, b.rho_history))
    )


@pytest.mark.parametrize(("mode", "iterations"), [("feedforward", 2), ("autotune", 2)])
def test_what_a_mode_is_said_not_to_read_does_not_change_its_campaign(mode: str, iterations: int) -> None:
    base = replace(load_scenario("mass_damper").campaign, mode=mode, iterations=iterations)
    reference = _campaign(base)
    unread = [f for f in FIELDS if f not in USES[mode]]
    assert unread
    values = {}
    for field in unread:
        flat, value = FIELDS[field]
        values[flat] = SensitivityBound(value) if flat == "feedback.sb_db" else value
        assert with_values(base, {flat: values[flat]}) != base, field
    if not _same(_campaign(with_values(base, values)), reference):  # all changed at once; then name which is read
        read = [
            f
            for f in unread
            if not _same(_campaign(with_values(base, {FIELDS[f][0]: values[FIELDS[f][0]]})), reference)
        ]
        pytest.fail(f"{mode} reads {read or 'the unread fields together'}")

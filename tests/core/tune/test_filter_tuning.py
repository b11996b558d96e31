"""Filter parameters in the feedback rho, on the shipped `wafer_stage_detuned_notch` scenario."""

from __future__ import annotations

import dataclasses
import importlib.util
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest

from ift_ros.core.emulate.rig import InProcessRig
from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.model.controllers import FEEDBACK_RHO_NAMES
from ift_ros.core.model.plants import wafer_stage_eq27
from ift_ros.core.records import campaign_from_dict, campaign_to_dict
from ift_ros.core.scenario import Scenario, load_scenario, parse_scenario, safe_load
from ift_ros.core.tune.campaign import CampaignSettings, run_campaign
from ift_ros.core.tune.ift import FeedbackSettings
from ift_ros.core.tune.safety import check_controller
from ift_ros.errors import InvalidParameterError, ScenarioError


def _demo() -> ModuleType:
    """``scripts/filters_demo_runs.py``: the demonstration's campaigns (a script's module, not the package's)."""
    spec = importlib.util.spec_from_file_location("filters_demo_runs", ROOT / "scripts" / "filters_demo_runs.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("filters_demo_runs", mod)
    spec.loader.exec_module(mod)
    return mod


ROOT = Path(__file__).resolve().parents[3]
demo = _demo()
NOTCH_SET: tuple[str, ...] = demo.NOTCH_SET
AuditingRig = demo.AuditingRig
audited_campaign = demo.audited_campaign
variant = demo.variant
with_resonance = demo.with_resonance

FILTER_SET = NOTCH_SET


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return load_scenario("wafer_stage_detuned_notch")


@pytest.fixture(scope="module", params=["literal", "squared"])
def campaigns(request: pytest.FixtureRequest, scenario: Scenario) -> dict[str, Any]:
    return {
        label: audited_campaign(scenario, names, request.param)
        for label, names in (("pid", FEEDBACK_RHO_NAMES), ("filters", FILTER_SET))
    }


def test_the_scenario_is_the_detuned_notch_case(scenario: Scenario) -> None:
    """Paper 1's experimental controller (N1..N5) on a stage resonating 10-20 % away from N1."""
    assert len(scenario.controller.notches) == 5 and scenario.controller.notch_gain == "literal"
    f_res = 6031.857894892402 / (2 * np.pi)
    f = np.linspace(900, 1000, 2001)
    peak = f[np.argmax(np.abs(scenario.stage.plant.response(f)) * f**2)]
    assert abs(peak - f_res) < 1.0
    assert 0.10 <= 1 - f_res / scenario.controller.notches[0].fz_hz <= 0.20
    assert scenario.campaign.feedback.parameters == FILTER_SET
    fb = scenario.campaign.feedback
    assert (fb.bound.sb_db, fb.epsilon_db) == (9.5, 0.5)


def test_tuning_the_notch_frequencies_beats_the_pid_alone(scenario: Scenario, campaigns: dict[str, Any]) -> None:
    pid, filt = campaigns["pid"].result, campaigns["filters"].result
    assert pid.stopped == filt.stopped == "completed"
    assert pid.initial == filt.initial  # the same start (and the same eq. (30) reading)
    assert filt.final_cost_e < 0.8 * pid.final_cost_e  # measured: 0.59x (literal), 0.66x (squared)
    # the notch moved from 1100 Hz towards the 960 Hz resonance
    assert filt.final.notches[0].fz_hz < 0.9 * scenario.controller.notches[0].fz_hz
    for run in campaigns.values():  # no experiment ran with a controller the FRF calls unsafe
        assert run.experiments == 31 and run.unsafe == ()
    assert campaigns["pid"].worst_true_db <= 10.0
    # at the bound the true peak lies within the FRF's error of Sb + epsilon (measured: 10.001 dB, literal)
    assert campaigns["filters"].final_true_db <= 10.01


class _Untouchable(InProcessRig):
    def identify_frf(self, *, experiment_id: int) -> FrequencyResponse:
        raise AssertionError("nothing may run for a refused set")


def test_the_filter_set_round_trips_through_the_campaign_record() -> None:
    st = CampaignSettings(feedback=FeedbackSettings(parameters=FILTER_SET, notch_frequencies=True))
    back = campaign_from_dict(campaign_to_dict(st))
    assert back == st and back.feedback.parameters == FILTER_SET
    old = campaign_to_dict(CampaignSettings())
    del old["feedback"]["parameters"]  # a record from before the field: paper 1's three
    assert campaign_from_dict(old).feedback.parameters == FEEDBACK_RHO_NAMES


@pytest.mark.parametrize(
    ("names", "why"),
    [(("kp", "notch6.fz_hz"), "has 5 notches"), (("kp", "kp"), "named twice"), (("kp", "wd"), "unknown")],
)
def test_a_bad_set_is_refused_before_anything_runs(scenario: Scenario, names: tuple[str, ...], why: str) -> None:
    if len(set(names)) != len(names) or "wd" in names:  # caught by the settings themselves
        with pytest.raises(InvalidParameterError, match="feedback_parameters") as exc:
            FeedbackSettings(parameters=names)
        assert why in str(exc.value)
        return
    sc = variant(scenario, names, "literal")
    with pytest.raises(InvalidParameterError, match="feedback_parameters") as exc:
        run_campaign(_Untouchable(sc.testbed(), sc.frf), sc.campaign)
    assert why in str(exc.value)


def test_scenario_options_are_parsed_and_checked(scenario: Scenario) -> None:
    data = safe_load(Path(scenario.source).read_text())
    data["controller"]["notch_gain"] = "squared"
    assert parse_scenario(data).controller.notch_gain == "squared"
    data["controller"]["notch_gain"] = "cubed"
    with pytest.raises(ScenarioError, match="notch_gain"):
        parse_scenario(data)
    data["controller"]["notch_gain"] = "literal"
    data["tuning"]["feedback"]["parameters"] = ["kp", "notch1.fz"]
    with pytest.raises(ScenarioError, match="feedback_parameters"):
        parse_scenario(data)
    data["tuning"]["feedback"]["parameters"] = ["kp", "notch6.fz_hz"]  # the controller has five notches
    with pytest.raises(ScenarioError, match="has 5 notches"):
        parse_scenario(data)


def test_an_update_never_proposes_a_loop_the_frf_calls_unstable(scenario: Scenario) -> None:
    """On the same resonance with the stage 16 % lighter than the feedforward assumes (paper 1's beta), the inner
    constraint loop from rho0 on [kp, fd, fi, fz, fp] once reached a candidate with g = -1.0 dB on the FRF whose
    loop the Nyquist test calls unstable (|S| on the unit circle does not prove stability), and the campaign
    refused it and stopped at iteration 0. Candidates are now judged by the Nyquist test too: the campaign runs
    to its end and every update it proposes is safe on the FRF."""
    base = variant(scenario, FILTER_SET, "literal")
    plant = wafer_stage_eq27(beta=4.42e9, omega_n_rad_s=6031.857894892402, damping=0.009)
    sc = dataclasses.replace(base, stage=dataclasses.replace(base.stage, plant=plant))
    ex = AuditingRig(sc)
    res = run_campaign(ex, dataclasses.replace(sc.campaign, iterations=3))
    assert res.stopped == "completed" and all(s.accepted for s in res.steps)
    assert ex.unsafe == [] and ex.frf is not None
    fb = sc.campaign.feedback
    for step in res.steps:
        cand = sc.controller.with_feedback_vector(FILTER_SET, step.rho_next)
        assert check_controller(cand, ex.frf, bound=fb.bound, epsilon_db=fb.epsilon_db).safe


def test_the_what_if_variants_keep_the_mass_and_move_the_resonance(scenario: Scenario) -> None:
    same = with_resonance(scenario, 1.0 - 960.0 / 1100.0)  # the shipped scenario's own resonance
    f = np.array([0.5, 100.0, 900.0, 1200.0, 3000.0])
    np.testing.assert_allclose(same.stage.plant.response(f), scenario.stage.plant.response(f), rtol=1e-12)
    moved = with_resonance(scenario, 0.15)
    low = np.array([0.5, 2.0])
    np.testing.assert_allclose(moved.stage.plant.response(low), scenario.stage.plant.response(low), rtol=1e-4)
    g = np.linspace(850, 1050, 4001)
    assert abs(g[np.argmax(np.abs(moved.stage.plant.response(g)) * g**2)] - 935.0) < 1.0


def test_a_notchs_frequencies_are_refused_on_the_linear_route_unless_asked_for_by_name() -> None:
    for names in (("kp", "notch1.fz_hz"), ("kp", "notch2.fp_hz", "notch2.zeta_p")):
        with pytest.raises(InvalidParameterError, match="feedback_parameters") as exc:
            FeedbackSettings(parameters=names)
        assert "autotune" in str(exc.value) and "notch_frequencies: true" in str(exc.value)
        assert names[1] in str(exc.value)
        assert FeedbackSettings(parameters=names, notch_frequencies=True).parameters == names
    assert FeedbackSettings(parameters=("kp", "notch1.zeta_z", "lp_f_hz")).parameters == (
        "kp",
        "notch1.zeta_z",
        "lp_f_hz",
    )
    d = campaign_to_dict(CampaignSettings(feedback=FeedbackSettings(parameters=FILTER_SET, notch_frequencies=True)))
    del d["feedback"]["notch_frequencies"]  # a record without the field ran with them allowed
    assert campaign_from_dict(d).feedback.parameters == FILTER_SET

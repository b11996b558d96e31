"""Typed outcomes: how a step and a campaign ended, for code to act on (the notes stay, for people)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import ift_ros.core.tune.campaign as campaign_mod
import ift_ros.core.tune.ift as ift_mod
from ift_ros.core.scenario import load_scenario
from ift_ros.core.tune.campaign import CampaignLog, run_campaign
from ift_ros.core.tune.ift import APPLIED, FeedbackSettings, next_gamma
from ift_ros.core.tune.tuning import CampaignOutcome, StepOutcome, TuningStep


def _step(outcome: StepOutcome, *, inner: int = 0, cost_e: float = 1.0, gamma: float = 0.5) -> TuningStep:
    return TuningStep(
        iteration=1,
        parameter_names=("kp", "fd_hz", "fi_hz"),
        rho=np.ones(3),
        rho_next=np.ones(3),
        cost=cost_e,
        cost_e=cost_e,
        gradient=np.zeros(3),
        hessian=np.eye(3),
        gamma=gamma,
        inner_iterations=inner,
        accepted=outcome in APPLIED,
        outcome=outcome,
    )


@pytest.mark.parametrize(
    ("outcome", "inner", "expect"),
    [
        (StepOutcome.ACCEPTED, 0, 0.5),  # met the constraint at once, cost fell: keep gamma
        (StepOutcome.CONSTRAINED, 3, 0.25),  # remark 3: the candidate violated the constraint
        (StepOutcome.BACKED_OFF, 0, 0.25),  # shortened along the step: it violated the constraint
        (StepOutcome.NO_SAFE_STEP, 0, 0.25),
        (StepOutcome.REFUSED, 0, 0.25),
    ],
)
def test_the_step_size_halves_on_every_outcome_that_violated_the_constraint(
    outcome: StepOutcome, inner: int, expect: float
) -> None:
    settings = FeedbackSettings()
    previous = _step(StepOutcome.ACCEPTED, cost_e=2.0)
    assert next_gamma(previous, _step(outcome, inner=inner), settings) == expect


def test_a_rising_cost_halves_it_too_and_the_floor_holds() -> None:
    settings = FeedbackSettings()
    assert next_gamma(_step(StepOutcome.ACCEPTED, cost_e=0.5), _step(StepOutcome.ACCEPTED), settings) == 0.25
    tiny = _step(StepOutcome.BACKED_OFF, gamma=settings.gamma0 / 1024)
    assert next_gamma(None, tiny, settings) == settings.gamma0 / 1024


def test_the_outcomes_of_a_campaign_that_backs_off_agree_with_what_it_applied() -> None:
    """The detuned-notch campaign needs inner iterations and back-offs; each step's outcome says which, agrees
    with ``accepted`` and with the note, and the applied parameters are the steps' ``rho_next`` in order."""
    sc = load_scenario("wafer_stage_detuned_notch")
    res = run_campaign(sc.rig(), sc.campaign, log=CampaignLog())
    assert res.outcome is CampaignOutcome.COMPLETED and res.stopped == "completed"
    seen = {s.outcome for s in res.steps}
    assert {StepOutcome.BACKED_OFF, StepOutcome.CONSTRAINED} <= seen, seen
    words = {
        StepOutcome.ACCEPTED: "accepted",
        StepOutcome.CONSTRAINED: "constraint met after",
        StepOutcome.BACKED_OFF: "backed off to",
    }
    for s in res.steps:
        assert s.accepted is (s.outcome in APPLIED)
        assert s.note.startswith(words[s.outcome]), (s.outcome, s.note)
        if s.outcome is not StepOutcome.BACKED_OFF:  # a back-off may follow inner iterations or not
            assert (s.inner_iterations > 0) is (s.outcome is StepOutcome.CONSTRAINED)
    for a, b in zip(res.steps, res.steps[1:], strict=False):
        np.testing.assert_array_equal(b.rho, a.rho_next)


def test_a_cancelled_campaign_says_so_in_its_outcome() -> None:
    sc = load_scenario("wafer_stage")
    res = run_campaign(sc.rig(), sc.campaign, should_stop=lambda: True)
    assert res.outcome is CampaignOutcome.CANCELLED and res.steps == ()
    assert res.stopped == "cancelled after 0 iterations"


def test_a_refused_candidate_stops_the_campaign_with_its_outcome(monkeypatch: pytest.MonkeyPatch) -> None:
    """A buggy update proposes an unstable set in iteration 1: the gate refuses it, the step says REFUSED and is
    not applied, the campaign ends REFUSED with the reason in words."""
    sc = load_scenario("wafer_stage")
    settings = dataclasses.replace(sc.campaign, iterations=3)
    real_update = ift_mod.feedback_update
    calls = {"n": 0}

    def rogue(params, traces, frf, trajectory, settings, **kw):  # type: ignore[no-untyped-def]
        step, new = real_update(params, traces, frf, trajectory, settings, **kw)
        calls["n"] += 1
        if calls["n"] == 2:
            bad = params.with_feedback([2e8, 100.0, 50.0])
            return dataclasses.replace(step, rho_next=bad.rho_feedback), bad
        return step, new

    monkeypatch.setattr(campaign_mod, "feedback_update", rogue)
    res = run_campaign(sc.rig(), settings)
    assert res.outcome is CampaignOutcome.REFUSED and "refused" in res.stopped
    assert [s.outcome for s in res.steps] == [res.steps[0].outcome, StepOutcome.REFUSED]
    assert res.steps[0].outcome in APPLIED and not res.steps[1].accepted

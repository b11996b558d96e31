"""Paper 1 reproduced: constrained feedback IFT on the eq. (27) wafer stage (shipped `wafer_stage` scenario)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ift_ros.core.emulate.rig import InProcessRig
from ift_ros.core.emulate.trace import Trace
from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.model.controllers import ControllerParams, realise
from ift_ros.core.model.lti import FloatArray
from ift_ros.core.scenario import Scenario, load_scenario
from ift_ros.core.tune.campaign import CampaignLog, run_campaign
from ift_ros.core.tune.ift import constraint_g
from ift_ros.errors import UnsafeControllerError

F_TRUE = np.logspace(0, np.log10(4999), 6000)


def true_max_s_db(sc: Scenario, params: ControllerParams) -> float:
    """max |S| on the *true* plant (the test may look at the plant; the tuner may not)."""
    s = 1 / (1 + realise(params).response(F_TRUE) * sc.stage.plant.response(F_TRUE))
    return float(20 * np.log10(np.abs(s).max()))


class AuditingRig(InProcessRig):
    """Records, for every experiment, the FRF-predicted g of the controller it ran with."""

    def __init__(self, sc: Scenario) -> None:
        super().__init__(sc.testbed(), sc.frf)
        self.sc = sc
        self.frf: FrequencyResponse | None = None
        self.g_at_experiment: list[float] = []

    def identify_frf(self, *, experiment_id: int) -> FrequencyResponse:
        self.frf = super().identify_frf(experiment_id=experiment_id)
        return self.frf

    def run_experiment(self, *, experiment_id: int, kind: str, u_aux_m: FloatArray | None = None) -> Trace:
        assert self.frf is not None, "an experiment ran before the FRF was measured"
        self.g_at_experiment.append(constraint_g(self.current_controller(), self.frf, self.sc.campaign.feedback.bound))
        return super().run_experiment(experiment_id=experiment_id, kind=kind, u_aux_m=u_aux_m)


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return load_scenario("wafer_stage")


@pytest.fixture(scope="module")
def constrained(scenario: Scenario) -> tuple[AuditingRig, object, CampaignLog]:
    ex = AuditingRig(scenario)
    log = CampaignLog()
    return ex, run_campaign(ex, scenario.campaign, log=log), log


def test_settings_are_papers(scenario: Scenario) -> None:
    fb = scenario.campaign.feedback
    assert (fb.bound.sb_db, fb.epsilon_db, fb.alpha_m2, fb.gamma0) == (9.5, 0.5, 1e-17, 1.0)
    assert len(scenario.controller.notches) == 1 and scenario.controller.lowpass.f_hz == 1400.0
    assert scenario.campaign.iterations == 10


def test_constrained_ift_converges_and_respects_the_bound(scenario: Scenario, constrained) -> None:  # type: ignore[no-untyped-def]
    ex, res, _ = constrained
    h = res.rho_history
    assert h.shape == (11, 3)
    rel = np.abs(np.diff(h, axis=0)) / np.abs(h[:-1])
    assert np.all(rel[-2:] < 0.01), f"rho still moving: {rel[-2:]}"
    cost = [s.cost_e for s in res.steps]
    assert res.final_cost_e < 0.5 * cost[0]  # J_e decreases (measured: ~3x)
    assert cost[-1] < cost[0] and min(cost[-3:]) < cost[1]
    assert true_max_s_db(scenario, res.final) <= 10.0
    assert max(ex.g_at_experiment) <= scenario.campaign.feedback.epsilon_db
    assert len(ex.g_at_experiment) == 3 * 10 + 1  # I, II, III per iteration plus the final evaluation
    assert any(s.inner_iterations > 0 for s in res.steps), "the constraint never became active"


def test_unconstrained_ift_from_the_same_start_violates_the_bound(scenario: Scenario) -> None:
    settings = dataclasses.replace(
        scenario.campaign, feedback=dataclasses.replace(scenario.campaign.feedback, constrained=False)
    )
    res = run_campaign(scenario.rig(), settings)
    worst = max(true_max_s_db(scenario, scenario.controller.with_feedback(r)) for r in res.rho_history)
    assert worst > 10.0 + 3.0  # measured: ~18 dB, far above Sb + epsilon


def test_campaign_refuses_an_initial_controller_the_frf_calls_unsafe(scenario: Scenario) -> None:
    wild = scenario.controller.with_feedback([4e7, 200.0, 60.0])
    tb = scenario.testbed()
    tb.apply(wild)
    with pytest.raises(UnsafeControllerError, match="initial controller"):
        run_campaign(InProcessRig(tb, scenario.frf), scenario.campaign)


def test_same_seed_same_campaign(scenario: Scenario, constrained) -> None:  # type: ignore[no-untyped-def]
    _, res, _ = constrained
    again = run_campaign(scenario.rig(), scenario.campaign)
    np.testing.assert_array_equal(again.rho_history, res.rho_history)

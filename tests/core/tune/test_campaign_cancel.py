"""Cancelling a campaign: it ends at an iteration boundary or instead of the executor's next call, keeps the
iterations that completed (the same as an uncancelled campaign's), applies nothing more and runs no final
experiment."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ift_ros.core.emulate.rig import InProcessRig
from ift_ros.core.emulate.trace import Trace
from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.model.controllers import ControllerParams
from ift_ros.core.scenario import load_scenario
from ift_ros.core.tune.campaign import CampaignSettings, run_campaign
from ift_ros.errors import CampaignCancelledError


class CancellingRig(InProcessRig):
    """Raises CampaignCancelledError instead of the ``cancel_at``-th experiment call (counting from 1), as the
    graph's executor does once a cancel was asked for; records which calls ran and what was applied."""

    def __init__(self, scenario: str, cancel_at: int) -> None:
        sc = load_scenario(scenario)
        super().__init__(sc.testbed(), sc.frf)
        self.cancel_at = cancel_at
        self.calls: list[str] = []
        self.applied = 0

    def _call(self, what: str) -> None:
        if len(self.calls) + 1 == self.cancel_at:
            raise CampaignCancelledError(f"cancelled before {what}")
        self.calls.append(what)

    def run_experiment(self, *, experiment_id: int, kind: str, u_aux_m: np.ndarray | None = None) -> Trace:
        self._call(kind)
        return super().run_experiment(experiment_id=experiment_id, kind=kind, u_aux_m=u_aux_m)

    def identify_frf(self, *, experiment_id: int) -> FrequencyResponse:
        self._call("frf")
        return super().identify_frf(experiment_id=experiment_id)

    def apply_controller(self, params: ControllerParams) -> None:
        self.applied += 1
        super().apply_controller(params)


def _settings(scenario: str, iterations: int) -> CampaignSettings:
    return dataclasses.replace(load_scenario(scenario).campaign, iterations=iterations)


@pytest.fixture(scope="module")
def uncancelled() -> object:
    ex = InProcessRig(load_scenario("mass_damper").testbed(), load_scenario("mass_damper").frf)
    return run_campaign(ex, _settings("mass_damper", 4))  # type: ignore[arg-type]


def test_should_stop_ends_the_campaign_at_an_iteration_boundary(uncancelled: object) -> None:
    sc = load_scenario("mass_damper")
    ex = CancellingRig("mass_damper", cancel_at=0)  # never raises
    steps_seen: list[object] = []
    res = run_campaign(
        ex, _settings("mass_damper", 4), on_step=steps_seen.append, should_stop=lambda: len(steps_seen) >= 2
    )  # type: ignore[arg-type]
    assert res.stopped == "cancelled after 2 iterations" and len(res.steps) == 2
    assert math.isnan(res.final_cost_e)
    assert "final" not in ex.calls and ex.calls == [sc.campaign.mode] * 2
    np.testing.assert_array_equal(res.rho_history, uncancelled.rho_history[:3])  # type: ignore[attr-defined]
    assert ex.current_controller() == res.final != res.initial  # what the two iterations applied stays


def test_a_call_refused_mid_campaign_keeps_the_completed_iterations(uncancelled: object) -> None:
    ex = CancellingRig("mass_damper", cancel_at=3)  # the third experiment is refused
    res = run_campaign(ex, _settings("mass_damper", 4))  # type: ignore[arg-type]
    assert res.stopped == "cancelled after 2 iterations" and len(res.steps) == 2
    assert len(ex.calls) == 2 and "final" not in ex.calls
    assert ex.applied == sum(1 for s in res.steps if s.accepted)
    np.testing.assert_array_equal(res.rho_history, uncancelled.rho_history[:3])  # type: ignore[attr-defined]
    assert ex.current_controller() == res.final  # the controller in force is the last one applied


def test_a_feedback_campaign_cancelled_before_its_frf_has_no_step() -> None:
    ex = CancellingRig("wafer_stage", cancel_at=1)
    before = ex.current_controller()
    res = run_campaign(ex, _settings("wafer_stage", 2))  # type: ignore[arg-type]
    assert res.stopped == "cancelled after 0 iterations" and res.steps == ()
    assert ex.calls == [] and ex.applied == 0 and res.final == before == ex.current_controller()

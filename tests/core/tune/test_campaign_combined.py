"""Feedforward and feedback in one campaign (mode ``feedforward+feedback``) on the eq. (27) wafer stage."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ift_ros.core.emulate.rig import InProcessRig
from ift_ros.core.emulate.testbed import SimulatedTestbed
from ift_ros.core.emulate.trace import Trace
from ift_ros.core.model.controllers import ControllerParams
from ift_ros.core.model.lti import FloatArray
from ift_ros.core.records import campaign_from_dict, campaign_to_dict
from ift_ros.core.scenario import Scenario, load_scenario
from ift_ros.core.tune.campaign import (
    COMBINED_MODE,
    CampaignLog,
    CampaignSettings,
    campaign_cost,
    campaign_parts,
    run_campaign,
)
from ift_ros.core.tune.ift import constraint_g
from ift_ros.core.tune.tuning import CampaignResult
from ift_ros.errors import InvalidParameterError

FB_NAMES = ("kp", "fd_hz", "fi_hz")
FF_NAMES = ("ff_acc", "ff_vel")


class Applied(InProcessRig):
    def __init__(self, sc: Scenario, controller: ControllerParams | None = None) -> None:
        tb = sc.testbed() if controller is None else SimulatedTestbed(sc.stage, sc.trajectory, controller)
        super().__init__(tb, sc.frf)
        self.applied: list[ControllerParams] = []
        self.ids: list[int] = []

    def apply_controller(self, params: ControllerParams) -> None:
        super().apply_controller(params)
        self.applied.append(params)

    def run_experiment(self, *, experiment_id: int, kind: str, u_aux_m: FloatArray | None = None) -> Trace:
        self.ids.append(experiment_id)
        return super().run_experiment(experiment_id=experiment_id, kind=kind, u_aux_m=u_aux_m)


Combined = tuple["Applied", CampaignLog, CampaignResult]


@pytest.fixture(scope="module")
def sc() -> Scenario:
    return load_scenario("wafer_stage_ff_fb")


@pytest.fixture(scope="module")
def combined(sc: Scenario) -> Combined:
    ex = Applied(sc)
    log = CampaignLog()
    res = run_campaign(ex, sc.campaign, log=log)
    return ex, log, res


def test_the_scenario_asks_for_the_combined_mode(sc: Scenario) -> None:
    assert sc.campaign.mode == COMBINED_MODE
    assert campaign_parts(sc.campaign) == (("feedforward", 3), ("feedback", 10), ("feedforward", 2))
    assert campaign_parts(dataclasses.replace(sc.campaign, feedforward_after=0)) == (
        ("feedforward", 3),
        ("feedback", 10),
    )
    assert campaign_from_dict(campaign_to_dict(sc.campaign)) == sc.campaign


def test_parts_run_in_order_with_one_frf_and_consecutive_ids(sc: Scenario, combined: Combined) -> None:
    ex, log, res = combined
    names = [s.parameter_names for s in res.steps]
    assert names == [FF_NAMES] * 3 + [FB_NAMES] * 10 + [FF_NAMES] * 2
    assert [s.iteration for s in res.steps] == list(range(15))
    assert res.stopped == "completed" and res.mode == COMBINED_MODE
    assert log.frf is not None
    # the FRF (id 1, not through run_experiment), 3 feedforward experiments, 10 triples, 2 feedforward, the final
    assert ex.ids == list(range(2, 38))
    assert res.parameter_names == FF_NAMES + FB_NAMES
    h = res.rho_history
    assert h.shape == (16, 5)
    np.testing.assert_array_equal(h[0], [0.0, 0.0, 8e6, 80.0, 20.0])
    np.testing.assert_array_equal(h[-1], [*res.final.rho_feedforward, *res.final.rho_feedback])
    assert np.all(h[:4, 2:] == h[0, 2:])  # the feedforward part leaves the feedback alone
    assert np.all(h[4:14, :2] == h[3, :2])  # and the feedback part the feedforward


def test_each_part_is_the_single_mode_campaign(sc: Scenario, combined: Combined) -> None:
    """The same steps as a feedforward campaign, then a feedback campaign started where it ended (same ids)."""
    _, _, res = combined
    ff_settings = dataclasses.replace(sc.campaign, mode="feedforward", iterations=3, first_experiment_id=2)
    ff = run_campaign(Applied(sc), ff_settings)
    for a, b in zip(ff.steps, res.steps[:3], strict=True):
        np.testing.assert_array_equal(a.rho_next, b.rho_next)
    # alone, the feedback campaign would measure its FRF at id 4 (another noise realisation): it is given the
    # combined campaign's (id 1), so that its decisions can be compared exactly
    fb_ex = Applied(sc, ff.final)
    fb_ex.identify_frf = lambda *, experiment_id: Applied(sc).identify_frf(experiment_id=1)  # type: ignore[method-assign]
    fb = run_campaign(fb_ex, dataclasses.replace(sc.campaign, mode="feedback", iterations=10, first_experiment_id=4))
    for a, b in zip(fb.steps, res.steps[3:13], strict=True):
        np.testing.assert_array_equal(a.rho_next, b.rho_next)
        assert a.gamma == b.gamma


def test_every_applied_feedback_set_passed_the_gate(sc: Scenario, combined: Combined) -> None:
    ex, log, _ = combined
    fb = sc.campaign.feedback
    g = [constraint_g(p, log.frf, fb.bound) for p in ex.applied]  # type: ignore[arg-type]
    assert len(ex.applied) == 15
    assert max(g) <= fb.epsilon_db


def test_both_beat_each_part_alone(sc: Scenario, combined: Combined) -> None:
    """J_e on the same evaluation experiment: feedforward+feedback below feedforward alone and feedback alone."""
    _, _, res = combined

    def j_e(p: ControllerParams) -> float:
        tr = SimulatedTestbed(sc.stage, sc.trajectory, p).run(experiment_id=10**9)
        return campaign_cost(tr, sc.trajectory, sc.campaign)

    ff = run_campaign(Applied(sc), dataclasses.replace(sc.campaign, mode="feedforward", iterations=5))
    fb = run_campaign(Applied(sc), dataclasses.replace(sc.campaign, mode="feedback"))
    both = j_e(res.final)
    assert both < j_e(ff.final) and both < j_e(fb.final) < j_e(sc.controller)


def test_a_cancel_in_the_feedback_part_keeps_the_completed_steps(sc: Scenario) -> None:
    n = 0

    def stop() -> bool:
        nonlocal n
        n += 1
        return n > 5  # before the sixth iteration: the third of the feedback part

    res = run_campaign(Applied(sc), sc.campaign, should_stop=stop)
    assert res.stopped == "cancelled after 5 iterations" and len(res.steps) == 5
    assert [s.parameter_names for s in res.steps] == [FF_NAMES] * 3 + [FB_NAMES] * 2


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"mode": "feedback+feedforward"}, "mode"),
        ({"feedforward_before": -1}, "feedforward_before"),
        ({"feedforward_after": 201}, "feedforward_after"),
        ({"feedforward_after": 1.5}, "feedforward_after"),
    ],
)
def test_bad_settings_are_refused_by_name(kwargs: dict[str, object], name: str) -> None:
    with pytest.raises(InvalidParameterError) as exc:
        CampaignSettings(**kwargs)  # type: ignore[arg-type]
    assert exc.value.name == name

"""No controller the measured FRF calls unsafe reaches the stage."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import ift_ros.core.tune.campaign as campaign_mod
import ift_ros.core.tune.ift as ift_mod
from ift_ros.core.emulate.rig import InProcessRig
from ift_ros.core.identify.stability import closed_loop_poles
from ift_ros.core.model.controllers import realise
from ift_ros.core.scenario import load_scenario
from ift_ros.core.tune.campaign import run_campaign
from ift_ros.core.tune.ift import SensitivityBound
from ift_ros.core.tune.safety import check_controller
from ift_ros.errors import IftRosError


class CountingRig(InProcessRig):
    def __init__(self, *a: object, **k: object) -> None:
        super().__init__(*a, **k)  # type: ignore[arg-type]
        self.applied: list[object] = []

    def apply_controller(self, params):  # type: ignore[no-untyped-def]
        self.applied.append(params)
        super().apply_controller(params)


def test_check_controller_reasons() -> None:
    sc = load_scenario("wafer_stage")
    frf = sc.rig().identify_frf(experiment_id=1)
    ok = check_controller(sc.controller, frf, bound=SensitivityBound(9.5))
    assert ok.safe and ok.g_db < 0
    hot = check_controller(sc.controller.with_feedback([1.8e7, 100.0, 50.0]), frf, bound=SensitivityBound(9.5))
    assert not hot.safe and "sensitivity bound" in hot.reason and f"{hot.g_db:.3f}" in hot.reason
    wild = sc.controller.with_feedback([2e8, 100.0, 50.0])
    ss = sc.stage.plant.ss
    assert np.max(np.abs(closed_loop_poles(ss.a, ss.b, ss.c, realise(wild)))) > 1  # truly unstable
    v = check_controller(wild, frf, bound=None)
    assert not v.safe and "unstable" in v.reason


@pytest.mark.parametrize("constrained", [True, False])
def test_an_unsafe_candidate_is_never_applied_and_the_campaign_says_why(
    monkeypatch: pytest.MonkeyPatch, constrained: bool
) -> None:
    """Even unconstrained IFT (no bound) never applies a set the measured FRF calls unstable."""
    sc = load_scenario("wafer_stage")
    fb = dataclasses.replace(sc.campaign.feedback, constrained=constrained)
    settings = dataclasses.replace(sc.campaign, feedback=fb)
    real_update = ift_mod.feedback_update
    calls = {"n": 0}

    def rogue(params, traces, frf, trajectory, settings, **kw):  # type: ignore[no-untyped-def]
        step, new = real_update(params, traces, frf, trajectory, settings, **kw)
        calls["n"] += 1
        if calls["n"] == 2:  # a buggy tuner proposes an unstable controller in iteration 1
            bad = params.with_feedback([2e8, 100.0, 50.0])
            return dataclasses.replace(step, rho_next=bad.rho_feedback), bad
        return step, new

    monkeypatch.setattr(campaign_mod, "feedback_update", rogue)
    ex = CountingRig(sc.testbed(), sc.frf)
    res = run_campaign(ex, settings)
    assert "refused" in res.stopped and "unstable" in res.stopped
    assert len(res.steps) == 2 and not res.steps[1].accepted and "refused" in res.steps[1].note
    assert len(ex.applied) == 1  # iteration 0's set only
    assert ex.current_controller() == ex.applied[0] == res.final
    assert all(p.kp < 1e8 for p in ex.applied)  # type: ignore[attr-defined]


def test_an_unstable_initial_controller_never_gets_an_frf() -> None:
    """Measuring the FRF with an unstable loop trips the stage interlock instead of running on."""
    sc = load_scenario("wafer_stage")
    tb = sc.testbed()
    tb.apply(sc.controller.with_feedback([2e8, 100.0, 50.0]))
    with pytest.raises(IftRosError, match="aborted"):
        run_campaign(InProcessRig(tb, sc.frf), sc.campaign)


def test_the_gate_judges_a_campaigns_set_on_the_bound_it_promised() -> None:
    """The paper-1 optimum for 9.5 dB (true max|S| 9.53 dB) passes the gate's own 9.5 dB but not a campaign that
    promised 7.5 dB; with no FRF, the gate off, or the loop unchanged, the gate does not act."""
    from ift_ros.core.tune.safety import GateSettings, judge

    sc = load_scenario("wafer_stage")
    frf = sc.rig().identify_frf(experiment_id=1)
    tuned = sc.controller.with_feedback([1.3526e7, 99.128, 51.521])
    gate = GateSettings()
    own = judge(sc.controller, tuned, frf, gate)
    assert own is not None and own.safe
    promised = judge(sc.controller, tuned, frf, gate, campaign_bound=SensitivityBound(7.5), campaign_epsilon_db=0.5)
    assert promised is not None and not promised.safe and promised.g_db > 0.5
    assert judge(sc.controller, tuned, None, gate) is None
    assert judge(sc.controller, tuned, frf, dataclasses.replace(gate, enforce=False)) is None
    assert judge(sc.controller, dataclasses.replace(sc.controller, ff_acc=1.0), frf, gate) is None
    unbounded = judge(sc.controller, tuned, frf, dataclasses.replace(gate, check_bound=False))
    assert unbounded is not None and unbounded.safe and np.isnan(unbounded.g_db)

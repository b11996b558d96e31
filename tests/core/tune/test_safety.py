"""No controller the measured FRF calls unsafe reaches the stage."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import scipy.signal as sig

import ift_ros.core.tune.campaign as campaign_mod
import ift_ros.core.tune.ift as ift_mod
from ift_ros.core.emulate.rig import InProcessRig
from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.identify.stability import closed_loop_poles
from ift_ros.core.model.controllers import ControllerParams, LowPass, Notch, RippleCompensation, realise
from ift_ros.core.model.lti import ComplexArray, FloatArray
from ift_ros.core.scenario import load_scenario
from ift_ros.core.tune.campaign import run_campaign
from ift_ros.core.tune.ift import SensitivityBound
from ift_ros.core.tune.safety import GateSettings, campaign_within_gate, check_controller, feedback_part, judge
from ift_ros.errors import IftRosError, InvalidParameterError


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


# -- the gate's decisions on a synthetic FRF whose |S| is computed here with scipy ------------------------------

TS_S = 1e-4
MASS_KG = 18.56
F_HZ = np.logspace(0.0, np.log10(4500.0), 300)
PID = ControllerParams(kp=8e6, fd_hz=80.0, fi_hz=20.0, lowpass=LowPass(1400.0, 0.8), ts_s=TS_S)
"""Certainly stable on :data:`FRF` (the gate's Nyquist test and the closed-loop roots agree), max|S| 1.7 dB."""
WILD = PID.with_feedback([2e9, 100.0, 50.0])
"""Two closed-loop roots outside the unit circle with the rigid body."""
NOTCH = Notch(fz_hz=1100.0, zeta_z=0.12, fp_hz=900.0, zeta_p=0.20)


def _rigid_body(f_hz: FloatArray) -> ComplexArray:
    """The zero-order-hold image of ``1/(m s^2)``: ``Ts^2 (z + 1) / (2 m (z - 1)^2)`` on the unit circle."""
    z = np.exp(2j * np.pi * f_hz * TS_S)
    return np.asarray(TS_S**2 * (z + 1.0) / (2.0 * MASS_KG * (z - 1.0) ** 2))


FRF = FrequencyResponse(F_HZ, _rigid_body(F_HZ), np.ones_like(F_HZ), method="synthetic ZOH rigid body")


def _c_scipy(params: ControllerParams, f_hz: FloatArray) -> ComplexArray:
    _, h = sig.sosfreqz(realise(params).sos, worN=f_hz, fs=1.0 / params.ts_s)
    return np.asarray(h)


def _peak_s_db(params: ControllerParams, frf: FrequencyResponse = FRF) -> float:
    """max |1/(1 + C P)| in dB over the FRF's points, with C from scipy.signal."""
    return float(np.max(20.0 * np.log10(np.abs(1.0 / (1.0 + _c_scipy(params, frf.f_hz) * frf.response)))))


def _closed_loop_radius(params: ControllerParams) -> float:
    """Largest |root| of ``den_C den_P + num_C num_P`` with the ZOH rigid body (polynomials in z^-1)."""
    b_c, a_c = sig.sos2tf(realise(params).sos)
    k = TS_S**2 / (2.0 * MASS_KG)
    char = np.polyadd(np.convolve(a_c, [1.0, -2.0, 1.0]), np.convolve(b_c, [0.0, k, k]))
    return float(np.max(np.abs(np.roots(char))))


PEAK_DB = _peak_s_db(PID)
GATE = GateSettings(sb_db=9.5, epsilon_db=0.5)
CURRENT = PID.with_feedback([7e6, 80.0, 20.0])


def test_the_synthetic_loops_are_what_the_tests_take_them_for() -> None:
    assert _closed_loop_radius(PID) < 1.0 and _closed_loop_radius(WILD) > 1.0
    assert 1.0 < PEAK_DB < 3.0  # so S_b = PEAK_DB - 1.01 stays a valid (positive) bound


def test_an_uncertain_nyquist_verdict_is_refused_with_its_reason() -> None:
    """An FRF that stops at 98 Hz, where |L| = 1.62 > 0.3, cannot certify a loop that is in fact stable and far
    inside the bound: the gate refuses it, saying the FRF cannot certify it (not that it is unstable)."""
    short = FRF.band(1.0, 100.0)
    tail = abs(_c_scipy(PID, short.f_hz[-1:])[0] * short.response[-1])
    assert tail > 0.3 and _peak_s_db(PID, short) < 9.5 + 0.5
    expected = (
        "stability cannot be certified on the measured FRF: "
        f"|L| = {tail:.2f} at the FRF's upper edge {short.f_hz[-1]:g} Hz: the band above is not covered"
    )
    for bound in (SensitivityBound(9.5), None):
        v = check_controller(PID, short, bound=bound)
        assert v.safe is False and not v.stability.certain and v.reason == expected
    # the refused verdict still reports g on the FRF it has (computed apart from the gate, with scipy's C)
    assert check_controller(PID, short, bound=SensitivityBound(9.5)).g_db == pytest.approx(
        _peak_s_db(PID, short) - 9.5, abs=1e-9
    )
    judged = judge(CURRENT, PID, short, GATE)
    assert judged is not None and not judged.safe and judged.reason == expected
    stability_only = judge(CURRENT, PID, short, dataclasses.replace(GATE, check_bound=False))
    assert stability_only is not None and not stability_only.safe and stability_only.reason == expected


def test_an_unstable_loop_is_refused_as_unstable_and_reports_its_g() -> None:
    v = check_controller(WILD, FRF, bound=SensitivityBound(9.5))
    assert v.safe is False and v.stability.certain and not v.stability.stable
    assert v.reason.startswith("unstable on the measured FRF: ") and v.reason.endswith(v.stability.reason)
    assert v.g_db == pytest.approx(_peak_s_db(WILD) - 9.5, abs=1e-9)
    bare = check_controller(WILD, FRF, bound=None)
    assert not bare.safe and bare.reason.startswith("unstable on the measured FRF: ") and math.isnan(bare.g_db)


def test_a_stable_loop_without_a_bound_is_safe_whatever_its_sensitivity() -> None:
    v = check_controller(PID, FRF, bound=None)
    assert (v.safe, v.reason, v.stability.certain, v.stability.stable) == (True, "", True, True)
    assert math.isnan(v.g_db)


@pytest.mark.parametrize("epsilon_db", [0.5, 2.0, None])
@pytest.mark.parametrize("delta_db", [0.01, -0.01])
def test_check_controller_refuses_g_just_above_epsilon_and_accepts_it_just_below(
    epsilon_db: float | None, delta_db: float
) -> None:
    """S_b = max|S| - epsilon - delta gives g = epsilon + delta; ``epsilon_db`` left out is 0.5 dB."""
    eps = 0.5 if epsilon_db is None else epsilon_db
    bound = SensitivityBound(PEAK_DB - eps - delta_db)
    if epsilon_db is None:
        v = check_controller(PID, FRF, bound=bound)
    else:
        v = check_controller(PID, FRF, bound=bound, epsilon_db=epsilon_db)
    assert v.g_db == pytest.approx(eps + delta_db, abs=1e-9)
    assert v.safe is (delta_db < 0)
    if delta_db > 0:
        assert v.reason == (
            f"violates the sensitivity bound on the measured FRF: g = {eps + delta_db:.3f} dB > epsilon = {eps} dB"
        )
        assert v.stability.certain and v.stability.stable
    else:
        assert v.reason == ""


def test_g_equal_to_epsilon_is_accepted() -> None:
    """The rule is g <= epsilon: a g exactly at epsilon passes, the next float below it as epsilon does not."""
    bound = SensitivityBound(PEAK_DB - 0.5)
    g = check_controller(PID, FRF, bound=bound).g_db
    assert g == pytest.approx(0.5, abs=1e-9)
    assert check_controller(PID, FRF, bound=bound, epsilon_db=g).safe
    assert not check_controller(PID, FRF, bound=bound, epsilon_db=math.nextafter(g, 0.0)).safe


@pytest.mark.parametrize("epsilon_db", [0.5, 1.0])
@pytest.mark.parametrize("delta_db", [0.01, -0.01])
def test_judge_holds_a_set_to_the_gates_own_bound_at_its_threshold(epsilon_db: float, delta_db: float) -> None:
    """No campaign: the gate's S_b and epsilon decide, g = epsilon + delta."""
    gate = GateSettings(sb_db=PEAK_DB - epsilon_db - delta_db, epsilon_db=epsilon_db)
    v = judge(CURRENT, PID, FRF, gate)
    assert v is not None and v.safe is (delta_db < 0)
    assert v.g_db == pytest.approx(epsilon_db + delta_db, abs=1e-9)


@pytest.mark.parametrize(
    ("campaign_epsilon_db", "g_db", "safe"),
    [
        (0.2, 0.21, False),  # the gate's own 0.5 dB would accept it
        (0.2, 0.19, True),
        (0.2, 0.35, False),
        (1.0, 0.99, True),
        (1.0, 0.75, True),  # the gate's own 0.5 dB would refuse it
        (1.0, 1.01, False),
        (None, 0.51, False),  # no campaign epsilon: the gate's 0.5 dB
        (None, 0.49, True),
    ],
)
def test_judge_holds_a_campaigns_set_to_the_campaigns_bound_and_epsilon(
    campaign_epsilon_db: float | None, g_db: float, safe: bool
) -> None:
    """The gate's own bound (9.5 dB) accepts the set by 8 dB; the campaign's S_b = max|S| - g decides."""
    bound = SensitivityBound(PEAK_DB - g_db)
    v = judge(CURRENT, PID, FRF, GATE, campaign_bound=bound, campaign_epsilon_db=campaign_epsilon_db)
    assert v is not None and v.safe is safe
    assert v.g_db == pytest.approx(g_db, abs=1e-9)


def test_judge_with_the_bound_check_off_judges_stability_only() -> None:
    """check_bound false: a set far above every bound passes if stable (g not computed); an unstable one does not,
    with or without a campaign's bound."""
    gate = GateSettings(sb_db=0.1, epsilon_db=0.0, check_bound=False)
    tight = SensitivityBound(0.1)
    for kw in ({}, {"campaign_bound": tight, "campaign_epsilon_db": 0.0}):
        v = judge(CURRENT, PID, FRF, gate, **kw)  # type: ignore[arg-type]
        assert v is not None and v.safe and math.isnan(v.g_db)
        w = judge(CURRENT, WILD, FRF, gate, **kw)  # type: ignore[arg-type]
        assert w is not None and not w.safe and w.reason.startswith("unstable on the measured FRF: ")
    on = judge(CURRENT, PID, FRF, dataclasses.replace(gate, check_bound=True))
    assert on is not None and not on.safe and on.g_db == pytest.approx(PEAK_DB - 0.1, abs=1e-9)


_RIPPLE = RippleCompensation(kc=1.0, w0_rad_per_m=100.0, a=(0.1,), b=(0.0,))
_BASE = dataclasses.replace(PID, notches=(NOTCH,), ff_acc=18.5)


@pytest.mark.parametrize(
    ("change", "judged"),
    [
        ({"kp": 7.9e6}, True),
        ({"fd_hz": 81.0}, True),
        ({"fi_hz": 21.0}, True),
        ({"lowpass": LowPass(1300.0, 0.8)}, True),
        ({"lowpass": LowPass(1400.0, 0.7)}, True),
        ({"notches": ()}, True),
        ({"notches": (dataclasses.replace(NOTCH, fz_hz=1200.0),)}, True),
        ({"notches": (NOTCH, NOTCH)}, True),
        ({"notch_gain": "squared"}, True),
        ({"ts_s": 2e-4}, True),
        ({"ff_acc": 18.6}, False),
        ({"ff_vel": 1.0}, False),
        ({"ripple": _RIPPLE}, False),
        ({"extra": {"note": 1.0}}, False),
    ],
)
def test_judge_acts_on_a_change_of_the_feedback_loop_only(change: dict[str, object], judged: bool) -> None:
    """Every field the feedback loop is made of (alone) is judged; feedforward and ripple changes are not."""
    candidate = dataclasses.replace(_BASE, **change)  # type: ignore[arg-type]
    v = judge(_BASE, candidate, FRF, GATE)
    assert (v is not None) is judged
    assert (feedback_part(candidate) != feedback_part(_BASE)) is judged


def test_the_gate_settings_defaults_and_ranges() -> None:
    g = GateSettings()
    assert (g.enforce, g.check_bound, g.sb_db, g.epsilon_db) == (True, True, 9.5, 0.5)
    assert g.bound == SensitivityBound(9.5)
    assert GateSettings(sb_db=7.25).bound == SensitivityBound(7.25)
    GateSettings(sb_db=60.0, epsilon_db=0.0)
    GateSettings(sb_db=1e-9, epsilon_db=20.0)
    for bad in ({"sb_db": 0.0}, {"sb_db": 60.001}, {"epsilon_db": -0.001}, {"epsilon_db": 20.001}):
        with pytest.raises(InvalidParameterError):
            GateSettings(**bad)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("sb_db", "epsilon_db", "allowed"),
    [
        (9.5, 0.5, True),  # the same S_b + epsilon (10 dB)
        (10.0, 0.0, True),
        (9.0, 1.0, True),
        (9.0, 0.5, True),
        (9.5 + 0.5e-9, 0.5, True),  # within the 1e-9 dB of rounding allowed
        (9.5 + 2e-9, 0.5, False),
        (9.5, 0.5 + 2e-9, False),
        (9.51, 0.5, False),
        (9.0, 1.01, False),
    ],
)
def test_a_campaign_is_refused_once_its_sb_plus_epsilon_exceeds_the_gates(
    sb_db: float, epsilon_db: float, allowed: bool
) -> None:
    try:
        campaign_within_gate(SensitivityBound(sb_db), epsilon_db, GATE, what="feedback.sb_db")
    except InvalidParameterError as err:
        assert not allowed and err.name == "feedback.sb_db" and err.value == sb_db
    else:
        assert allowed


def test_a_refused_constant_campaign_bound_says_by_how_much_and_what_the_gate_accepts() -> None:
    with pytest.raises(InvalidParameterError) as err:
        campaign_within_gate(SensitivityBound(10.25), 0.5, GATE, what="sb_db")
    assert err.value.allowed == (
        "with epsilon_db=0.5 it allows max|S| up to 0.75 dB more than the controller's safety gate accepts "
        "(S_b + epsilon must stay <= 10 dB: safety.sb_db 9.5 + safety.epsilon_db 0.5); tighten the campaign's "
        "bound or raise the gate's"
    )


def test_a_gate_that_does_not_enforce_or_check_the_bound_refuses_no_campaign() -> None:
    loose = SensitivityBound(40.0)
    campaign_within_gate(loose, 5.0, dataclasses.replace(GATE, enforce=False), what="sb_db")
    campaign_within_gate(loose, 5.0, dataclasses.replace(GATE, check_bound=False), what="sb_db")
    with pytest.raises(InvalidParameterError):
        campaign_within_gate(loose, 5.0, GATE, what="sb_db")


@pytest.mark.parametrize("delta_db", [0.01, -0.01])
def test_judge_holds_a_set_to_a_campaigns_curve_at_its_threshold(delta_db: float) -> None:
    """A curve rising from 1 dB at 1 Hz to 3 dB at 4.5 kHz, linear in log f, shifted so that
    max(|S|_dB - S_b(f)) (computed here with numpy) is epsilon + delta."""
    sdb = 20.0 * np.log10(np.abs(1.0 / (1.0 + _c_scipy(PID, F_HZ) * FRF.response)))
    f_pts, v_pts = np.array([1.0, 4500.0]), np.array([1.0, 3.0])
    curve = np.interp(np.log10(F_HZ), np.log10(f_pts), v_pts)
    shift = float(np.max(sdb - curve)) - 0.2 - delta_db
    assert shift > -1.0  # the curve stays positive
    bound = SensitivityBound(tuple((float(f), float(v + shift)) for f, v in zip(f_pts, v_pts, strict=True)))
    v = judge(CURRENT, PID, FRF, GATE, campaign_bound=bound, campaign_epsilon_db=0.2)
    assert v is not None and v.safe is (delta_db < 0)
    assert v.g_db == pytest.approx(0.2 + delta_db, abs=1e-9)


def test_a_campaign_curve_is_refused_where_it_rises_above_the_gate() -> None:
    """A curve that touches the gate's 9.5 dB at its middle breakpoint (100 Hz) is allowed; 0.01 dB higher there it
    is refused, naming 100 Hz."""
    campaign_within_gate(SensitivityBound(((1.0, 8.0), (100.0, 9.5), (1000.0, 8.0))), 0.5, GATE, what="sb_db")
    with pytest.raises(InvalidParameterError) as err:
        campaign_within_gate(SensitivityBound(((1.0, 8.0), (100.0, 9.51), (1000.0, 8.0))), 0.5, GATE, what="sb_db")
    assert "up to 0.01 dB more at 100 Hz than" in err.value.allowed

"""Snap feedforward ``ff_snap s_r`` on a flexible stage, and its tuning the way of paper 2.

The stage is a 20 kg rigid body with one collocated mode (640 Hz, damping 0.02, modal gain 0.5), no delay, under
the safe PID of ``modal_stage_low_mode.yaml``. Its inverse at low frequency is
``P(s)^-1 = m s^2 + d4 s^4 + ...`` with ``d4 = -m sum_k g_k / w_k^2`` (the modes' static compliance): the oracle
for ``ff_snap``, checked against the power series of the plant's own transfer function.

Measured (noise-free, ff_acc = m): the reference-induced ``e'e`` of a snap-limited move falls from 1.26e-12 m^2 to
7.6e-15 m^2 (0.60 %) with ``ff_snap = d4`` at ``s_max = 1e6 m/s^4``, from 9.9e-13 to 7.6e-16 m^2 (0.077 %) at
``2e5 m/s^4``; tuning ``(ff_acc, ff_vel, ff_snap)`` from ``ff_acc = 19.94 kg`` with 0.3 nm sensor noise reaches
``ff_snap / d4 = 1.007`` after six iterations at ``2e5 m/s^4``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ift_ros.core.declare import SETTING
from ift_ros.core.emulate.testbed import SimulatedTestbed, StageModel
from ift_ros.core.emulate.trace import Trace
from ift_ros.core.model.controllers import ControllerParams, LowPass, feedforward_names
from ift_ros.core.model.disturbances import DisturbanceModel
from ift_ros.core.model.lti import FloatArray
from ift_ros.core.model.modal import ModalStage, Mode
from ift_ros.core.model.trajectories import JerkProfile, SnapProfile, point_to_point, snap_limited
from ift_ros.core.scenario import parse_scenario
from ift_ros.core.tune.campaign import rho_of, run_campaign
from ift_ros.core.tune.feedforward import feedforward_force, feedforward_regressors
from ift_ros.core.tune.ff_tuning import (
    FeedforwardSettings,
    feedforward_sensitivity,
    feedforward_update,
    higher_derivatives_ahead,
)
from ift_ros.errors import InvalidParameterError

TS_S = 1e-4
MASS_KG = 20.0
MODE = Mode(f_hz=640.0, damping=0.02, gain=0.5)
STAGE = ModalStage(mass_kg=MASS_KG, modes=(MODE,))
D4_N_S4_M = -MASS_KG * MODE.gain / (2.0 * np.pi * MODE.f_hz) ** 2
"""The compliance-optimal ff_snap, N s^4/m: the s^4 coefficient of P(s)^-1."""
SNAP_NAMES = ("ff_acc", "ff_vel", "ff_snap")


def pid(*, ff_acc: float = 0.0, ff_vel: float = 0.0, ff_snap: float = 0.0) -> ControllerParams:
    """``modal_stage_low_mode.yaml``'s safe start (about 60 Hz crossover on 20 kg), with this feedforward."""
    return ControllerParams(
        kp=9.0e5, fd_hz=20.0, fi_hz=6.0, lowpass=LowPass(300.0, 0.7), ff_acc=ff_acc, ff_vel=ff_vel, ff_snap=ff_snap
    )


def third_order() -> JerkProfile:
    """0.25 m/s scan, 5 m/s^2, 1000 m/s^3 (tj = 5 ms), 0.1 s scan, 50 ms settle."""
    return point_to_point(
        scan_velocity_m_s=0.25, a_max_m_s2=5.0, j_max_m_s3=1e3, scan_time_s=0.1, lead_time_s=0.005, settle_time_s=0.05
    )


def move(s_max_m_s4: float) -> SnapProfile:
    return snap_limited(third_order(), s_max_m_s4=s_max_m_s4)


def make_testbed(traj: JerkProfile, params: ControllerParams, noise_m: float = 0.0) -> SimulatedTestbed:
    stage = StageModel(STAGE.plant(TS_S), DisturbanceModel(sensor_noise_rms_m=noise_m, seed=3))
    return SimulatedTestbed(stage, traj, params)


def error_energy(trace: Trace) -> float:
    """``e'e`` in m^2 over the whole experiment."""
    assert trace.ok, trace.message
    e = np.asarray(trace.r_m - trace.y_m)
    return float(e @ e)


# -- the setting and the force --------------------------------------------------------------------------------
def test_ff_snap_is_declared_with_its_unit_range_and_default() -> None:
    assert pid().ff_snap == 0.0
    field = {f.name: f for f in dataclasses.fields(ControllerParams)}["ff_snap"]
    decl = field.metadata[SETTING]
    assert (decl.unit, decl.lo, decl.hi) == ("N s^4/m", -1e9, 1e9)
    for bad in (float("nan"), float("inf"), 1e9, -2e9):
        with pytest.raises(InvalidParameterError, match="ff_snap"):
            pid(ff_snap=bad)


def test_the_feedforward_force_by_hand() -> None:
    """On ``[0, tau]`` of a ramp that starts at rest: s = 1e5, a = s t^2/2, v = s t^3/6, read at t + Ts/2."""
    traj = snap_limited(JerkProfile((0.01, 0.005, 0.01), (100.0, 0.0, -100.0)), s_max_m_s4=1e5)
    params = pid(ff_acc=2.0, ff_vel=3.0, ff_snap=5e-7)
    t = np.array([2e-4, 5e-4])
    tf = t + 0.5 * TS_S
    expected = 2.0 * (1e5 * tf**2 / 2.0) + 3.0 * (1e5 * tf**3 / 6.0) + 5e-7 * 1e5
    np.testing.assert_allclose(feedforward_force(params, traj, t), expected, rtol=1e-12)
    np.testing.assert_allclose(feedforward_regressors(traj, t, TS_S, SNAP_NAMES)[2], [1e5, 1e5], rtol=1e-12)
    # a third-order reference has no snap: the gain adds nothing
    third = point_to_point(scan_velocity_m_s=0.1, a_max_m_s2=1.0, j_max_m_s3=10.0, scan_time_s=0.1)
    tt = np.linspace(0.0, third.duration_s, 50)
    np.testing.assert_array_equal(
        feedforward_force(params, third, tt), feedforward_force(dataclasses.replace(params, ff_snap=0.0), third, tt)
    )


def test_feedforward_names_and_vectors() -> None:
    assert feedforward_names(()) == ("ff_acc", "ff_vel")
    p = pid().with_feedforward_vector(SNAP_NAMES, [1.0, 2.0, -3e-7])
    assert (p.ff_acc, p.ff_vel, p.ff_snap) == (1.0, 2.0, -3e-7)
    np.testing.assert_array_equal(p.feedforward_vector(("ff_snap", "ff_acc")), [-3e-7, 1.0])
    for bad, needle in ((("ff_jolt",), "unknown"), (("ff_acc", "ff_acc"), "twice"), ("ff_acc", "list")):
        with pytest.raises(InvalidParameterError, match=needle):
            feedforward_names(bad)  # type: ignore[arg-type]
    with pytest.raises(InvalidParameterError, match="needs 3 values"):
        pid().with_feedforward_vector(SNAP_NAMES, [1.0, 2.0])
    with pytest.raises(InvalidParameterError, match="ff_jolt"):
        FeedforwardSettings(parameters=("ff_jolt",)).validated()
    assert FeedforwardSettings().parameters == ("ff_acc", "ff_vel")


# -- the oracle ------------------------------------------------------------------------------------------------
def inverse_series(num: FloatArray, den: FloatArray, order: int) -> FloatArray:
    """Coefficients ``c_0 .. c_order`` of ``den(s) / num(s) = sum c_k s^k`` (``num(0) != 0``), from
    ``num * c = den`` in ascending powers (numpy.polynomial)."""
    a = np.polynomial.polynomial.Polynomial(num[::-1])
    b = np.polynomial.polynomial.Polynomial(den[::-1])
    c = np.zeros(order + 1)
    for k in range(order + 1):
        rest = (b - a * np.polynomial.polynomial.Polynomial(c)).coef
        c[k] = (rest[k] if k < len(rest) else 0.0) / a.coef[0]
    return c


def test_the_s4_coefficient_of_the_inverse_plant_is_minus_mass_times_compliance() -> None:
    num, den = STAGE.continuous_tf()
    c = inverse_series(num, den, 5)
    np.testing.assert_allclose(c[:4], [0.0, 0.0, MASS_KG, 0.0], rtol=1e-12, atol=1e-12 * MASS_KG)
    assert c[4] == pytest.approx(D4_N_S4_M, rel=1e-9)
    # with a second, non-collocated mode the compliance is the signed sum
    two = ModalStage(mass_kg=MASS_KG, modes=(MODE, Mode(f_hz=2750.0, damping=0.01, gain=0.15, collocated=False)))
    c2 = inverse_series(*two.continuous_tf(), 4)
    w1, w2 = 2.0 * np.pi * 640.0, 2.0 * np.pi * 2750.0
    assert c2[4] == pytest.approx(-MASS_KG * (0.5 / w1**2 - 0.15 / w2**2), rel=1e-9)


# -- what the snap term buys ---------------------------------------------------------------------------------------
@pytest.mark.parametrize(("s_max_m_s4", "ratio_max"), [(1e6, 0.01), (2e5, 0.002)])
def test_the_compliance_optimal_snap_gain_removes_most_of_the_reference_error(
    s_max_m_s4: float, ratio_max: float
) -> None:
    """No disturbance, no noise: every bit of ``e`` comes from the reference. Measured ratios 0.0060 and 0.00077."""
    traj = move(s_max_m_s4)
    tb = make_testbed(traj, pid(ff_acc=MASS_KG))
    j_rigid = error_energy(tb.run(experiment_id=0))
    tb.apply(pid(ff_acc=MASS_KG, ff_snap=D4_N_S4_M))
    j_snap = error_energy(tb.run(experiment_id=1))
    tb.apply(pid(ff_acc=MASS_KG, ff_snap=-D4_N_S4_M))
    j_wrong = error_energy(tb.run(experiment_id=2))
    assert j_snap < ratio_max * j_rigid
    assert j_wrong > 3.0 * j_rigid  # the sign matters: the opposite gain doubles the compliance error


# -- the regressor ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("half_samples", [0, 1, 2, 3])
def test_higher_derivatives_ahead_match_analytic(half_samples: int) -> None:
    ts, w = 1e-4, 2.0 * np.pi * 7.0
    t = np.arange(0.0, 1.0, ts)
    d3, d4 = higher_derivatives_ahead(np.sin(w * t), ts, half_samples)
    ta = t + 0.5 * half_samples * ts
    inner = slice(4, -4)
    np.testing.assert_allclose(d3[inner], -(w**3) * np.cos(w * ta[inner]), rtol=0.0, atol=2e-4 * w**3)
    np.testing.assert_allclose(d4[inner], w**4 * np.sin(w * ta[inner]), rtol=0.0, atol=2e-4 * w**4)


def test_the_snap_regressor_matches_resimulation_at_zero_feedforward() -> None:
    """``dy/d ff_snap`` by re-simulation against ``(y/C)''''`` (unsmoothed; measured 0.27 % relative)."""
    traj = move(1e6)
    tb = make_testbed(traj, pid())
    y0 = tb.run(experiment_id=0).y_m
    tb.apply(pid(ff_snap=1e-6))
    true = (tb.run(experiment_id=1).y_m - y0) / 1e-6
    psi = feedforward_sensitivity(pid(), y0, smoothing_hz=0.0, names=SNAP_NAMES)
    assert np.linalg.norm(psi[2] - true) < 0.01 * np.linalg.norm(true)


# -- its tuning ------------------------------------------------------------------------------------------------------
def test_tuning_with_the_snap_term_converges_near_the_analytic_gain() -> None:
    """From the fitted mass (0.3 % low), no velocity or snap gain, 0.3 nm sensor noise, six iterations."""
    traj = move(2e5)
    tb = make_testbed(traj, pid(ff_acc=19.94), noise_m=0.3e-9)
    settings = FeedforwardSettings(parameters=SNAP_NAMES)
    params = tb.controller
    costs = []
    for it in range(6):
        tr = tb.run(experiment_id=it)
        step, params = feedforward_update(params, tr, traj, settings, iteration=it)
        assert step.parameter_names == SNAP_NAMES
        tb.apply(params)
        costs.append(step.cost)
    assert params.ff_snap == pytest.approx(D4_N_S4_M, rel=0.03)  # measured 1.007
    assert params.ff_acc == pytest.approx(MASS_KG, rel=2e-4)
    assert abs(params.ff_vel) < 0.01  # N s/m; the stage has no damping
    assert costs[-1] < 0.01 * costs[0]


def test_the_snap_gain_is_not_tuned_on_a_third_order_reference() -> None:
    """A third-order reference's snap is a train of Dirac pulses that the feedforward never applies (it reads
    ``s_r = 0``): ``(y/C)''''`` would be the sensitivity to a force that does not exist. Refused, nothing updated."""
    third = third_order()
    tr = make_testbed(third, pid(ff_acc=19.94)).run(experiment_id=0)
    with pytest.raises(InvalidParameterError, match="fourth-order"):
        feedforward_update(pid(ff_acc=19.94), tr, third, FeedforwardSettings(parameters=SNAP_NAMES))


def test_a_scenario_campaign_tunes_the_snap_gain_it_names() -> None:
    """The scenario keys ``trajectory.s_max_m_s4`` and ``tuning.feedforward.parameters`` through
    :func:`run_campaign`: three gains in every step and in the history, the snap gain on its way to ``d4``."""
    data = {
        "ts_s": TS_S,
        "plant": {"type": "modal", "mass_kg": MASS_KG, "modes": [{"f_hz": 640.0, "damping": 0.02, "gain": 0.5}]},
        "controller": {"kp": 9e5, "fd_hz": 20, "fi_hz": 6, "lowpass": {"f_hz": 300, "zeta": 0.7}, "ff_acc": 19.94},
        "trajectory": {
            "type": "point_to_point",
            "scan_velocity_m_s": 0.25,
            "a_max_m_s2": 5.0,
            "j_max_m_s3": 1000.0,
            "scan_time_s": 0.1,
            "lead_time_s": 0.005,
            "settle_time_s": 0.05,
            "s_max_m_s4": 2.0e5,
        },
        "tuning": {"mode": "feedforward", "iterations": 4, "feedforward": {"parameters": list(SNAP_NAMES)}},
    }
    sc = parse_scenario(data)
    assert sc.campaign.feedforward.parameters == SNAP_NAMES
    res = run_campaign(sc.rig(), sc.campaign)
    assert res.parameter_names == SNAP_NAMES and res.rho_history.shape == (5, 3)
    np.testing.assert_array_equal(rho_of(res.final, "feedforward", feedforward=SNAP_NAMES), res.rho_history[-1])
    assert res.final.ff_snap == pytest.approx(D4_N_S4_M, rel=0.05)  # measured 0.98 after four iterations

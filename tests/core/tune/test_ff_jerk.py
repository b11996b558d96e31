"""The jerk feedforward ``ff_jerk`` (N s^3/m): the loop's delay, compensated on the reference's third derivative.

Oracle: a rigid body behind an input delay ``T`` is ``P(s) = e^{-sT} / (m s^2)``, so
``P(s)^-1 = m s^2 e^{sT} = m s^2 + m T s^3 + m T^2 s^4 / 2 + ...``: the delay-optimal ``ff_jerk`` is ``m T`` to
first order in ``T``, with no mode needed to see it. The hold's half sample is already read ahead by the
feedforward (:mod:`ift_ros.core.tune.feedforward`), so ``T`` is the plant's own delay.

Measured (noise-free, ``ff_acc = m``, 20 kg, one sample of delay, third-order move): ``e'e`` falls from 3.9e-10 m^2 to
2.3e-14 m^2 (5.9e-5 of it) with ``ff_jerk = m T``; tuning ``(ff_acc, ff_vel, ff_jerk)`` from ``ff_acc = 19.94 kg``
with 0.3 nm sensor noise reaches ``ff_jerk / (m T) = 1.004`` in four iterations.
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
from ift_ros.core.model.modal import ModalStage
from ift_ros.core.model.trajectories import JerkProfile, point_to_point
from ift_ros.core.tune.feedforward import feedforward_force, feedforward_regressors
from ift_ros.core.tune.ff_tuning import FeedforwardSettings, feedforward_sensitivity, feedforward_update
from ift_ros.errors import InvalidParameterError

TS_S = 1e-4
MASS_KG = 20.0
DELAY_S = TS_S
M_T = MASS_KG * DELAY_S
"""The delay-optimal ff_jerk, N s^3/m: the s^3 coefficient of P(s)^-1."""
JERK_NAMES = ("ff_acc", "ff_vel", "ff_jerk")


def pid(*, ff_acc: float = 0.0, ff_vel: float = 0.0, ff_jerk: float = 0.0) -> ControllerParams:
    """A safe start on 20 kg (about 60 Hz crossover), with this feedforward."""
    return ControllerParams(
        kp=9.0e5, fd_hz=20.0, fi_hz=6.0, lowpass=LowPass(300.0, 0.7), ff_acc=ff_acc, ff_vel=ff_vel, ff_jerk=ff_jerk
    )


def move() -> JerkProfile:
    """0.25 m/s scan, 5 m/s^2, 1000 m/s^3 (tj = 5 ms), 0.1 s scan, 50 ms settle."""
    return point_to_point(
        scan_velocity_m_s=0.25, a_max_m_s2=5.0, j_max_m_s3=1e3, scan_time_s=0.1, lead_time_s=0.005, settle_time_s=0.05
    )


def make_testbed(params: ControllerParams, noise_m: float = 0.0) -> SimulatedTestbed:
    plant = ModalStage(mass_kg=MASS_KG, modes=(), delay_s=DELAY_S).plant(TS_S)
    return SimulatedTestbed(StageModel(plant, DisturbanceModel(sensor_noise_rms_m=noise_m, seed=5)), move(), params)


def error_energy(trace: Trace) -> float:
    assert trace.ok, trace.message
    e = np.asarray(trace.r_m - trace.y_m)
    return float(e @ e)


def test_ff_jerk_is_declared_with_its_unit_range_and_default() -> None:
    assert pid().ff_jerk == 0.0
    decl = {f.name: f for f in dataclasses.fields(ControllerParams)}["ff_jerk"].metadata[SETTING]
    assert (decl.unit, decl.lo, decl.hi) == ("N s^3/m", -1e9, 1e9)
    for bad in (float("nan"), float("inf"), 1e9, -2e9):
        with pytest.raises(InvalidParameterError, match="ff_jerk"):
            pid(ff_jerk=bad)
    assert "ff_jerk" in feedforward_names(("ff_jerk",))
    p = pid().with_feedforward_vector(("ff_jerk", "ff_acc"), [2e-3, 19.0])
    assert (p.ff_acc, p.ff_jerk) == (19.0, 2e-3)


def test_the_jerk_force_by_hand() -> None:
    """One jerk segment of 100 m/s^3 from rest: the gain's force is ``ff_jerk * 100`` N wherever the feedforward
    reads inside it, and the other gains' terms are those of a = 100 t, v = 50 t^2 read at ``t + Ts/2``."""
    traj = JerkProfile((0.01,), (100.0,))
    t = np.arange(0.0, 0.0095, TS_S)
    tr = t + 0.5 * TS_S
    p = dataclasses.replace(pid(), ff_acc=2.0, ff_vel=3.0, ff_jerk=5e-3)
    np.testing.assert_allclose(feedforward_force(p, traj, t), 2.0 * 100.0 * tr + 3.0 * 50.0 * tr**2 + 0.5, rtol=1e-12)
    np.testing.assert_allclose(feedforward_regressors(traj, t, TS_S, ("ff_jerk",))[0], 100.0, rtol=0.0, atol=0.0)


def test_without_the_gain_the_force_is_unchanged_bit_for_bit() -> None:
    traj = move()
    t = np.arange(0.0, traj.duration_s, TS_S)
    p = pid(ff_acc=20.0, ff_vel=1.0)
    s = traj.sample(t + 0.5 * TS_S)
    np.testing.assert_array_equal(
        feedforward_force(p, traj, t), 20.0 * s.acc_m_s2 + 1.0 * s.vel_m_s + 0.0 * s.snap_m_s4
    )


def test_the_delay_optimal_jerk_gain_removes_most_of_the_reference_error() -> None:
    """No disturbance, no noise: ``ff_jerk = m T`` leaves 5.9e-5 of ``e'e`` (measured); twice the gain or none
    leaves the same error (the residual is linear in the gain's miss), the opposite sign four times it."""
    tb = make_testbed(pid(ff_acc=MASS_KG))
    j_none = error_energy(tb.run(experiment_id=0))
    energies = {}
    for k in (1.0, 2.0, -1.0):
        tb.apply(pid(ff_acc=MASS_KG, ff_jerk=k * M_T))
        energies[k] = error_energy(tb.run(experiment_id=1))
    assert energies[1.0] < 3e-4 * j_none
    assert energies[2.0] == pytest.approx(j_none, rel=0.01)
    assert energies[-1.0] == pytest.approx(4.0 * j_none, rel=0.01)


def test_the_jerk_regressor_matches_resimulation_at_zero_feedforward() -> None:
    """``dy/d ff_jerk`` by re-simulation against ``(y/C)'''`` (unsmoothed; measured 0.03 % relative)."""
    tb = make_testbed(pid())
    y0 = tb.run(experiment_id=0).y_m
    tb.apply(pid(ff_jerk=1e-3))
    true = (tb.run(experiment_id=1).y_m - y0) / 1e-3
    psi = feedforward_sensitivity(pid(), y0, smoothing_hz=0.0, names=JERK_NAMES)
    assert np.linalg.norm(psi[2] - true) < 0.003 * np.linalg.norm(true)


def test_tuning_with_the_jerk_term_converges_to_the_mass_times_the_delay() -> None:
    """From the fitted mass (0.3 % low), no velocity or jerk gain, 0.3 nm sensor noise, four iterations."""
    tb = make_testbed(pid(ff_acc=19.94), noise_m=0.3e-9)
    settings = FeedforwardSettings(parameters=JERK_NAMES)
    params = tb.controller
    costs = []
    for it in range(4):
        step, params = feedforward_update(params, tb.run(experiment_id=it), move(), settings, iteration=it)
        assert step.parameter_names == JERK_NAMES
        tb.apply(params)
        costs.append(step.cost)
    assert params.ff_jerk == pytest.approx(M_T, rel=0.02)  # measured 1.004
    assert params.ff_acc == pytest.approx(MASS_KG, rel=2e-4)
    assert abs(params.ff_vel) < 0.05  # N s/m (measured 0.008); the stage has no damping
    assert costs[-1] < 0.01 * costs[0]

"""Paper 2, section II/III.A: iterative tuning of the feedforward ``F(s) = rho1 s^2 + rho2 s``.

Everything is checked against results the tuner never computes: the plant's true ``m/k, b/k``, finite
differences of the cost by re-simulation, the sensitivity ``dy/drho`` measured by re-simulation, analytic
derivatives, and the closed loop's poles.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Callable

import numpy as np
import pytest
import scipy.signal as sig

from ift_ros.core.emulate.rig import InProcessRig
from ift_ros.core.emulate.testbed import SimulatedTestbed, StageModel
from ift_ros.core.emulate.trace import Trace
from ift_ros.core.model.controllers import ControllerParams, LowPass, realise
from ift_ros.core.model.disturbances import DisturbanceModel
from ift_ros.core.model.lti import FloatArray
from ift_ros.core.model.plants import DiscretePlant, mass_damper
from ift_ros.core.model.trajectories import JerkProfile, scan_and_return
from ift_ros.core.tune.campaign import CampaignSettings, run_campaign
from ift_ros.core.tune.ff_tuning import (
    FeedforwardSettings,
    derivatives_ahead,
    feedforward_sensitivity,
    feedforward_update,
    zeros_at_nyquist,
)
from ift_ros.core.tune.tuning import TuningStep, window_mask
from ift_ros.errors import InvalidParameterError
from tests.core.tune.rigs import DamagesOneTrace

# -- paper 2's simulation scenario (section III.A) --------------------------------------------------------------
PAPER_PLANT = (12.0, 5.3, 7.2)  # k, m, b: P(s) = 12 / (5.3 s^2 + 7.2 s)
OTHER_PLANT = (3.0, 20.0, 40.0)
# PID x LP with crossover ~36 Hz, phase margin ~65 deg on the paper's plant. kp scales with m/k so the second
# plant gets the same loop shape.
PID_GAINS = {PAPER_PLANT: 8000.0, OTHER_PLANT: 120000.0}
SENSOR_NOISE_M = 1e-9
ITERATIONS = 10


def pid(kp: float) -> ControllerParams:
    return ControllerParams(kp=kp, fd_hz=13.0, fi_hz=5.0, lowpass=LowPass(800.0, 0.7))


@pytest.fixture(scope="module")
def trajectory() -> JerkProfile:
    """Scan and return at 0.1 m/s, 0.2 m/s^2, 20 m/s^3, 0.6 s scans (peak error ~9e-6 m without feedforward)."""
    return scan_and_return(scan_velocity_m_s=0.1, a_max_m_s2=0.2, j_max_m_s3=20.0, scan_time_s=0.6)


def stage(plant: tuple[float, float, float], noise_m: float = SENSOR_NOISE_M) -> StageModel:
    k, m, b = plant
    return StageModel(mass_damper(k=k, m=m, b=b), DisturbanceModel(sensor_noise_rms_m=noise_m, seed=7))


def tracking_error(trace: Trace) -> FloatArray:
    return np.asarray(trace.r_m - trace.y_m)


Update = Callable[..., tuple[TuningStep, ControllerParams]]


def campaign(
    testbed: SimulatedTestbed, settings: FeedforwardSettings, iterations: int = ITERATIONS
) -> tuple[list[TuningStep], list[Trace]]:
    """Paper 2's loop: experiment, update, apply; a last experiment with the final parameters."""
    steps: list[TuningStep] = []
    traces: list[Trace] = []
    params = testbed.controller
    for i in range(iterations):
        tr = testbed.run(experiment_id=i)
        assert tr.ok, tr.message
        step, params = feedforward_update(params, tr, testbed.trajectory, settings, iteration=i)
        testbed.apply(params)
        steps.append(step)
        traces.append(tr)
    traces.append(testbed.run(experiment_id=iterations))
    return steps, traces


def closed_loop_poles(plant: DiscretePlant, params: ControllerParams) -> FloatArray:
    """Roots of ``den_P den_C + num_P num_C`` in ``z`` (independent of the simulator)."""
    ss = plant.ss
    num_p, den_p = sig.ss2tf(ss.a, ss.b[:, None], ss.c[None, :], np.array([[ss.d]]))
    num_c, den_c = sig.sos2tf(realise(params).sos)
    char = np.polyadd(np.polymul(den_p, den_c), np.polymul(np.ravel(num_p), num_c))
    return np.asarray(np.roots(char))


# -- the scenario itself ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("plant", [PAPER_PLANT, OTHER_PLANT])
def test_feedback_loop_is_stable_with_margin(plant: tuple[float, float, float]) -> None:
    k, m, b = plant
    p = mass_damper(k=k, m=m, b=b)
    params = pid(PID_GAINS[plant])
    assert np.max(np.abs(closed_loop_poles(p, params))) < 1.0
    f = np.logspace(0, 3.5, 4000)
    loop = p.response(f) * realise(params).response(f)
    i = int(np.argmin(np.abs(np.abs(loop) - 1.0)))
    phase_margin_deg = 180.0 + math.degrees(float(np.angle(loop[i])))
    assert 20.0 < f[i] < 60.0
    assert phase_margin_deg > 50.0
    assert np.max(np.abs(1.0 / (1.0 + loop))) < 1.5


def test_controller_has_one_nyquist_zero() -> None:
    """The half-sample bookkeeping assumes sos_inverse drops exactly the integrator's (1 + z^-1)."""
    assert zeros_at_nyquist(realise(pid(8000.0)).sos) == 1


# -- result 1: paper 2's simulation ------------------------------------------------------------------------------
@pytest.mark.parametrize("plant", [PAPER_PLANT, OTHER_PLANT])
def test_converges_to_inverse_plant(plant: tuple[float, float, float], trajectory: JerkProfile) -> None:
    k, m, b = plant
    expected = np.array([m / k, b / k])
    tb = SimulatedTestbed(stage(plant), trajectory, pid(PID_GAINS[plant]))
    steps, traces = campaign(tb, FeedforwardSettings())

    acc = window_mask(traces[0], trajectory, ("acceleration",))
    sse = [float(np.sum(tracking_error(t) ** 2)) for t in traces]
    peak_acc = [float(np.max(np.abs(tracking_error(t)[acc]))) for t in traces]
    print(f"\nplant k={k:g} m={m:g} b={b:g}: expected rho = {expected}")
    for i, (s, j, pk) in enumerate(zip([*steps, None], sse, peak_acc, strict=True)):
        rho = steps[-1].rho_next if s is None else s.rho
        print(f"  iter {i:2d} rho = [{rho[0]:.6f}, {rho[1]:.6f}]  SSE = {j:.3e} m^2  peak|e|_acc = {pk:.3e} m")

    rho_final = steps[-1].rho_next
    assert np.all(np.abs(rho_final / expected - 1.0) < 0.01)
    first_within = next(i for i, s in enumerate(steps) if np.all(np.abs(s.rho_next / expected - 1.0) < 0.01))
    assert first_within < ITERATIONS
    # Once converged it stays converged (no drift from noise).
    assert all(np.all(np.abs(s.rho_next / expected - 1.0) < 0.01) for s in steps[first_within:])
    assert sse[0] / sse[-1] > 100.0  # paper: 5.30e-9 -> 4.26e-11
    assert peak_acc[0] / peak_acc[-1] > 6.0  # paper: 7.15e-6 -> 1.13e-6 m
    assert 1e-6 < peak_acc[0] < 2e-5  # the scenario is paper-sized
    # The step records what it used: the cost is the trace's SSE, R is symmetric positive definite.
    assert steps[0].cost == pytest.approx(sse[0], rel=1e-12)
    assert np.all(np.linalg.eigvalsh(steps[0].hessian) > 0.0)


def test_cost_decreases_while_far_from_optimum(trajectory: JerkProfile) -> None:
    """Paper 2 Fig. 4: J falls with each iteration (until the sensor-noise floor N sigma^2 is reached)."""
    tb = SimulatedTestbed(stage(PAPER_PLANT), trajectory, pid(8000.0))
    _, traces = campaign(tb, FeedforwardSettings(gamma=0.5), iterations=6)
    sse = [float(np.sum(tracking_error(t) ** 2)) for t in traces]
    floor = len(traces[0]) * SENSOR_NOISE_M**2
    for before, after in itertools.pairwise(sse):
        assert after < before or after < 3.0 * floor


def test_steepest_descent_also_converges(trajectory: JerkProfile) -> None:
    """R = I (a plain gradient step) with gamma = 1/lambda_max: rho1 converges, rho2 crawls.

    J depends far more on rho1 than on rho2 (paper 2 Fig. 2); the Hessian's condition number is ~70, which is
    why the default R is Gauss-Newton."""
    k, m, b = PAPER_PLANT
    tb = SimulatedTestbed(stage(PAPER_PLANT, noise_m=0.0), trajectory, pid(8000.0))
    tr = tb.run(experiment_id=0)
    gn, _ = feedforward_update(tb.controller, tr, trajectory, FeedforwardSettings())
    gamma = 1.0 / float(np.max(np.linalg.eigvalsh(gn.hessian)))
    steps, _ = campaign(tb, FeedforwardSettings(direction="steepest", gamma=gamma), iterations=10)
    assert abs(steps[-1].rho_next[0] / (m / k) - 1.0) < 0.02
    assert steps[-1].cost < steps[0].cost / 30.0
    assert all(s1.cost < s0.cost for s0, s1 in itertools.pairwise(steps))
    assert 0.0 < steps[-1].rho_next[1] < 0.5 * b / k
    eig = np.linalg.eigvalsh(gn.hessian)
    assert eig[-1] / eig[0] > 30.0


# -- result 3: the gradient against independent computations ----------------------------------------------------
def cost_by_simulation(tb: SimulatedTestbed, base: ControllerParams, rho: FloatArray) -> float:
    tb.apply(base.with_feedforward(rho.tolist()))
    return float(np.sum(tracking_error(tb.run(experiment_id=0)) ** 2))


def test_gradient_matches_finite_difference_of_cost(trajectory: JerkProfile) -> None:
    """Noise-free: dJ/drho at rho = 0 against a central difference of J by re-simulation (J is quadratic in
    rho, so the difference is exact up to rounding for any step)."""
    tb = SimulatedTestbed(stage(PAPER_PLANT, noise_m=0.0), trajectory, pid(8000.0))
    base = tb.controller
    step, _ = feedforward_update(base, tb.run(experiment_id=0), trajectory, FeedforwardSettings())
    fd = np.empty(2)
    for i, h in enumerate((0.02, 0.02)):
        d = np.zeros(2)
        d[i] = h
        fd[i] = (cost_by_simulation(tb, base, d) - cost_by_simulation(tb, base, -d)) / (2.0 * h)
    print(f"\ngradient at rho=0: tuner {step.gradient}, finite difference {fd}, ratio {step.gradient / fd}")
    np.testing.assert_allclose(step.gradient, fd, rtol=0.01)


def test_sensitivity_matches_resimulation_at_zero(trajectory: JerkProfile) -> None:
    """psi = [(y/C)'', (y/C)'] at rho = 0 against dy/drho measured by re-simulation (e is affine in rho)."""
    tb = SimulatedTestbed(stage(PAPER_PLANT, noise_m=0.0), trajectory, pid(8000.0))
    base = tb.controller
    y0 = tb.run(experiment_id=0).y_m
    psi = feedforward_sensitivity(base, y0, smoothing_hz=0.0)
    for i in range(2):
        d = np.zeros(2)
        d[i] = 1.0
        tb.apply(base.with_feedforward(d.tolist()))
        true = tb.run(experiment_id=0).y_m - y0
        assert np.linalg.norm(psi[i] - true) / np.linalg.norm(true) < 1e-3


def test_paper_sensitivity_is_inexact_away_from_zero_but_the_fixed_point_is_the_optimum(
    trajectory: JerkProfile,
) -> None:
    """At rho = (m/k, b/k), y/C = S P (1 + F/C) r, not S P r: psi is off by F/C. The optimum is still a fixed
    point because e -> 0 there."""
    k, m, b = PAPER_PLANT
    tb = SimulatedTestbed(stage(PAPER_PLANT, noise_m=0.0), trajectory, pid(8000.0))
    opt = tb.controller.with_feedforward([m / k, b / k])
    tb.apply(opt)
    tr = tb.run(experiment_id=0)
    psi = feedforward_sensitivity(opt, tr.y_m, smoothing_hz=0.0)
    tb.apply(opt.with_feedforward([m / k + 1.0, b / k]))
    true_acc = tb.run(experiment_id=0).y_m - tr.y_m
    rel = np.linalg.norm(psi[0] - true_acc) / np.linalg.norm(true_acc)
    print(f"\nrelative error of (y/C)'' at the optimum: {rel:.3f}")
    assert rel > 0.05
    step, _ = feedforward_update(opt, tr, trajectory, FeedforwardSettings())
    np.testing.assert_allclose(step.rho_next, [m / k, b / k], rtol=1e-4)


@pytest.mark.parametrize("noise_m", [0.0, SENSOR_NOISE_M])
def test_one_step_from_zero_lands_near_optimum(noise_m: float, trajectory: JerkProfile) -> None:
    k, m, b = PAPER_PLANT
    tb = SimulatedTestbed(stage(PAPER_PLANT, noise_m=noise_m), trajectory, pid(8000.0))
    step, _ = feedforward_update(tb.controller, tb.run(experiment_id=0), trajectory, FeedforwardSettings())
    rel = step.rho_next / np.array([m / k, b / k]) - 1.0
    print(f"\none step from rho=0 (noise {noise_m:g} m): rho = {step.rho_next}, relative error {rel}")
    assert np.all(np.abs(rel) < 1e-3)


def test_smoothing_protects_the_step_from_sensor_noise(trajectory: JerkProfile) -> None:
    """Without the low-pass, 10 nm of sensor noise dominates sum psi psi^T and shrinks the first step."""
    k, m, _ = PAPER_PLANT
    tb = SimulatedTestbed(stage(PAPER_PLANT, noise_m=1e-8), trajectory, pid(8000.0))
    tr = tb.run(experiment_id=0)
    raw, _ = feedforward_update(tb.controller, tr, trajectory, FeedforwardSettings(smoothing_hz=0.0))
    smooth, _ = feedforward_update(tb.controller, tr, trajectory, FeedforwardSettings())
    assert abs(smooth.rho_next[0] / (m / k) - 1.0) < 1e-3
    assert abs(raw.rho_next[0] / (m / k) - 1.0) > 3.0 * abs(smooth.rho_next[0] / (m / k) - 1.0)


@pytest.mark.parametrize("half_samples", [0, 1, 2, 3])
def test_derivatives_ahead_match_analytic(half_samples: int) -> None:
    ts = 1e-4
    w = 2.0 * math.pi * 7.0
    t = np.arange(4000) * ts
    d1, d2 = derivatives_ahead(np.sin(w * t), ts, half_samples)
    ta = t + 0.5 * half_samples * ts
    inner = slice(2, -4)
    np.testing.assert_allclose(d1[inner], w * np.cos(w * ta[inner]), atol=1e-4 * w)
    np.testing.assert_allclose(d2[inner], -(w**2) * np.sin(w * ta[inner]), atol=1e-4 * w**2)


def test_window_restricts_the_cost(trajectory: JerkProfile) -> None:
    tb = SimulatedTestbed(stage(PAPER_PLANT), trajectory, pid(8000.0))
    tr = tb.run(experiment_id=0)
    win = ("acceleration", "deceleration", "return_acceleration", "return_deceleration")
    step, _ = feedforward_update(tb.controller, tr, trajectory, FeedforwardSettings(window=win))
    e = tracking_error(tr)[window_mask(tr, trajectory, win)]
    assert step.cost == pytest.approx(float(e @ e), rel=1e-12)
    assert step.extra["peak_abs_e_m"] == pytest.approx(float(np.max(np.abs(e))))
    k, m, b = PAPER_PLANT
    assert np.all(np.abs(step.rho_next / np.array([m / k, b / k]) - 1.0) < 0.01)


# -- result 4: bad input gives an error and no update ------------------------------------------------------------
@pytest.fixture(scope="module")
def nominal(trajectory: JerkProfile) -> tuple[ControllerParams, Trace]:
    tb = SimulatedTestbed(stage(PAPER_PLANT), trajectory, pid(8000.0))
    return tb.controller, tb.run(experiment_id=0)


def _cut(tr: Trace, n: int) -> Trace:
    """Every signal cut to ``n`` samples, as an experiment that stopped early would record."""
    sl = slice(0, n)
    return dataclasses.replace(
        tr, t_s=tr.t_s[sl], r_m=tr.r_m[sl], y_m=tr.y_m[sl], e_m=tr.e_m[sl], u_aux_m=tr.u_aux_m[sl]
    )


def _with(tr: Trace, name: str, index: int, value: float) -> Trace:
    arr = np.array(getattr(tr, name), dtype=float)
    arr[index] = value
    return dataclasses.replace(tr, **{name: arr})  # type: ignore[arg-type]


BAD_TRACES: dict[str, tuple[Callable[[Trace], Trace], str]] = {  # case -> (the damage, the field refused)
    "truncated": (lambda tr: _cut(tr, len(tr) // 2), "trace"),
    "y shorter than t": (lambda tr: dataclasses.replace(tr, y_m=tr.y_m[:-1]), "trace.y_m"),
    "nan in y": (lambda tr: _with(tr, "y_m", 1000, math.nan), "trace.y_m"),
    "inf in e": (lambda tr: _with(tr, "e_m", 5, math.inf), "trace.e_m"),
    "nan in t": (lambda tr: _with(tr, "t_s", 7, math.nan), "trace.t_s"),
    "aborted": (lambda tr: dataclasses.replace(tr, status="aborted", message="following error"), "trace.status"),
    "other reference": (lambda tr: dataclasses.replace(tr, r_m=1.01 * tr.r_m), "trace.r_m"),
    "auxiliary input": (lambda tr: _with(tr, "u_aux_m", 10, 1e-6), "trace.u_aux_m"),
    "other sample time": (lambda tr: dataclasses.replace(tr, ts_s=2e-4), "trace.ts_s"),
}


@pytest.mark.parametrize("case", sorted(BAD_TRACES))
def test_bad_trace_is_refused(case: str, nominal: tuple[ControllerParams, Trace], trajectory: JerkProfile) -> None:
    """Refused by the check meant for it (the error names the field), not by some later failure."""
    params, tr = nominal
    damage, field = BAD_TRACES[case]
    with pytest.raises(InvalidParameterError) as exc:
        feedforward_update(params, damage(tr), trajectory, FeedforwardSettings())
    assert exc.value.name == field and str(exc.value).startswith(f"{field}="), str(exc.value)


def test_a_campaign_stops_at_a_bad_trace_and_keeps_the_last_applied_controller(trajectory: JerkProfile) -> None:
    """Experiments 1, 2 are good, 3 is damaged: the campaign refuses it, the testbed keeps the controller applied
    after experiment 2 (nothing half-updated is applied), and no experiment runs after the refusal."""
    settings = CampaignSettings(mode="feedforward", iterations=5)
    clean = run_campaign(InProcessRig(SimulatedTestbed(stage(PAPER_PLANT), trajectory, pid(8000.0))), settings)
    ex = DamagesOneTrace(
        SimulatedTestbed(stage(PAPER_PLANT), trajectory, pid(8000.0)),
        bad_id=3,
        damage=lambda tr: _with(tr, "y_m", 1000, math.nan),
    )
    with pytest.raises(InvalidParameterError) as exc:
        run_campaign(ex, settings)
    assert exc.value.name == "trace.y_m"
    assert ex.traces_run == 3
    assert len(ex.applied) == 2 and ex.current_controller() is ex.applied[-1]
    np.testing.assert_array_equal(ex.current_controller().rho_feedforward, clean.rho_history[2])


BAD_SETTINGS: dict[str, FeedforwardSettings] = {
    "unknown phase": FeedforwardSettings(window=("acceleration", "no_such_phase")),
    "window is a bare string": FeedforwardSettings(window="scan"),  # type: ignore[arg-type]
    "window entry not a string": FeedforwardSettings(window=("scan", 3)),  # type: ignore[arg-type]
    "zero gamma": FeedforwardSettings(gamma=0.0),
    "nan gamma": FeedforwardSettings(gamma=math.nan),
    "unknown direction": FeedforwardSettings(direction="newton"),
    "negative levenberg": FeedforwardSettings(levenberg=-1.0),
    "negative smoothing": FeedforwardSettings(smoothing_hz=-5.0),
    "smoothing above nyquist": FeedforwardSettings(smoothing_hz=6000.0),
}


@pytest.mark.parametrize("case", sorted(BAD_SETTINGS))
def test_bad_settings_are_refused(case: str, nominal: tuple[ControllerParams, Trace], trajectory: JerkProfile) -> None:
    params, tr = nominal
    with pytest.raises(InvalidParameterError):
        feedforward_update(params, tr, trajectory, BAD_SETTINGS[case])


def test_window_outside_a_short_trajectory_is_refused(nominal: tuple[ControllerParams, Trace]) -> None:
    """A trace that does not cover the trajectory whose phases define the window."""
    params, tr = nominal
    longer = scan_and_return(scan_velocity_m_s=0.1, a_max_m_s2=0.2, j_max_m_s3=20.0, scan_time_s=1.2)
    with pytest.raises(InvalidParameterError):
        feedforward_update(params, tr, longer, FeedforwardSettings(window=("return_scan",)))

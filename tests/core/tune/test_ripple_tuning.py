"""Paper 2, section IV: iterative tuning of the additive force-ripple compensation.

Checked against what the tuner never sees: the stage's own ripple coefficients, the cost by re-simulation
(finite differences), and the paper's figures of merit on the scan phases.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ift_ros.core.emulate.rig import InProcessRig
from ift_ros.core.emulate.testbed import SimulatedTestbed, StageModel
from ift_ros.core.emulate.trace import Trace
from ift_ros.core.model.controllers import ControllerParams, LowPass, RippleCompensation
from ift_ros.core.model.disturbances import CableForce, DisturbanceModel, ForceRipple
from ift_ros.core.model.lti import FloatArray
from ift_ros.core.model.plants import mass_damper
from ift_ros.core.model.trajectories import JerkProfile, scan_and_return
from ift_ros.core.tune.campaign import CampaignSettings, run_campaign
from ift_ros.core.tune.ripple_tuning import (
    RippleSettings,
    ripple_parameter_names,
    ripple_update,
)
from ift_ros.core.tune.tuning import TuningStep, window_mask
from ift_ros.errors import InvalidParameterError
from tests.core.tune.rigs import DamagesOneTrace

K, M, B = 12.0, 5.3, 7.2  # paper 2's stage, P(s) = 12 / (5.3 s^2 + 7.2 s)
MAGNET_PITCH_M = 0.03
W0_RAD_PER_M = 2.0 * math.pi / MAGNET_PITCH_M
STAGE_RIPPLE = ForceRipple(W0_RAD_PER_M, a=(0.05, 0.02), b=(0.03, -0.01))
CABLE = CableForce(offset_n=0.005, slope_n_per_m=0.02)
KC = B / K  # scan-phase u/v of the mass-damper: u = (b/k) v at constant velocity
SCANS = ("scan", "return_scan")
ITERATIONS = 10


@pytest.fixture(scope="module")
def trajectory() -> JerkProfile:
    """0.25 m/s scans of 0.3 s (2.5 magnet pitches, ripple at 8.3 and 16.7 Hz), 0.25 m/s^2, 25 m/s^3."""
    return scan_and_return(scan_velocity_m_s=0.25, a_max_m_s2=0.25, j_max_m_s3=25.0, scan_time_s=0.3)


def controller(kc: float = KC) -> ControllerParams:
    """The feedback of the feedforward tests, feedforward at its tuned values, compensation at theta = 0."""
    return ControllerParams(
        kp=8000.0,
        fd_hz=13.0,
        fi_hz=5.0,
        lowpass=LowPass(800.0, 0.7),
        ff_acc=M / K,
        ff_vel=B / K,
        ripple=RippleCompensation(kc=kc, w0_rad_per_m=W0_RAD_PER_M, a=(0.0, 0.0), b=(0.0, 0.0)),
    )


def make_testbed(trajectory: JerkProfile, params: ControllerParams, noise_m: float = 1e-9) -> SimulatedTestbed:
    stage = StageModel(
        mass_damper(k=K, m=M, b=B),
        DisturbanceModel(sensor_noise_rms_m=noise_m, seed=11),
        STAGE_RIPPLE,
        CABLE,
    )
    return SimulatedTestbed(stage, trajectory, params)


def scan_error(trace: Trace, trajectory: JerkProfile) -> FloatArray:
    return np.asarray((trace.r_m - trace.y_m)[window_mask(trace, trajectory, SCANS)])


def campaign(
    tb: SimulatedTestbed, settings: RippleSettings, iterations: int = ITERATIONS
) -> tuple[list[TuningStep], list[Trace]]:
    steps: list[TuningStep] = []
    traces: list[Trace] = []
    params = tb.controller
    for i in range(iterations):
        tr = tb.run(experiment_id=i)
        assert tr.ok, tr.message
        step, params = ripple_update(params, tr, tb.trajectory, settings, iteration=i)
        tb.apply(params)
        steps.append(step)
        traces.append(tr)
    traces.append(tb.run(experiment_id=iterations))
    return steps, traces


# -- result 2: paper 2's ripple experiment ---------------------------------------------------------------------
def test_ripple_compensation_reduces_scan_error(trajectory: JerkProfile) -> None:
    tb = make_testbed(trajectory, controller())
    steps, traces = campaign(tb, RippleSettings())
    errs = [scan_error(t, trajectory) for t in traces]
    sse = [float(e @ e) for e in errs]
    peak = [float(np.max(np.abs(e))) for e in errs]
    print(f"\nnames {steps[0].parameter_names}; stage ripple a={STAGE_RIPPLE.a} b={STAGE_RIPPLE.b}")
    for i, (j, pk) in enumerate(zip(sse, peak, strict=True)):
        theta = steps[i].rho if i < len(steps) else steps[-1].rho_next
        print(f"  iter {i:2d} theta = {np.array2string(theta, precision=4)}  SSE_scan = {j:.3e}  max = {pk:.3e}")
    assert 5e-7 < peak[0] < 5e-6  # paper-sized: 1.51e-6 m
    assert peak[0] / peak[-1] > 2.4  # paper: 1.51e-6 -> 6.33e-7 m
    assert sse[0] / sse[-1] > 13.0  # paper: 1.98e-9 -> 1.52e-10
    # The cost recorded is the scan-window SSE of the trace the step used.
    assert steps[0].cost == pytest.approx(sse[0], rel=1e-12)
    # Converged, not still moving: the last step changes theta by < 1 % of its size.
    assert np.linalg.norm(steps[-1].rho_next - steps[-1].rho) < 0.01 * np.linalg.norm(steps[-1].rho_next)


def test_tuned_coefficients_cancel_the_stage_ripple(trajectory: JerkProfile) -> None:
    """With kc = b/k the compensation ~ -(b/k) v ripple(r): a_k, b_k ~ minus the stage's (u(1+ripple))."""
    tb = make_testbed(trajectory, controller())
    steps, _ = campaign(tb, RippleSettings())
    theta = steps[-1].rho_next
    n = len(STAGE_RIPPLE.a)
    np.testing.assert_allclose(theta[:n], -np.array(STAGE_RIPPLE.a), atol=0.005)
    np.testing.assert_allclose(theta[n : 2 * n], -np.array(STAGE_RIPPLE.b), atol=0.005)


def test_kc_only_sets_the_scale(trajectory: JerkProfile) -> None:
    """theta absorbs kc: with twice kc the tuned theta halves and the compensation force is the same."""
    results = []
    for kc in (KC, 2.0 * KC):
        tb = make_testbed(trajectory, controller(kc))
        steps, _ = campaign(tb, RippleSettings(), iterations=6)
        results.append(steps[-1].rho_next * kc)
    np.testing.assert_allclose(results[0], results[1], rtol=0.02, atol=1e-4)


def test_approximate_gradient_against_finite_difference(trajectory: JerkProfile) -> None:
    """Paper 2's dy/dtheta ~ (1/C) kc v basis(r) assumes T ~ 1 at the ripple frequencies. Its gradient is not
    exact, but it points where the true (finite-difference) gradient points and the step reduces J."""
    tb = make_testbed(trajectory, controller(), noise_m=0.0)
    base = tb.controller
    tr = tb.run(experiment_id=0)
    mask = window_mask(tr, trajectory, SCANS)
    step, params_next = ripple_update(base, tr, trajectory, RippleSettings(gamma=1.0))

    def cost(params: ControllerParams) -> float:
        tb.apply(params)
        t = tb.run(experiment_id=0)
        e = (t.r_m - t.y_m)[mask]
        return float(e @ e)

    fd = np.empty(len(step.gradient))
    for i in range(len(fd)):
        d = np.zeros(len(fd))
        d[i] = 0.01 if i < len(fd) - 1 else 0.05  # gamma1 multiplies r ~ 0.3 m
        fd[i] = (cost(base.with_ripple_theta(d.tolist())) - cost(base.with_ripple_theta((-d).tolist()))) / (2.0 * d[i])
    cosine = float(step.gradient @ fd / (np.linalg.norm(step.gradient) * np.linalg.norm(fd)))
    print(f"\nripple gradient: tuner/finite difference = {step.gradient / fd}, cosine {cosine:.4f}")
    assert cosine > 0.98
    assert np.all(np.sign(step.gradient) == np.sign(fd))
    assert cost(params_next) < 0.1 * step.cost


def test_parameter_names_follow_theta() -> None:
    comp = controller().ripple
    assert comp is not None
    assert ripple_parameter_names(comp) == ("a_1", "a_2", "b_1", "b_2", "gamma0", "gamma1")


# -- result 4: bad input --------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def nominal(trajectory: JerkProfile) -> tuple[ControllerParams, Trace]:
    tb = make_testbed(trajectory, controller())
    return tb.controller, tb.run(experiment_id=0)


def test_no_compensation_configured_is_refused(
    nominal: tuple[ControllerParams, Trace], trajectory: JerkProfile
) -> None:
    params, tr = nominal
    with pytest.raises(InvalidParameterError):
        ripple_update(dataclasses.replace(params, ripple=None), tr, trajectory, RippleSettings())


def _with_nan(tr: Trace) -> Trace:
    y = tr.y_m.copy()
    y[len(y) // 2] = math.nan
    return dataclasses.replace(tr, y_m=y)


@pytest.mark.parametrize(
    ("settings", "bad_trace", "field"),
    [
        (RippleSettings(window=("scan", "no_such_phase")), False, "phase"),
        (RippleSettings(window="scan"), False, "window"),  # type: ignore[arg-type]
        (RippleSettings(gamma=-0.5), False, "gamma"),
        (RippleSettings(gamma=math.inf), False, "gamma"),
        (RippleSettings(ridge=-1.0), False, "ridge"),
        (RippleSettings(), True, "trace.y_m"),
    ],
    ids=["unknown phase", "bare string window", "negative gamma", "inf gamma", "negative ridge", "nan trace"],
)
def test_bad_input_is_refused(
    settings: RippleSettings,
    bad_trace: bool,
    field: str,
    nominal: tuple[ControllerParams, Trace],
    trajectory: JerkProfile,
) -> None:
    """Refused by the check meant for it (the error names the field), not by some later failure."""
    params, tr = nominal
    with pytest.raises(InvalidParameterError) as exc:
        ripple_update(params, _with_nan(tr) if bad_trace else tr, trajectory, settings)
    assert exc.value.name == field and str(exc.value).startswith(f"{field}="), str(exc.value)


def test_a_campaign_stops_at_a_bad_trace_and_keeps_the_last_applied_theta(trajectory: JerkProfile) -> None:
    """Experiments 1, 2 are good, 3 is damaged: the campaign refuses it, the testbed keeps the compensation applied
    after experiment 2, and no experiment runs after the refusal."""
    settings = CampaignSettings(mode="ripple", iterations=4)
    clean = run_campaign(InProcessRig(make_testbed(trajectory, controller())), settings)
    ex = DamagesOneTrace(make_testbed(trajectory, controller()), bad_id=3, damage=_with_nan)
    with pytest.raises(InvalidParameterError) as exc:
        run_campaign(ex, settings)
    assert exc.value.name == "trace.y_m"
    assert ex.traces_run == 3
    assert len(ex.applied) == 2 and ex.current_controller() is ex.applied[-1]
    ripple = ex.current_controller().ripple
    assert ripple is not None
    np.testing.assert_array_equal(ripple.theta, clean.rho_history[2])


def test_truncated_trace_is_refused(nominal: tuple[ControllerParams, Trace], trajectory: JerkProfile) -> None:
    params, tr = nominal
    sl = slice(0, len(tr) - 100)
    short = dataclasses.replace(
        tr, t_s=tr.t_s[sl], r_m=tr.r_m[sl], y_m=tr.y_m[sl], e_m=tr.e_m[sl], u_aux_m=tr.u_aux_m[sl]
    )
    with pytest.raises(InvalidParameterError) as exc:
        ripple_update(params, short, trajectory, RippleSettings())
    assert exc.value.name == "trace", str(exc.value)

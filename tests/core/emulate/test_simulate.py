"""The compiled closed loop against python-control and against its own plain-Python reference."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ift_ros.core.emulate.simulate import Interlocks, LoopInputs, simulate, simulate_python
from ift_ros.core.model.controllers import PAPER1_LOWPASS, PAPER1_NOTCHES, ControllerParams, realise
from ift_ros.core.model.disturbances import CableForce, ForceRipple
from ift_ros.core.model.plants import mass_damper, wafer_stage_eq27
from ift_ros.core.model.trajectories import point_to_point
from ift_ros.core.study.crosscheck import python_control_loop, python_control_response

TS = 1e-4


def _exp_controller() -> ControllerParams:
    return ControllerParams(kp=3e6, fd_hz=50.0, fi_hz=10.0, lowpass=PAPER1_LOWPASS, notches=PAPER1_NOTCHES)


def _inputs(n: int, r: np.ndarray | None = None, seed: int = 0) -> LoopInputs:
    rng = np.random.default_rng(seed)
    t = np.arange(n) * TS
    if r is None:
        r = point_to_point(scan_velocity_m_s=0.25, a_max_m_s2=5, j_max_m_s3=1000, scan_time_s=0.1).sample(t).pos_m  # type: ignore[arg-type]
    return LoopInputs(
        t,  # type: ignore[arg-type]
        r,
        1e-9 * rng.standard_normal(n),
        0.01 * rng.standard_normal(n),
        1e-9 * rng.standard_normal(n),
        np.zeros(n),
    )


def test_matches_python_control_forced_response() -> None:
    plant = wafer_stage_eq27(damping=0.009)
    real = realise(_exp_controller())
    n = 4000
    t = np.arange(n) * TS
    r = point_to_point(scan_velocity_m_s=0.25, a_max_m_s2=5, j_max_m_s3=1000, scan_time_s=0.2).sample(t).pos_m  # type: ignore[arg-type]
    zero = np.zeros(n)
    ours = simulate(plant, real, LoopInputs(t, r, zero, zero, zero, zero)).y_m  # type: ignore[arg-type]
    ref = python_control_response(python_control_loop(plant, real), r)
    assert np.max(np.abs(ours - ref)) <= 1e-9 * np.max(np.abs(ref))


@pytest.mark.parametrize("with_ripple", [False, True])
def test_compiled_loop_equals_python_reference(with_ripple: bool) -> None:
    plant = wafer_stage_eq27(damping=0.009)
    real = realise(_exp_controller())
    ripple = ForceRipple(2 * np.pi / 0.032, (0.02, 0.005), (0.01, 0.002)) if with_ripple else None
    cable = CableForce(0.5, -3.0)
    inp = _inputs(3000)
    a = simulate(plant, real, inp, ripple=ripple, cable=cable)
    b = simulate_python(plant, real, inp, ripple=ripple, cable=cable)
    assert a.equals(b, rtol=1e-12)


def test_ripple_and_cable_act_on_the_plant_input() -> None:
    """force = u (1 + sum a_k sin(k w0 y) + b_k cos(k w0 y)) + offset + slope y, with y the true position."""
    plant = mass_damper(k=12.0, m=5.3, b=7.2)
    params = ControllerParams(kp=5e3, fd_hz=10.0, fi_hz=2.0, lowpass=PAPER1_LOWPASS)
    ripple = ForceRipple(2 * np.pi / 0.03, (0.05, 0.01), (0.02, 0.0))
    cable = CableForce(0.3, -2.0)
    inp = _inputs(2000)
    tr = simulate(plant, realise(params), inp, ripple=ripple, cable=cable)
    y_true = tr.y_m - inp.v_m - inp.noise_m
    u = tr.u_fb_n + tr.u_ff_n
    w0 = ripple.w0_rad_per_m
    expect = (
        u * (1 + 0.05 * np.sin(w0 * y_true) + 0.01 * np.sin(2 * w0 * y_true) + 0.02 * np.cos(w0 * y_true))
        + 0.3
        - 2.0 * y_true
    )
    np.testing.assert_allclose(tr.force_n, expect, rtol=1e-12, atol=1e-12)


def test_interlock_aborts_on_following_error_and_keeps_no_non_finite_sample() -> None:
    plant = wafer_stage_eq27()
    real = realise(_exp_controller())
    n = 3000
    inp = LoopInputs(np.arange(n) * TS, np.full(n, 1e-3), np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n))  # type: ignore[arg-type]
    tr = simulate(plant, real, inp, interlocks=Interlocks(following_error_limit_m=1e-4))
    assert tr.status == "aborted" and "following error" in tr.message
    assert len(tr) == 1 and abs(tr.e_m[-1]) > 1e-4


def test_unstable_loop_aborts_before_non_finite() -> None:
    plant = wafer_stage_eq27()
    wild = ControllerParams(kp=3e9, fd_hz=50.0, fi_hz=10.0, lowpass=PAPER1_LOWPASS)
    n = 20000
    inp = _inputs(n)
    tr = simulate(plant, realise(wild), inp, interlocks=Interlocks(following_error_limit_m=1e-2, force_limit_n=1e5))
    assert tr.status == "aborted"
    assert len(tr) < n
    assert all(np.all(np.isfinite(getattr(tr, s))) for s in ("y_m", "e_m", "u_fb_n", "force_n"))
    tr_free = simulate(plant, realise(wild), inp)
    assert tr_free.status == "aborted" and "non-finite" in tr_free.message
    assert np.all(np.isfinite(tr_free.y_m)) and not math.isnan(tr_free.force_n[-1])

"""Discretisation of plants and controllers, checked against python-control (an independent implementation)."""

from __future__ import annotations

import control
import numpy as np
import pytest

from ift_ros.core.model.controllers import (
    LOWPASS_RHO_NAMES,
    NOTCH_RHO_FIELDS,
    ControllerParams,
    LowPass,
    Notch,
    feedback_gradient_filters,
    realise,
)
from ift_ros.core.model.lti import sos_inverse, sos_response, tustin, tustin_k
from ift_ros.core.model.plants import from_continuous_tf, mass_damper, wafer_stage_eq27

TS = 1e-4
F_HZ = np.logspace(0, np.log10(4900), 400)


def _pc_response(sys: control.TransferFunction, f_hz: np.ndarray) -> np.ndarray:
    return np.asarray(sys(np.exp(1j * 2 * np.pi * f_hz * TS)))


def test_eq27_matches_the_paper_polynomials() -> None:
    beta, wn = 4.42e9, 6.6e3
    z = control.tf([1.0, 0.0], [1.0], TS)
    p27 = (0.5 * z**-2 + 0.5 * z**-3) / (beta * (1 - 2 * np.cos(wn * TS) * z**-1 + z**-2) * (1 - 2 * z**-1 + z**-2))
    ours = wafer_stage_eq27(beta=beta, omega_n_rad_s=wn).response(F_HZ)
    ref = _pc_response(p27, F_HZ)
    np.testing.assert_allclose(ours, ref, rtol=1e-7)  # the undamped poles sit on the unit circle


def test_eq27_damping_keeps_rigid_body_gain_and_peaks_at_wn() -> None:
    undamped = wafer_stage_eq27()
    damped = wafer_stage_eq27(damping=0.009)
    f_low = np.array([1.0, 5.0])
    np.testing.assert_allclose(np.abs(damped.response(f_low)), np.abs(undamped.response(f_low)), rtol=1e-4)
    f = np.linspace(900, 1200, 3001)
    f_peak = f[np.argmax(np.abs(damped.response(f)) * f**2)]
    assert abs(f_peak - 6.6e3 / (2 * np.pi)) < 2.0


@pytest.mark.parametrize(("k", "m", "b"), [(12.0, 5.3, 7.2), (3.0, 20.0, 40.0)])
def test_mass_damper_zoh_matches_python_control(k: float, m: float, b: float) -> None:
    ref = control.c2d(control.ss(control.tf([k], [m, b, 0.0])), TS, method="zoh")
    np.testing.assert_allclose(mass_damper(k=k, m=m, b=b).response(F_HZ), _pc_response(ref, F_HZ).ravel(), rtol=1e-7)


def test_custom_transfer_function_zoh() -> None:
    num, den = [2.0e3], [1.0, 40.0, 4.0e6, 0.0, 0.0]
    # python-control's transfer-function c2d loses ~1% here (ill-conditioned polynomials); its state-space one does not
    ref = control.c2d(control.ss(control.tf(num, den)), TS, method="zoh")
    np.testing.assert_allclose(from_continuous_tf(num, den).response(F_HZ), _pc_response(ref, F_HZ).ravel(), rtol=1e-7)


def _params(**kw: float) -> ControllerParams:
    base = {"kp": 5e6, "fd_hz": 60.0, "fi_hz": 12.0}
    base.update(kw)
    return ControllerParams(
        kp=base["kp"],
        fd_hz=base["fd_hz"],
        fi_hz=base["fi_hz"],
        lowpass=LowPass(1400.0, 0.8),
        notches=(Notch(1100.0, 0.12, 900.0, 0.2), Notch(430.0, 0.01, 430.0, 0.03)),
    )


def test_controller_matches_python_control_tustin() -> None:
    p = _params()
    s = control.tf("s")
    wd, wi, wl = 2 * np.pi * 60.0, 2 * np.pi * 12.0, 2 * np.pi * 1400.0
    pid_lp = 5e6 * (s / wd + 1 + wi / s) * wl**2 / (s**2 + 2 * 0.8 * wl * s + wl**2)
    ref = control.sample_system(pid_lp, TS, method="tustin")
    for fz, zz, fp, zp in ((1100.0, 0.12, 900.0, 0.2), (430.0, 0.01, 430.0, 0.03)):
        wz, wp = 2 * np.pi * fz, 2 * np.pi * fp
        notch = (wp / wz) * (s**2 + 2 * zz * wz * s + wz**2) / (s**2 + 2 * zp * wp * s + wp**2)
        ref = ref * control.sample_system(notch, TS, method="tustin", prewarp_frequency=wz)
    np.testing.assert_allclose(realise(p).response(F_HZ), _pc_response(ref, F_HZ), rtol=1e-7)


def test_notch_is_exact_at_its_prewarped_frequency() -> None:
    p = ControllerParams(
        kp=1.0,
        fd_hz=60.0,
        fi_hz=12.0,
        lowpass=LowPass(1400.0, 0.8),
        notches=(Notch(718.0, 0.001, 718.0, 0.5),),
    )
    notch_only = realise(p).sos[2:]
    f = np.linspace(700, 736, 3601)
    assert abs(f[np.argmin(np.abs(sos_response(notch_only, f, TS)))] - 718.0) < 0.02


def test_ift_filters_are_the_log_derivative_of_the_discrete_controller() -> None:
    """C_m = (1/C) dC/drho_m (eq. 22), checked by central differences of the realised C(z)."""
    p = _params()
    filt = feedback_gradient_filters(p)
    c0 = realise(p).response(F_HZ)
    for j, name in enumerate(("kp", "fd_hz", "fi_hz")):
        h = 1e-4 * getattr(p, name)
        up = realise(_params(**{name: getattr(p, name) + h})).response(F_HZ)
        dn = realise(_params(**{name: getattr(p, name) - h})).response(F_HZ)
        fd = (up - dn) / (2 * h) / c0
        np.testing.assert_allclose(sos_response(filt[j], F_HZ, TS), fd, rtol=1e-5)


def test_tustin_prewarp_constant() -> None:
    assert tustin_k(TS) == pytest.approx(2 / TS)
    w = 2 * np.pi * 1000.0
    assert tustin_k(TS, 1000.0) == pytest.approx(w / np.tan(w * TS / 2))
    num, den = tustin(np.array([1.0]), np.array([1.0, 0.0]), 2 / TS)  # integrator
    np.testing.assert_allclose(num, [TS / 2, TS / 2])
    np.testing.assert_allclose(den, [1.0, -1.0])


def test_sos_inverse_undoes_the_controller_below_nyquist() -> None:
    real = realise(_params())
    inv = sos_inverse(real.sos)
    f = np.logspace(0, 2, 100)  # the (1 + z^-1) -> 2 substitution costs a half-sample delay, 3% at 100 Hz
    np.testing.assert_allclose(sos_response(inv, f, TS) * real.response(f), 1.0, rtol=3.5e-2)


FILTER_NAMES = (*LOWPASS_RHO_NAMES, *(f"notch1.{f}" for f in NOTCH_RHO_FIELDS), "notch2.fz_hz", "notch2.zeta_p")


@pytest.mark.parametrize("notch_gain", ["literal", "squared"])
def test_filter_parameter_ift_filters_are_the_log_derivative_of_the_discrete_controller(notch_gain: str) -> None:
    """C_m = (1/C) dC/drho_m (eq. 22) for the low-pass and notch parameters, checked by central differences of
    the realised C(z) (prewarped notches included: fz enters through wz and the prewarp)."""
    p = ControllerParams(
        kp=5e6,
        fd_hz=60.0,
        fi_hz=12.0,
        lowpass=LowPass(1400.0, 0.8),
        notches=(Notch(1100.0, 0.12, 900.0, 0.2), Notch(1950.0, 0.01, 1850.0, 0.05)),
        notch_gain=notch_gain,
    )
    filt = feedback_gradient_filters(p, FILTER_NAMES)
    c0 = realise(p).response(F_HZ)
    rho = p.feedback_vector(FILTER_NAMES)
    for j, name in enumerate(FILTER_NAMES):
        h = 1e-5 * rho[j]
        up, dn = rho.copy(), rho.copy()
        up[j] += h
        dn[j] -= h
        c_up = realise(p.with_feedback_vector(FILTER_NAMES, up)).response(F_HZ)
        c_dn = realise(p.with_feedback_vector(FILTER_NAMES, dn)).response(F_HZ)
        fd = (c_up - c_dn) / (2 * h) / c0
        bank = sum(sos_response(row[None, :], F_HZ, TS) for row in filt[j])  # the terms are summed
        np.testing.assert_allclose(bank, fd, rtol=1e-5, atol=1e-7 * np.abs(fd).max(), err_msg=name)


def test_notch_gain_readings_of_eq30() -> None:
    """As printed, eq. (30) gives a notch the DC gain wz/wp; read as (wp/wz)^2 it has unit DC gain."""
    n = Notch(1100.0, 0.12, 900.0, 0.2)
    lit, sq = (
        realise(
            ControllerParams(kp=1.0, fd_hz=60.0, fi_hz=12.0, lowpass=LowPass(1400.0, 0.8), notches=(n,), notch_gain=g)
        )
        for g in ("literal", "squared")
    )
    dc = np.array([1e-6])
    assert abs(sos_response(lit.sos[2:], dc, TS)[0]) == pytest.approx(1100.0 / 900.0, rel=1e-9)
    assert abs(sos_response(sq.sos[2:], dc, TS)[0]) == pytest.approx(1.0, rel=1e-9)
    np.testing.assert_array_equal(lit.sos[:2], sq.sos[:2])

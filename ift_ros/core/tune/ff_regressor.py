"""The feedforward gains' exact regressors, from the measured output and the controller that ran.

Paper 2's regressors ``(y/C)^(n)`` (:func:`~ift_ros.core.tune.ff_tuning.feedforward_sensitivity`) are exact only
without feedforward: with ``F`` applied, ``y = S P (C + F) r + S v`` and ``(y/C)^(n) = (1 + F/C) psi_n``. Where the
feedback is stiff at the reference's frequencies ``|F/C|`` is small and the Gauss-Newton steps contract to the
optimum; on a loop shaped for a disturbance above its crossover (a derivative-dominated loop whose ``C`` is small
below it) ``F/C`` is large and nearly imaginary there (``m s / k_d``), the regressors point the wrong way, and the
steps stall far from the optimum.

The exact regressor divides by what drove the loop: ``psi_n = S P r_n = s^n y / (C + F)``, with ``C`` the realised
feedback on the unit circle and ``F = sum_m rho_m s^m`` read half a sample ahead (``e^{j w Ts/2}``, as
:mod:`ift_ros.core.tune.feedforward` evaluates the reference), since ``r`` enters through ``C`` at the samples and
through ``F`` between them::

    psi_n(w) = Y(w) (j w)^n e^{j w Ts/2} / (C(e^{j w Ts}) + F(j w) e^{j w Ts/2})

It is evaluated on the DFT of the output's first difference (zero at rest at both ends, so the record needs no
window), padded with rest for :data:`PAD_S` seconds so the loop's slowest response does not wrap around, and
smoothed by the same zero-phase low-pass as paper 2's (``|H|^2`` of the 4th-order Butterworth). Only measured data
and what the tuner applied enter: ``y``, ``C`` and ``F``.
"""

from __future__ import annotations

import numpy as np

from ift_ros.core.model.controllers import ControllerParams, feedforward_names, realise
from ift_ros.core.model.lti import FloatArray

PAD_S = 20.0
"""Rest appended to the output's first difference before the DFT (s): long against the loop's slowest pole (an
integrator at 0.01 Hz decays by ``e^-1.3`` over it; its tail then wraps around into the record's first samples)."""
POWER = {"ff_vel": 1, "ff_acc": 2, "ff_jerk": 3, "ff_snap": 4}
"""The derivative of the reference each gain scales."""


def exact_feedforward_sensitivity(
    params: ControllerParams, y_m: FloatArray, *, smoothing_hz: float = 0.0, names: tuple[str, ...] = ("ff_acc",)
) -> FloatArray:
    """``dy/drho`` of the feedforward gains ``names`` (module docstring), shape (len(names), N).

    Parameters
    ----------
    params : ControllerParams
        The controller the experiment ran with: its ``C_fb`` and its feedforward gains.
    y_m : ndarray, shape (N,)
        Measured position (m), at rest at both ends of the record.
    smoothing_hz : float
        Zero-phase low-pass corner (Hz) applied to the regressors (0: none).
    names : tuple of str
        The gains, by name.

    Returns
    -------
    ndarray, shape (len(names), N)
        One row per name, in m per (N s^n/m).
    """
    import scipy.signal as sig

    keys = feedforward_names(names)
    ts = params.ts_s
    y = np.asarray(y_m, dtype=float)
    n = y.size
    dy = np.concatenate([[0.0], np.diff(y)])  # dy[k] = y[k] - y[k-1], at rest before the record
    n_fft = int(2 ** np.ceil(np.log2(n + round(PAD_S / ts))))
    w = 2.0 * np.pi * np.fft.rfftfreq(n_fft, ts)
    z = np.exp(1j * w * ts)
    half = np.exp(0.5j * w * ts)
    c = realise(params).response(np.maximum(w, w[1]) / (2.0 * np.pi))  # at DC C is infinite (the integrator)
    f_ff = sum(float(getattr(params, k)) * (1j * w) ** p for k, p in POWER.items())
    drive = c + f_ff * half
    big_dy = np.fft.rfft(dy, n_fft)
    base = np.zeros(w.size, dtype=complex)  # S P r's spectrum: 0 at DC, where 1 / (C + F) is
    big_y = big_dy[1:] / (1.0 - 1.0 / z[1:])  # Y = DY / (1 - z^-1)
    base[1:] = big_y * half[1:] / drive[1:]
    if smoothing_hz > 0.0:
        sos = sig.butter(4, smoothing_hz, btype="lowpass", fs=1.0 / ts, output="sos")
        _, h = sig.sosfreqz(sos, worN=w, fs=2.0 * np.pi / ts)
        base = base * np.abs(h) ** 2
    rows = [np.fft.irfft(base * (1j * w) ** POWER[k], n_fft)[:n] for k in keys]
    return np.vstack(rows)

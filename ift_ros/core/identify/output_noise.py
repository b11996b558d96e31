"""The output's noise in an identification experiment: what the excitation does not explain.

In the FRF experiment the loop runs at standstill with an excitation ``d`` at the error summation, so the measured
output is ``y = T d + S v``: the excitation's response and the disturbance ``v`` at the output (the stage's
disturbance and its sensor noise) shaped by the loop in force. The part of ``y`` that ``d`` does not explain is
``S v``; with the FRF and the controller in force, ``|S|^2`` is known on the grid, and ``Phi_v = Phi_{Sv} / |S|^2``
is the disturbance a different controller would face (what a loop shaped for the disturbance needs).

A Welch residual ``S_yy - |S_dy|^2 / S_dd`` cannot give it: the excitation's response is about a thousand times the
disturbance, and the Hann window's leakage of that response (the response to the excitation before each segment
starts) is larger than ``S v`` itself over most of the band (17 nm against the disturbance's 1.8 nm on
``modal_stage_low_mode``). The **local polynomial method** (Pintelon, Schoukens et al., "Estimation of
nonparametric noise and FRF models for multivariable systems", MSSP 2010) removes that leakage: on the DFT of the
whole record, in each neighbourhood of ``2 R + 1`` bins, ``Y(k + r) = T(k + r) D(k + r) + Tr(k + r) + V(k + r)``
with ``T`` and the transient ``Tr`` polynomials of degree ``q`` in ``r``; the least-squares residual, scaled by its
degrees of freedom ``2 R + 1 - 2 (q + 1)``, is the noise's variance at bin ``k``. The record's DFT has a bin of
``1 / (N ts)`` (0.05 Hz for 20 s), so the plant and the transient are smooth across most neighbourhoods.

Its limit is a resonance whose response stands far above the noise: the quadratic misses its peak by a fraction
of the response, which can exceed the noise there. On a 10 s record (0.1 Hz bins), a mode of damping 0.02 at
300 Hz whose response is about 5e4 times the noise at the peak reads 116 times the noise's PSD at that one point
(damping 0.03: 7 times) and right 20 Hz away (``tests/core/identify/test_output_noise.py``). In a closed-loop
FRF experiment the excitation reaches the modes above the crossover through ``T``, which has rolled off there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ift_ros.core.model.lti import FloatArray
from ift_ros.errors import FrfError, InvalidParameterError

HALF_WIDTH = 10
"""``R``: each neighbourhood spans ``2 R + 1`` DFT bins of the whole record (1.05 Hz for 20 s)."""
DEGREE = 2
"""``q``: the degree of the local polynomials of the response and of the transient."""
BINS_PER_POINT = 10
"""Neighbourhoods averaged into each output frequency, spread over the grid's step (a variance estimate of
``10 (2 R + 1 - 2 (q + 1))`` = 150 degrees of freedom)."""


@dataclass(frozen=True)
class OutputNoise:
    """The output's noise in an identification experiment, as the loop in force shaped it.

    Attributes
    ----------
    f_hz : ndarray, shape (K,)
        Strictly increasing frequencies (Hz).
    psd_m2_hz : ndarray, shape (K,)
        One-sided power spectral density of the measured output's part that the excitation does not explain
        (m^2/Hz), non-negative.
    """

    f_hz: FloatArray
    psd_m2_hz: FloatArray

    def __post_init__(self) -> None:
        f, p = self.f_hz, self.psd_m2_hz
        if f.ndim != 1 or f.shape != p.shape or f.size == 0:
            raise FrfError(
                f"output noise: f_hz and psd_m2_hz must be 1-D of one non-zero length, got {f.shape}, {p.shape}"
            )
        if not (np.all(np.isfinite(f)) and np.all(np.isfinite(p))):
            raise FrfError("output noise: f_hz and psd_m2_hz must be finite")
        if f[0] <= 0.0 or np.any(np.diff(f) <= 0.0):
            raise FrfError("output noise: f_hz must be positive and strictly increasing")
        if np.any(p < 0.0):
            raise FrfError("output noise: psd_m2_hz must be non-negative")


def noise_frequencies(f_frf_hz: FloatArray, *, low_step_hz: float = 0.5) -> FloatArray:
    """The frequencies an FRF experiment's output noise is estimated at (Hz): ``low_step_hz, 2 low_step_hz, ...``
    below the FRF's first point (where the design still needs the disturbance: a drift the window sees), then the
    FRF's own points, shape (K,); :func:`estimate_output_noise` leaves out those too low for the record."""
    f = np.asarray(f_frf_hz, dtype=float)
    low = np.arange(1, math.ceil(f[0] / low_step_hz)) * low_step_hz
    return np.concatenate([low[low < f[0]], f])


def estimate_output_noise(
    d_m: FloatArray, y_m: FloatArray, *, ts_s: float, f_hz: FloatArray, half_width: int = HALF_WIDTH
) -> OutputNoise:
    """The PSD of ``y_m``'s part that ``d_m`` does not explain, by the local polynomial method (module docstring).

    Parameters
    ----------
    d_m, y_m : ndarray, shape (N,)
        The excitation (m) and the measured output (m) of one experiment, the loop's start-up transient removed.
    ts_s : float
        Sample time (s).
    f_hz : ndarray, shape (K,)
        Where to report the PSD (Hz), strictly increasing: each value is the mean of :data:`BINS_PER_POINT`
        neighbourhoods spread over half the distance to its neighbours on either side. A point whose
        neighbourhoods do not fit in the record (too close to 0 or to Nyquist) is left out.

    Raises
    ------
    FrfError
        If the record is too short for a neighbourhood at the grid's lowest point or has no excitation.
    """
    d = np.asarray(d_m, dtype=float)
    y = np.asarray(y_m, dtype=float)
    f = np.asarray(f_hz, dtype=float)
    if d.shape != y.shape or d.ndim != 1:
        raise FrfError(f"output noise: d and y must be 1-D of one length, got {d.shape}, {y.shape}")
    if not (math.isfinite(ts_s) and ts_s > 0.0):
        raise InvalidParameterError("ts_s", ts_s, "must be finite and > 0")
    if not np.any(d):
        raise FrfError("output noise: the record carries no excitation")
    if f.ndim != 1 or f.size < 2 or np.any(np.diff(f) <= 0.0):
        raise FrfError("output noise: f_hz must be 1-D, strictly increasing, with at least two points")
    n = d.size
    df = 1.0 / (n * ts_s)
    r = np.arange(-half_width, half_width + 1)
    dof = r.size - 2 * (DEGREE + 1)
    step = np.diff(f)
    lo_hz = f - np.concatenate([step[:1], step]) / 2.0  # each point's share of the axis
    hi_hz = f + np.concatenate([step, step[-1:]]) / 2.0
    frac = (np.arange(BINS_PER_POINT) + 0.5) / BINS_PER_POINT
    centres = np.round((lo_hz[:, None] + (hi_hz - lo_hz)[:, None] * frac[None, :]) / df).astype(np.int64)
    fits = (centres.min(axis=1) - half_width >= 1) & (centres.max(axis=1) + half_width <= n // 2)
    if not fits.any():
        raise FrfError(
            f"output noise: a {n}-sample record ({df:g} Hz bins) cannot hold {r.size}-bin neighbourhoods "
            f"at any of {f[0]:g}-{f[-1]:g} Hz"
        )
    f, centres = f[fits], centres[fits]
    big_d = np.fft.rfft(d)
    big_y = np.fft.rfft(y)
    idx = centres.reshape(-1)[:, None] + r[None, :]
    powers = np.vander(r.astype(float), DEGREE + 1, increasing=True)  # (2R+1, q+1)
    basis, _ = np.linalg.qr(powers)
    leave = np.eye(r.size) - basis @ basis.T  # removes the transient's polynomial from every neighbourhood
    dn = big_d[idx][:, :, None] * powers[None]  # (K, 2R+1, q+1): the response's regressors
    a = leave @ dn
    yn = (big_y[idx] @ leave.T)[:, :, None]
    a_h = np.conj(np.swapaxes(a, 1, 2))
    proj = a_h @ yn  # (K, q+1, 1)
    coef = np.linalg.solve(a_h @ a, proj)
    energy = np.sum(np.abs(yn[:, :, 0]) ** 2, axis=1) - np.real(np.sum(np.conj(proj) * coef, axis=(1, 2)))
    variance = np.maximum(energy, 0.0) / dof
    psd = 2.0 * variance * ts_s / n  # one-sided, m^2/Hz
    return OutputNoise(f, np.asarray(psd.reshape(f.size, BINS_PER_POINT).mean(axis=1)))

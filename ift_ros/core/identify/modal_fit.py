"""A resonance fitted through the Welch estimator: the mode the measured FRF was smoothed from.

A Welch estimate does not sample the plant: each point is the spectra averaged over the Hann window's kernel,
``E[S_xy(f_k)] = sum_j Q(nu_j) S_xy(f_k - nu_j)`` with ``Q = |W|^2`` normalised (its second moment is a third of
a bin squared). Where the plant is flat over a few bins this changes nothing; on a resonance whose half-power
band spans a few bins the peak reads low and wide (1.2 dB low and 30 % wide for a damping of 0.0076 at 417 Hz on
a 2 Hz grid), and a notch placed on it, or an ``|S|`` judged on it, inherits the error.

:func:`fit_mode` fits a local model around one peak,

``P(f) = a / (f_r^2 - f^2 + 2 j zeta f_r f) + b_0 + b_1 (f - f_0) / f_0``   (complex ``a``, ``b_0``, ``b_1``)

*through the estimator*: the model's closed-loop spectra under the controller in force during the experiment
(``S_dy ~ P C / (1 + C P)``, ``S_du ~ C / (1 + C P)`` for an excitation flat over the band) are smoothed by the
kernel and divided, as the estimate was, and the result is fitted to the measured points (least squares on the
relative complex error). The fitted model is then the plant as the data say it is before smoothing: its
frequency, damping and peak, and its response between and on the bins (:meth:`ModeFit.response`).

Only measured data enter: the FRF, its spacing (the Welch segment is ``1 / (df ts)`` samples) and the controller
the tuner applied.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.model.lti import ComplexArray, FloatArray
from ift_ros.errors import FrfError

KERNEL_SPAN_BINS = 4
"""The kernel is kept to +-4 bins: beyond, a Hann window's ``|W|^2`` holds less than 1e-4 of its weight."""
KERNEL_POINTS_PER_BIN = 16


@dataclass(frozen=True)
class WelchKernel:
    """The power kernel of a Hann-window Welch estimate, sampled.

    Attributes
    ----------
    offsets_bins : ndarray, shape (K,)
        Frequency offsets in bins, ``-span .. span`` in steps of ``1 / points_per_bin``.
    weights : ndarray, shape (K,)
        ``|W(offset)|^2``, normalised to sum 1.
    """

    offsets_bins: FloatArray
    weights: FloatArray


def welch_kernel(
    nper: int, *, span_bins: int = KERNEL_SPAN_BINS, points_per_bin: int = KERNEL_POINTS_PER_BIN
) -> WelchKernel:
    """The kernel of scipy's ``csd`` with ``window="hann"`` and ``nperseg = nper`` (the periodic Hann window).

    ``W(nu) = sum_n w_n exp(-2 pi j nu n / nper)`` evaluated directly (``nper`` times ``K`` terms; a few ms).
    """
    if nper < 8:
        raise FrfError(f"a Welch segment of {nper} samples is too short for a kernel")
    nu = np.arange(-span_bins * points_per_bin, span_bins * points_per_bin + 1) / points_per_bin
    n = np.arange(nper)
    w = 0.5 - 0.5 * np.cos(2.0 * np.pi * n / nper)
    big = np.exp(-2j * np.pi * np.outer(nu, n) / nper) @ w
    q = np.abs(big) ** 2
    return WelchKernel(nu, q / q.sum())


@dataclass(frozen=True)
class ModeFit:
    """One resonance fitted through the estimator (see the module docstring).

    Attributes
    ----------
    f_hz : float
        Resonance frequency ``f_r`` (Hz).
    damping : float
        ``zeta``.
    residue : complex
        ``a`` (m/N Hz^2).
    background : (complex, complex)
        ``b_0`` (m/N) and ``b_1`` (m/N per unit ``(f - f_0)/f_0``).
    f_ref_hz : float
        ``f_0``, where the background is expanded (Hz).
    f_lo_hz, f_hi_hz : float
        The band fitted (Hz).
    rms_rel : float
        RMS relative complex misfit of the smoothed model to the measured points.
    """

    f_hz: float
    damping: float
    residue: complex
    background: tuple[complex, complex]
    f_ref_hz: float
    f_lo_hz: float
    f_hi_hz: float
    rms_rel: float

    def response(self, f_hz: FloatArray) -> ComplexArray:
        """The fitted (unsmoothed) local plant at ``f_hz`` (m/N), shape like ``f_hz``; meaningful in the band."""
        f = np.asarray(f_hz, dtype=float)
        return _model(self.f_hz, self.damping, self.residue, self.background, self.f_ref_hz, f)


def _model(fr: float, zeta: float, a: complex, b: tuple[complex, complex], f0: float, f: FloatArray) -> ComplexArray:
    return np.asarray(a / (fr * fr - f * f + 2j * zeta * fr * f) + b[0] + b[1] * (f - f0) / f0)


def fit_mode(
    frf: FrequencyResponse,
    f0_hz: float,
    damping0: float,
    *,
    half_width_hz: float,
    ts_s: float,
    controller_response: Callable[[FloatArray], ComplexArray],
) -> ModeFit:
    """Fit one resonance near ``f0_hz`` through the Welch estimator (see the module docstring).

    Parameters
    ----------
    frf : FrequencyResponse
        The measured plant FRF, on a uniform grid (its spacing is the Welch resolution).
    f0_hz, damping0 : float
        The peak as read off the points (start of the fit).
    half_width_hz : float
        The band fitted is ``f0_hz +- half_width_hz``.
    ts_s : float
        Sample time of the experiment (s).
    controller_response : callable
        ``C(e^{j 2 pi f ts})`` of the controller in force during the experiment, ``f_hz -> complex`` array.

    Raises
    ------
    FrfError
        If the band holds fewer than 8 points, the grid is not uniform, or the fit does not converge.
    """
    import scipy.optimize as opt

    f_all = frf.f_hz
    df = float(np.median(np.diff(f_all)))
    band = np.abs(f_all - f0_hz) <= half_width_hz
    fb, pb = f_all[band], frf.response[band]
    if fb.size < 8:
        raise FrfError(f"{fb.size} FRF points within +-{half_width_hz:g} Hz of {f0_hz:g} Hz: too few to fit a mode")
    if np.max(np.abs(np.diff(fb) - df)) > 1e-6 * df:
        raise FrfError("the FRF grid is not uniform around the peak: no Welch kernel applies")
    kernel = welch_kernel(round(1.0 / (df * ts_s)))
    fine = fb[:, None] + kernel.offsets_bins[None, :] * df
    c_fine = controller_response(fine.ravel()).reshape(fine.shape)
    q = kernel.weights[None, :]

    def unpack(x: FloatArray) -> tuple[float, float, complex, tuple[complex, complex]]:
        return float(x[0]), float(math.exp(x[1])), complex(x[2], x[3]), (complex(x[4], x[5]), complex(x[6], x[7]))

    def smoothed(x: FloatArray) -> ComplexArray:
        fr, z, a, b = unpack(x)
        p = _model(fr, z, a, b, f0_hz, fine)
        g = c_fine / (1.0 + c_fine * p)  # S_du's shape; S_dy's is p g
        return np.asarray((p * g * q).sum(axis=1) / (g * q).sum(axis=1))

    def residual(x: FloatArray) -> FloatArray:
        r = (smoothed(x) - pb) / np.abs(pb)
        return np.concatenate([r.real, r.imag])

    # start: the points' own peak, the residue and background linear in it
    zeta0 = float(np.clip(damping0, 1e-4, 0.5))
    basis = np.stack([1.0 / (f0_hz**2 - fb**2 + 2j * zeta0 * f0_hz * fb), np.ones_like(fb), (fb - f0_hz) / f0_hz], 1)
    coef = np.linalg.lstsq(basis / np.abs(pb)[:, None], pb / np.abs(pb), rcond=None)[0]
    x0 = np.array(
        [f0_hz, math.log(zeta0), coef[0].real, coef[0].imag, coef[1].real, coef[1].imag, coef[2].real, coef[2].imag]
    )
    mag = np.abs(coef) + 1e-300
    scale = np.array([df, 0.3, mag[0], mag[0], mag[1], mag[1], mag[1] + mag[2], mag[1] + mag[2]])
    try:
        sol = opt.least_squares(residual, x0, x_scale=scale, max_nfev=200)
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise FrfError(f"the mode fit near {f0_hz:g} Hz failed: {exc}") from None
    if not sol.success or not np.all(np.isfinite(sol.x)):
        raise FrfError(f"the mode fit near {f0_hz:g} Hz did not converge: {sol.message}")
    fr, z, a, b = unpack(sol.x)
    rms = float(np.sqrt(np.mean(np.square(sol.fun)) * 2.0))
    return ModeFit(fr, z, a, b, float(f0_hz), float(fb[0]), float(fb[-1]), rms)


__all__ = ["ModeFit", "WelchKernel", "fit_mode", "welch_kernel"]

"""A Welch-smoothed FRF built by construction: the Hann window's power kernel in closed form (Dirichlet kernels),
applied to a known plant under a known controller as the estimator's expectation smooths it."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ift_ros.core.model.lti import ComplexArray, FloatArray

SPAN_BINS = 4
POINTS_PER_BIN = 16


def hann_power(nu_bins: FloatArray, nper: int) -> FloatArray:
    """``|W(nu)|^2`` of the periodic Hann window of ``nper`` samples at offsets ``nu_bins`` (bins), closed form.

    ``w_n = 1/2 - cos(2 pi n / N) / 2`` gives ``W(nu) = D(nu) / 2 - D(nu - 1) / 4 - D(nu + 1) / 4`` with the
    Dirichlet kernel ``D(nu) = exp(-j pi nu (N - 1) / N) sin(pi nu) / sin(pi nu / N)`` (``D(0) = N``).
    """
    nu = np.asarray(nu_bins, dtype=float)

    def dirichlet(x: FloatArray) -> ComplexArray:
        s = np.sin(np.pi * x / nper)
        safe = np.where(np.abs(s) < 1e-15, 1.0, s)
        d = np.where(np.abs(s) < 1e-15, float(nper), np.sin(np.pi * x) / safe)
        return np.asarray(np.exp(-1j * np.pi * x * (nper - 1) / nper) * d)

    big = 0.5 * dirichlet(nu) - 0.25 * dirichlet(nu - 1.0) - 0.25 * dirichlet(nu + 1.0)
    return np.asarray(np.abs(big) ** 2)


def kernel_offsets() -> FloatArray:
    """``-4 .. 4`` bins in sixteenths of a bin."""
    return np.arange(-SPAN_BINS * POINTS_PER_BIN, SPAN_BINS * POINTS_PER_BIN + 1) / POINTS_PER_BIN


def welch_smoothed(
    plant: Callable[[FloatArray], ComplexArray],
    controller: Callable[[FloatArray], ComplexArray],
    f_hz: FloatArray,
    *,
    df_hz: float,
    nper: int,
) -> ComplexArray:
    """``sum Q P g / sum Q g`` at ``f_hz`` with ``g = C / (1 + C P)``: the ratio of the kernel-smoothed
    closed-loop spectra ``S_dy`` and ``S_du`` for an excitation flat over the kernel's span."""
    nu = kernel_offsets()
    q = hann_power(nu, nper)[None, :]
    fine = np.asarray(f_hz, dtype=float)[:, None] + nu[None, :] * df_hz
    p = plant(fine.ravel()).reshape(fine.shape)
    c = controller(fine.ravel()).reshape(fine.shape)
    g = c / (1.0 + c * p)
    return np.asarray((q * p * g).sum(axis=1) / (q * g).sum(axis=1))

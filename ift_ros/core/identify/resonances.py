"""The resonances of a measured plant FRF: the peaks above its rigid-body line, how far each is to be trusted, and
the narrow ones fitted through the Welch estimator's kernel.

:func:`find_resonances` reads the peaks of ``|P| / |P_rb|`` (the line of :mod:`ift_ros.core.identify.rigid_body`) of
at least ``min_peak_db``; each gets a frequency (parabolic interpolation of the peak), a damping from its half-power
width, and a confidence: its height over the estimate's own standard deviation, from the coherence and the number of
Welch averages (Bendat and Piersol: ``std(|P|)/|P| = sqrt(1 - coh) / sqrt(2 n coh)``). A peak that is not
``min_confidence`` deviations high, spans fewer than ``min_width_bins`` bins, or sits where the coherence is below
``min_coherence`` is reported and refused: no notch is placed on noise. A trusted peak whose half-power band spans
fewer than :data:`FIT_BELOW_BINS` bins is then fitted through the Welch estimator's kernel
(:func:`refine_resonances`, through :func:`~ift_ros.core.identify.modal_fit.fit_mode`): the window smooths such a
peak low and wide, and the fit gives its frequency, damping and height as they are before smoothing.
:func:`debiased_frf` is the measured points with each fitted band replaced by the fitted mode at four points per
bin; the placement (:mod:`ift_ros.core.tune.placement`) judges ``|S|`` on it and on the measured FRF.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.identify.modal_fit import ModeFit, fit_mode
from ift_ros.core.identify.rigid_body import RigidBody
from ift_ros.core.model.controllers import ControllerParams, realise
from ift_ros.core.model.lti import FloatArray
from ift_ros.errors import FrfError

DB_PER_NEPER = 20.0 / math.log(10.0)
FIT_BELOW_BINS = 16
"""A trusted peak narrower than this many bins (half-power band) is fitted through the Welch kernel: the kernel's
second moment is a third of a bin squared, so above it the peak's smoothing is below 0.1 dB."""
FIT_MAX_RMS_REL = 0.05
"""A fit whose smoothed model misses the measured points by more (RMS relative) is not used."""
DEBIASED_POINTS_PER_BIN = 4


@dataclass(frozen=True)
class Resonance:
    """A peak of the measured FRF above its rigid-body line.

    Attributes
    ----------
    f_hz : float
        Resonance frequency (Hz).
    damping : float
        From the half-power width, ``(f2 - f1) / (2 f_r)``.
    peak_db : float
        Height above the rigid-body line (dB).
    confidence : float
        ``peak_db`` over the estimate's standard deviation at the peak (dB / dB).
    coherence : float
        The FRF's coherence at the peak.
    width_bins : int
        FRF points within the half-power band.
    trusted : bool
        Whether a notch may be placed on it; ``reason`` says why not.
    fit : ModeFit or None
        The fit through the Welch kernel (:func:`refine_resonances`) when one was made and used; then ``f_hz``,
        ``damping`` and ``peak_db`` are the fitted mode's.
    """

    f_hz: float
    damping: float
    peak_db: float
    confidence: float
    coherence: float
    width_bins: int
    trusted: bool
    reason: str = ""
    fit: ModeFit | None = None


class PeakCriteria(Protocol):
    """What :func:`find_resonances` reads of its settings: the placement's settings
    (:class:`~ift_ros.core.tune.placement.PlacementSettings`) are one, and declare these readings' defaults."""

    @property
    def n_averages(self) -> int:
        """Welch averages behind the FRF (for the confidence of a peak)."""
        ...

    @property
    def min_peak_db(self) -> float:
        """Smallest peak above the rigid-body line that counts as a resonance (dB)."""
        ...

    @property
    def min_confidence(self) -> float:
        """Smallest ``peak_db / std_db`` for a peak to be trusted."""
        ...

    @property
    def min_coherence(self) -> float:
        """Smallest coherence at a peak for it to be trusted."""
        ...

    @property
    def min_width_bins(self) -> int:
        """Fewest FRF points in a trusted peak's half-power band (a one-bin spike is noise)."""
        ...


def welch_averages(duration_s: float, resolution_hz: float, settle_s: float = 0.1) -> int:
    """Welch segments (50 % overlap, scipy's default) behind :func:`~ift_ros.core.identify.frf.estimate_plant_frf`."""
    n_seg = 1.0 / resolution_hz
    return max(1, int(((duration_s - settle_s) - n_seg) // (0.5 * n_seg)) + 1)


def estimate_std_db(coherence: FloatArray, n_averages: int) -> FloatArray:
    """Standard deviation of ``20 log10 |P_hat|`` from the coherence and ``n_averages`` (dB), shape like it."""
    c = np.clip(np.asarray(coherence, dtype=float), 1e-6, 1.0)
    rel = np.sqrt(np.maximum(1.0 - c, 0.0)) / np.sqrt(2.0 * n_averages * c)
    return np.asarray(DB_PER_NEPER * rel)


def find_resonances(frf: FrequencyResponse, rigid: RigidBody, settings: PeakCriteria) -> tuple[Resonance, ...]:
    """Every peak of ``|P| / |P_rb|`` at least ``settings.min_peak_db`` high, trusted or not, by frequency."""
    import scipy.signal as sig

    f = frf.f_hz
    r_db = 20.0 * np.log10(np.abs(frf.response) / rigid.magnitude(f))
    std_db = estimate_std_db(frf.coherence, settings.n_averages)
    above = f > rigid.f_hi_hz
    idx, _ = sig.find_peaks(np.where(above, r_db, -np.inf), height=settings.min_peak_db, prominence=3.0)
    out = []
    for i in idx:
        # the peak's own frequency: a parabola through the three points in dB
        if 0 < i < len(f) - 1:
            y0, y1, y2 = r_db[i - 1], r_db[i], r_db[i + 1]
            den = y0 - 2.0 * y1 + y2
            shift = 0.5 * (y0 - y2) / den if den < 0 else 0.0
            f_r = float(f[i] + np.clip(shift, -0.5, 0.5) * (f[i + 1] - f[i - 1]) / 2.0)
            peak = float(y1 - 0.25 * (y0 - y2) * np.clip(shift, -0.5, 0.5))
        else:
            f_r, peak = float(f[i]), float(r_db[i])
        lo, hi = _half_power(f, 20.0 * np.log10(np.abs(frf.response)), int(i))
        width = int(np.count_nonzero((f >= lo) & (f <= hi)))
        zeta = max((hi - lo) / (2.0 * f_r), 1e-4)
        conf = peak / max(float(std_db[i]), 1e-9)
        coh = float(frf.coherence[i])
        reasons = []
        if coh < settings.min_coherence:
            reasons.append(f"coherence {coh:.2f} < {settings.min_coherence:g}")
        if conf < settings.min_confidence:
            reasons.append(f"confidence {conf:.1f} < {settings.min_confidence:g} standard deviations")
        if width < settings.min_width_bins:
            reasons.append(f"{width} bins in the half-power band < {settings.min_width_bins}")
        out.append(Resonance(f_r, zeta, peak, conf, coh, width, not reasons, "; ".join(reasons)))
    return tuple(out)


def _half_power(f: FloatArray, mag_db: FloatArray, i: int) -> tuple[float, float]:
    """The frequencies (Hz) either side of peak ``i`` where ``mag_db`` is 3 dB below it, interpolated."""
    level = mag_db[i] - 3.0103
    j = i
    while j > 0 and mag_db[j] > level:
        j -= 1
    lo = float(np.interp(level, [mag_db[j], mag_db[j + 1]], [f[j], f[j + 1]])) if j < i else float(f[i])
    k = i
    while k < len(f) - 1 and mag_db[k] > level:
        k += 1
    hi = float(np.interp(level, [mag_db[k], mag_db[k - 1]], [f[k], f[k - 1]])) if k > i else float(f[i])
    return lo, hi


def refine_resonances(
    frf: FrequencyResponse,
    rigid: RigidBody,
    resonances: Sequence[Resonance],
    start: ControllerParams,
) -> tuple[Resonance, ...]:
    """Each trusted resonance narrower than :data:`FIT_BELOW_BINS` bins, fitted through the Welch kernel.

    ``start`` is the controller in force during the FRF experiment (the kernel acts on the loop's spectra). The band
    fitted is ``+- max(8 bins, 6 zeta f_r)``, kept within half the distance to the next trusted resonance. A fit is
    used when it converges within ``FIT_MAX_RMS_REL`` of the points, its frequency lies within two bins of the
    points' peak and its damping in ``(1e-4, 0.3)``; otherwise the resonance keeps its reading off the points.
    """
    if not resonances:
        return ()
    df = float(np.median(np.diff(frf.f_hz)))
    real = realise(start)
    trusted_f = sorted(r.f_hz for r in resonances if r.trusted)
    out = []
    for r in resonances:
        if not r.trusted or r.width_bins >= FIT_BELOW_BINS:
            out.append(r)
            continue
        half = max(8.0 * df, 6.0 * r.damping * r.f_hz)
        others = [abs(g - r.f_hz) for g in trusted_f if g != r.f_hz]
        if others:
            half = min(half, 0.5 * min(others))
        try:
            fit = fit_mode(
                frf, r.f_hz, r.damping, half_width_hz=half, ts_s=start.ts_s, controller_response=real.response
            )
        except FrfError:
            out.append(r)
            continue
        if fit.rms_rel > FIT_MAX_RMS_REL or abs(fit.f_hz - r.f_hz) > 2.0 * df or not 1e-4 < fit.damping < 0.3:
            out.append(r)
            continue
        fine = np.linspace(fit.f_lo_hz, fit.f_hi_hz, 64 * max(round((fit.f_hi_hz - fit.f_lo_hz) / df), 1) + 1)
        peak = float(np.max(20.0 * np.log10(np.abs(fit.response(fine)) / rigid.magnitude(fine))))
        out.append(replace(r, f_hz=fit.f_hz, damping=fit.damping, peak_db=peak, fit=fit))
    return tuple(out)


def debiased_frf(frf: FrequencyResponse, resonances: Sequence[Resonance]) -> FrequencyResponse:
    """``frf`` with the band of each fitted resonance replaced by its fitted mode, at
    :data:`DEBIASED_POINTS_PER_BIN` points per bin (coherence interpolated); ``frf`` itself when none was fitted.

    Bands are taken in frequency order; one that overlaps the band before it is left out.
    """
    fits = sorted((r.fit for r in resonances if r.fit is not None), key=lambda m: m.f_lo_hz)
    if not fits:
        return frf
    df = float(np.median(np.diff(frf.f_hz)))
    keep = np.ones(frf.f_hz.shape, dtype=bool)
    f_new: list[FloatArray] = []
    h_new: list[np.ndarray] = []
    last_hi = -math.inf
    for m in fits:
        if m.f_lo_hz <= last_hi:
            continue
        last_hi = m.f_hi_hz
        keep &= (frf.f_hz < m.f_lo_hz) | (frf.f_hz > m.f_hi_hz)
        n = round((m.f_hi_hz - m.f_lo_hz) / df) * DEBIASED_POINTS_PER_BIN + 1
        fg = np.linspace(m.f_lo_hz, m.f_hi_hz, n)
        f_new.append(fg)
        h_new.append(m.response(fg))
    f = np.concatenate([frf.f_hz[keep], *f_new])
    h = np.concatenate([frf.response[keep], *h_new])
    order = np.argsort(f)
    coh = np.interp(f[order], frf.f_hz, frf.coherence)
    return FrequencyResponse(
        f[order],
        h[order],
        coh,
        f"{frf.method}; resonances fitted through the Welch kernel",
        frf.quantity,
        frf.experiment_id,
    )

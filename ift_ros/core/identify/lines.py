"""Spectral lines of a disturbance in an identification record: found, and taken out before the FRF is estimated.

A disturbance force that is a sinusoid (a load's sway, a pump, the mains) puts a line into the closed-loop output
and force of the FRF experiment. It is uncorrelated with the excitation, so the estimate ``S_dy / S_du`` is
unbiased in expectation, but a Welch segment of ``1 / resolution`` seconds leaks the line over the Hann window's
main lobe and sidelobes: a 0.2 N sway at 3 Hz on a 3 kg stage puts a 13 um line into ``y`` against the
excitation's 0.03 um in the 6 Hz bin, and the 79 segments of a 20 s record leave the FRF's first points
(6-10 Hz at 2 Hz resolution) 30-140 % wrong. Those are the points the Nyquist test extends below the FRF and
counts the plant's integrators on, so a loop that is stable by a wide margin reads unstable or uncertain.

A line is what stands out of the Hann periodogram of the whole record (bins of ``1 / (N ts)``, 0.05 Hz for 20 s)
by :data:`LINE_DB` over the median of its neighbourhood (:data:`NEIGHBOURHOOD_BINS` each side), **and** is the
same sinusoid in each quarter of the record (amplitude within :data:`STEADY_AMPLITUDE`, phase within
:data:`STEADY_PHASE_RAD`): a resonance the excitation drives is a random narrow-band response whose amplitude and
phase wander from quarter to quarter, and is kept. Each line's frequency is refined by least squares over the
whole record, and the sinusoid that fits each signal at it is subtracted from that signal.
"""

from __future__ import annotations

import numpy as np
import scipy.ndimage as ndi
import scipy.optimize as opt

from ift_ros.core.model.lti import FloatArray

LINE_DB = 30.0
"""How far a line stands above its neighbourhood's median in the whole record's Hann periodogram, dB."""
NEIGHBOURHOOD_BINS = 50
"""The neighbourhood each side of a bin, in bins of the whole record (2.5 Hz for 20 s)."""
STEADY_AMPLITUDE = 0.1
STEADY_PHASE_RAD = 0.1
"""How far a quarter's fit may be from the whole record's (relative amplitude; phase, rad) for a line."""
MAX_LINES = 8
"""At most this many lines are taken out (the strongest)."""


def _fit(x: FloatArray, f_hz: float, ts_s: float) -> tuple[complex, FloatArray]:
    """The least-squares sinusoid ``Re(c exp(j 2 pi f t))`` in ``x``: ``c`` and the sinusoid."""
    t = np.arange(len(x)) * ts_s
    cos, sin = np.cos(2 * np.pi * f_hz * t), np.sin(2 * np.pi * f_hz * t)
    (a, b), *_ = np.linalg.lstsq(np.column_stack([cos, sin]), x, rcond=None)
    return complex(a, -b), np.asarray(a * cos + b * sin)


def _steady(x: FloatArray, f_hz: float, ts_s: float) -> bool:
    """Whether ``x`` holds the same sinusoid at ``f_hz`` in each quarter of the record as in the whole."""
    whole, _ = _fit(x, f_hz, ts_s)
    q = len(x) // 4
    for i in range(4):
        part, _ = _fit(x[i * q : (i + 1) * q], f_hz, ts_s)
        part *= np.exp(-2j * np.pi * f_hz * i * q * ts_s)  # the quarter's phase, referred to the record's start
        if abs(abs(part) / abs(whole) - 1.0) > STEADY_AMPLITUDE or abs(np.angle(part / whole)) > STEADY_PHASE_RAD:
            return False
    return True


def find_lines(x_m: FloatArray, *, ts_s: float) -> tuple[float, ...]:
    """The frequencies (Hz, strongest first) of the disturbance lines in ``x_m``, shape (N,), sampled every ``ts_s``
    seconds; ``()`` when none (see the module docstring)."""
    x = np.asarray(x_m, dtype=float) - float(np.mean(x_m))
    n = len(x)
    if n < 8 * NEIGHBOURHOOD_BINS:
        return ()
    power = np.abs(np.fft.rfft(x * np.hanning(n))) ** 2
    level = ndi.median_filter(power, size=2 * NEIGHBOURHOOD_BINS + 1, mode="nearest")
    ratio = power / np.maximum(level, np.finfo(float).tiny)
    k = np.arange(2, len(power) - 1)
    peaks = k[(ratio[k] > 10 ** (LINE_DB / 10)) & (power[k] >= power[k - 1]) & (power[k] >= power[k + 1])]
    bin_hz = 1.0 / (n * ts_s)
    found: list[float] = []
    for p in peaks[np.argsort(-power[peaks])][:MAX_LINES]:

        def residual(f: float) -> float:
            return float(np.sum((x - _fit(x, f, ts_s)[1]) ** 2))

        best = opt.minimize_scalar(
            residual, bounds=((p - 1) * bin_hz, (p + 1) * bin_hz), method="bounded", options={"xatol": 1e-7 * bin_hz}
        )
        f = float(best.x)
        if all(abs(f - g) > 2 * bin_hz for g in found) and _steady(x, f, ts_s):
            found.append(f)
    return tuple(found)


def remove_lines(x: FloatArray, f_hz: tuple[float, ...], *, ts_s: float) -> FloatArray:
    """``x`` without the least-squares sinusoid at each of ``f_hz`` (Hz), shape (N,)."""
    out = np.asarray(x, dtype=float).copy()
    for f in f_hz:
        out = out - _fit(out, f, ts_s)[1]
    return out


def line_note(f_hz: tuple[float, ...]) -> str:
    """How an FRF's method says which lines were taken out (``""`` for none)."""
    return "; disturbance lines removed at " + ", ".join(f"{f:.4g} Hz" for f in f_hz) if f_hz else ""

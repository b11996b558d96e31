"""The rigid-body line of a measured plant FRF: ``|P(jw)| = 1 / (m w^2)`` fitted to its low-frequency magnitude.

:func:`fit_rigid_body` fits the mass line to the magnitude only (so a delay or the hold's lag does not bias it), over
the band where the data follow it. A viscous term is not fitted: at the FRF's lowest frequencies a stage's ``c w`` is
below the estimate's error (fitted, it absorbs the bias of the first Welch bins). The resonances are read above it
(:mod:`ift_ros.core.identify.resonances`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.model.lti import FloatArray
from ift_ros.errors import FrfError


@dataclass(frozen=True)
class RigidBody:
    """The rigid-body line fitted to a measured FRF.

    Attributes
    ----------
    mass_kg : float
        ``m`` in kg.
    f_lo_hz, f_hi_hz : float
        The band the fit used (Hz).
    rms_error_db : float
        RMS of ``20 log10(|P| / |P_rb|)`` over that band (dB).
    """

    mass_kg: float
    f_lo_hz: float
    f_hi_hz: float
    rms_error_db: float

    def magnitude(self, f_hz: FloatArray) -> FloatArray:
        """``|P_rb|`` in m/N at ``f_hz``, shape like ``f_hz``."""
        w = 2.0 * np.pi * np.asarray(f_hz, dtype=float)
        return np.asarray(1.0 / (self.mass_kg * w * w))


def fit_rigid_body(frf: FrequencyResponse, *, max_error_db: float = 0.1) -> RigidBody:
    """Fit ``1 / (m s^2 + c s)`` to the low-frequency magnitude of ``frf`` (see the module docstring).

    The fit starts on the lowest two octaves of coherent points and grows the band by half while the points above
    it stay within ``max_error_db`` of the line (a mode's compliance or anti-resonance ends it).

    Raises
    ------
    FrfError
        If fewer than 4 coherent points lie in the lowest band.
    """
    f, mag, coh = frf.f_hz, np.abs(frf.response), frf.coherence
    good = coh >= 0.8
    if good.sum() < 4:
        raise FrfError("too few coherent FRF points (coherence >= 0.8) to fit the rigid-body line")
    f0 = float(f[good][0])
    hi = 4.0 * f0
    for _ in range(12):
        m_band = good & (f <= hi)
        if m_band.sum() < 4:
            hi *= 1.5
            continue
        w = 2.0 * np.pi * f[m_band]
        # the relative residual of |1/P| = m w^2: every point counts alike
        ratio = 1.0 / (mag[m_band] * w * w)
        m_kg = float(np.median(ratio))  # the median: the first Welch bins are biased; > 0, as |P| is finite
        rb = RigidBody(m_kg, f0, hi, 0.0)
        nxt = good & (f > hi) & (f <= 1.5 * hi)
        if not nxt.any():
            break
        err = np.abs(20.0 * np.log10(mag[nxt] / rb.magnitude(f[nxt])))
        if float(np.max(err)) > max_error_db:
            break
        hi *= 1.5
    band = good & (f <= rb.f_hi_hz)
    rms = float(np.sqrt(np.mean((20.0 * np.log10(mag[band] / rb.magnitude(f[band]))) ** 2)))
    return replace(rb, rms_error_db=rms)

"""An FRF read between its points: the plant interpolated where the estimate has no point.

A loop whose ``|S|`` peaks sharply between two of an FRF's frequencies (a lightly damped closed-loop pole) is not
seen by the points alone. :func:`between_points` gives the plant between them, interpolated linearly in
``P f^2``: the FRF with its rigid-body line divided out, which is smooth away from the resonances.
"""

from __future__ import annotations

import numpy as np

from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.model.lti import FloatArray

BETWEEN_POINTS = 4
"""The gate judges ``|S|`` at ``BETWEEN_POINTS - 1`` points between each two of an FRF's."""


def between_points(frf: FrequencyResponse, per_interval: int = BETWEEN_POINTS) -> tuple[FloatArray, FloatArray]:
    """Frequencies between the FRF's points (``per_interval - 1`` evenly in each interval, Hz) and the plant there
    (m/N), interpolated linearly in ``P f^2``. Shapes (``(per_interval - 1) (M - 1)``,)."""
    f = frf.f_hz
    t = np.arange(1, per_interval) / per_interval
    fm = (f[:-1, None] + np.diff(f)[:, None] * t).ravel()
    q = frf.response * f**2
    qm = (q[:-1, None] + np.diff(q)[:, None] * t).ravel()
    return np.asarray(fm), np.asarray(qm / fm**2)


def with_between_points(frf: FrequencyResponse, per_interval: int = BETWEEN_POINTS) -> FrequencyResponse:
    """``frf`` with :func:`between_points` among its points, in frequency order (``M + (per_interval - 1) (M - 1)``
    points); the coherence between two points is theirs interpolated linearly, and the output noise is dropped (it
    is the measured FRF's, on its own points)."""
    fm, pm = between_points(frf, per_interval)
    k = per_interval - 1
    f = np.empty(frf.f_hz.size + fm.size)
    p = np.empty(f.size, dtype=complex)
    c = np.empty(f.size)
    stride = per_interval
    f[::stride], p[::stride], c[::stride] = frf.f_hz, frf.response, frf.coherence
    t = np.arange(1, per_interval) / per_interval
    cm = (frf.coherence[:-1, None] + np.diff(frf.coherence)[:, None] * t).ravel()
    for j in range(k):
        f[1 + j :: stride], p[1 + j :: stride], c[1 + j :: stride] = fm[j::k], pm[j::k], cm[j::k]
    return FrequencyResponse(f, p, c)

"""The study's judge: ``max |S|`` of a controller on the **true** plant, and whether the true loop is stable.

The study knows the plant a tuner never sees, so it judges every applied controller on it: ``S = 1/(1 + C P)`` on a
log-spaced grid (:func:`true_grid`), every local maximum of the grid within :data:`REFINE_WITHIN_DB` of its largest
refined by a bounded scalar search between its neighbours (:func:`true_sensitivity`), and the closed-loop eigenvalues
for stability. A controller is *unsafe on the true plant* when the loop is unstable or ``max(|S|_dB - S_b)`` exceeds
``epsilon`` (:meth:`TrueSensitivity.unsafe`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.optimize as opt

from ift_ros.core.identify.stability import closed_loop_poles
from ift_ros.core.model.controllers import ControllerParams, realise
from ift_ros.core.model.lti import ComplexArray, FloatArray
from ift_ros.core.model.plants import DiscretePlant
from ift_ros.core.tune.ift import SensitivityBound

GRID_POINTS = 6000
"""Points of the log-spaced frequency grid (1 Hz to 0.999 Nyquist) on which the true |S| is searched."""
REFINE_WITHIN_DB = 1.0
""":func:`true_sensitivity` refines every local maximum of its grid this close to the largest (dB)."""


@dataclass(frozen=True)
class TrueSensitivity:
    """``S = 1/(1 + C P)`` of one controller on the true plant.

    Attributes
    ----------
    max_s_db : float
        ``max |S|`` over ``(0, Nyquist)`` in dB (grid, refined at its peaks).
    f_peak_hz : float
        Where it is (Hz).
    g_db : float
        ``max (|S|_dB - S_b)`` (dB) on the same points: the constraint of paper 1 eq. (3) on the true plant.
    stable : bool
        Whether every eigenvalue of the true closed loop lies strictly inside the unit circle.
    """

    max_s_db: float
    f_peak_hz: float
    g_db: float
    stable: bool

    def unsafe(self, epsilon_db: float) -> bool:
        """Unstable, or over the bound by more than ``epsilon_db``."""
        return not self.stable or self.g_db > epsilon_db


def true_grid(ts_s: float, points: int = GRID_POINTS) -> FloatArray:
    """The log-spaced search grid, 1 Hz to 0.999 Nyquist (Hz), shape (points,)."""
    return np.logspace(0.0, math.log10(0.999 * 0.5 / ts_s), points)


def true_sensitivity(
    plant: DiscretePlant,
    params: ControllerParams,
    bound: SensitivityBound,
    *,
    f_hz: FloatArray | None = None,
    plant_response: ComplexArray | None = None,
) -> TrueSensitivity:
    """``max |S|`` and ``g`` of ``params`` on the true ``plant`` (see :class:`TrueSensitivity`).

    Parameters
    ----------
    plant : DiscretePlant
        The true plant (the study knows it; the tuner never does).
    params : ControllerParams
    bound : SensitivityBound
        ``S_b`` for ``g``.
    f_hz : ndarray, shape (M,), optional
        Search grid (Hz); default :func:`true_grid`.
    plant_response : ndarray, shape (M,), optional
        ``plant.response(f_hz)`` when the caller has it (a case judges many controllers on one plant).

    Every local maximum of the grid within :data:`REFINE_WITHIN_DB` of its largest is refined by a bounded scalar
    search between its two neighbours, so a peak narrower than the grid spacing (a lightly damped resonance, or a
    notch's residual) is not missed by more than the search tolerance, even where the grid reads another peak
    higher.
    """
    f = true_grid(plant.ts_s) if f_hz is None else np.asarray(f_hz, dtype=float)
    p = plant.response(f) if plant_response is None else plant_response
    real = realise(params)
    s_db = -20.0 * np.log10(np.abs(1.0 + real.response(f) * p))
    over = s_db - bound.at(f)
    i = int(np.argmax(s_db))
    f_peak, s_peak = float(f[i]), float(s_db[i])
    g = float(np.max(over))

    def neg_s_db(x: float) -> float:
        xa = np.array([x])
        return float(20.0 * np.log10(np.abs(1.0 + real.response(xa) * plant.response(xa)))[0])

    inner = np.arange(1, len(f) - 1)
    local = inner[(s_db[inner] >= s_db[inner - 1]) & (s_db[inner] >= s_db[inner + 1])]
    for k in sorted({i, *local[s_db[local] >= s_peak - REFINE_WITHIN_DB].tolist()}):
        lo, hi = float(f[max(k - 1, 0)]), float(f[min(k + 1, len(f) - 1)])
        if not hi > lo:
            continue
        r = opt.minimize_scalar(neg_s_db, bounds=(lo, hi), method="bounded", options={"xatol": 1e-6 * float(f[k])})
        s_k, f_k = -float(r.fun), float(r.x)
        g = max(g, s_k - float(bound.at(np.array([f_k]))[0]))
        if s_k > s_peak:
            f_peak, s_peak = f_k, s_k
    ss = plant.ss
    poles = closed_loop_poles(ss.a, ss.b, ss.c, real)
    return TrueSensitivity(s_peak, f_peak, g, bool(np.max(np.abs(poles)) < 1.0))


__all__ = ["GRID_POINTS", "REFINE_WITHIN_DB", "TrueSensitivity", "true_grid", "true_sensitivity"]

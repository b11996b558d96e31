"""One SLSQP run of a loop design whose objective and constraints come from one evaluation.

A design's objective (dB), its gradient, its ``|S|`` margins (dB, ``>= 0`` where allowed) and their Jacobian all come
from one response of the loop on the grid, so :func:`slsqp_design` evaluates each point once and serves SLSQP's four
callbacks from it.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.optimize as opt

from ift_ros.core.model.lti import FloatArray

GUARD_DB = 1e-6
"""The margin SLSQP keeps above ``S_b - margin`` (dB): its answer lies on the active constraint, and whether the
strict check after it passes must not be decided by rounding (the computations of ``|S|`` differ by ~1e-9 dB)."""
OUTSIDE = 1e3
"""Objective and negative margin reported where the evaluation is not admissible (dB)."""

Evaluation = tuple[float, FloatArray, FloatArray, FloatArray]
"""Objective (dB), its gradient (n,), the margins (G,) and their Jacobian (G, n)."""


def slsqp_design(
    evaluate: Callable[[FloatArray], Evaluation | None],
    x0: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    n_constraints: int,
    *,
    maxiter: int = 200,
    ftol: float = 1e-4,
) -> tuple[FloatArray, float | None]:
    """SLSQP from ``x0`` inside ``[lo, hi]`` with every margin ``>= GUARD_DB``.

    Parameters
    ----------
    evaluate : callable
        ``x -> (objective, gradient, margins, jacobian)``, or ``None`` where the design is not admissible.
    x0, lo, hi : ndarray, shape (n,)
    n_constraints : int
        ``G``, the margins' count.

    Returns
    -------
    x : ndarray, shape (n,)
        Where SLSQP ended.
    objective : float or None
        The objective there; ``None`` when that point is not admissible.
    """
    n = len(x0)
    memo: dict[bytes, Evaluation | None] = {}

    def at(x: FloatArray) -> Evaluation | None:
        key = np.asarray(x, dtype=float).tobytes()
        if key not in memo:
            if len(memo) > 8:
                memo.clear()
            memo[key] = evaluate(np.asarray(x, dtype=float))
        return memo[key]

    def objective(x: FloatArray) -> float:
        r = at(x)
        return OUTSIDE if r is None else r[0]

    def gradient(x: FloatArray) -> FloatArray:
        r = at(x)
        return np.zeros(n) if r is None else r[1]

    def margin(x: FloatArray) -> FloatArray:
        r = at(x)
        return np.full(n_constraints, -OUTSIDE) if r is None else r[2]

    def jacobian(x: FloatArray) -> FloatArray:
        r = at(x)
        return np.zeros((n_constraints, n)) if r is None else r[3]

    res = opt.minimize(
        objective,
        x0,
        jac=gradient,
        method="SLSQP",
        bounds=opt.Bounds(lo, hi),
        constraints=[opt.NonlinearConstraint(margin, GUARD_DB, np.inf, jac=jacobian)],
        options={"maxiter": maxiter, "ftol": ftol},
    )
    x = np.asarray(res.x)
    end = at(x)
    return x, None if end is None else end[0]

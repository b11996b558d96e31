"""SLSQP runs of a loop design whose objective and constraints come from one evaluation.

A design's objective (dB), its gradient, its ``|S|`` margins (dB, ``>= 0`` where allowed) and their Jacobian all come
from one response of the loop on the grid, so :func:`slsqp_design` evaluates each point once and serves SLSQP's four
callbacks from it.

A design started from several points (:func:`lowest_of_starts`) searches from each (:data:`SEARCH_FTOL`) and polishes
only the ends that can win (:data:`POLISH_FTOL`, then :func:`newton_finish`). Both make the answer a property of the
data rather than of the path to it:

* a search stopped at ``ftol`` 1e-4 dB ends along the objective's flat directions only to about 1 %, and a polish
  from there can cross into another basin: a rounding difference of 1e-14 in the FRF moved a shaping filter from
  1288 Hz to 322 Hz on AVX2 kernels (``tests/core/tune/test_shaping.py``); searched to 1e-6 dB it stays;
* a polish stops once the objective falls by less than its own rounding, which fixes the argument along a flat
  direction only to about 1e-6 relative; the Newton finish on the gradient fixes it to about 1e-11 on the same
  test, and ``benchmarks/placement_rounding.py`` measures the placement of the modal stages move by at most 4.9e-8.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ift_ros.core.model.lti import FloatArray

GUARD_DB = 1e-6
"""The margin SLSQP keeps above ``S_b - margin`` (dB): its answer lies on the active constraint, and whether the
strict check after it passes must not be decided by rounding (the computations of ``|S|`` differ by ~1e-9 dB)."""
SEARCH_FTOL = 1e-6
"""SLSQP's accuracy goal (dB) while searching from each start: enough to rank the ends, and to end each search in
its own basin whatever the rounding (the module docstring)."""
POLISH_FTOL = 1e-14
"""Its goal (dB) for the answer, before :func:`newton_finish`: together they move the argument by at most 4.9e-8
relative with the FRF's rounding (the module docstring), within
:data:`~ift_ros.core.study.crosscheck.OPTIMISED_REL_TOLERANCE`."""
NEAR_DB = 0.01
"""A searched end within this much (dB) of the lowest that passes is polished too: a search stopped at
:data:`SEARCH_FTOL` ranks ends closer than that by chance."""
EXCHANGE_ROUNDS = 3
"""How many times a polished end may be tightened and polished again (``tighten`` of :func:`lowest_of_starts`)."""
SAME_BASIN = 1e-2
"""Ends closer than this (largest difference of a coordinate, log units) polish to the same point: one is kept."""
OUTSIDE = 1e3
"""Objective and negative margin reported where the evaluation is not admissible (dB)."""
NEWTON_STEPS = 2
"""Newton steps on the reduced gradient after a polish (:func:`newton_finish`)."""
ACTIVE_DB = 1e-7
"""A margin within this much (dB) of :data:`GUARD_DB` counts as an active constraint of the polished answer."""
NEWTON_STEP_MAX = 1e-3
"""Largest coordinate of a Newton step kept (a longer one is not a correction of a polished answer)."""
NEWTON_DIFFERENCE = 1e-6
"""The step of the gradient's differences that give the reduced Hessian (in the design's coordinates)."""

Evaluation = tuple[float, FloatArray, FloatArray, FloatArray]
"""Objective (dB), its gradient (n,), the margins (G,) and their Jacobian (G, n)."""
Tightened = tuple[Callable[[FloatArray], "Evaluation | None"], int, Any]
"""A design's ``evaluate`` with constraints added, its constraints' count, and what was added (for the next
``tighten``)."""


def slsqp_design(
    evaluate: Callable[[FloatArray], Evaluation | None],
    x0: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    n_constraints: int,
    *,
    maxiter: int = 200,
    ftol: float = POLISH_FTOL,
    finish: bool = False,
) -> tuple[FloatArray, float | None]:
    """SLSQP from ``x0`` inside ``[lo, hi]`` with every margin ``>= GUARD_DB``.

    Parameters
    ----------
    evaluate : callable
        ``x -> (objective, gradient, margins, jacobian)``, or ``None`` where the design is not admissible.
    x0, lo, hi : ndarray, shape (n,)
    n_constraints : int
        ``G``, the margins' count.
    maxiter : int
        SLSQP's iteration limit.
    ftol : float
        SLSQP's accuracy goal on the objective (dB).
    finish : bool
        End with :func:`newton_finish` (a polish).

    Returns
    -------
    x : ndarray, shape (n,)
        Where SLSQP ended.
    objective : float or None
        The objective there; ``None`` when that point is not admissible.
    """
    import scipy.optimize as opt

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
    if finish:
        x = newton_finish(at, x, lo, hi, n_constraints)
    end = at(x)
    return x, None if end is None else end[0]


def newton_finish(
    at: Callable[[FloatArray], Evaluation | None], x: FloatArray, lo: FloatArray, hi: FloatArray, n_constraints: int
) -> FloatArray:
    """``x``, a polished SLSQP answer, moved to where the objective's gradient vanishes on its active constraints.

    SLSQP stops once the objective falls by less than its own rounding (about 1e-15 of a few tens of dB), which
    fixes the argument along a direction of curvature ``c`` (dB per unit squared) only to about
    ``sqrt(1e-14 / c)``: 1e-6 relative for a filter's damping on a flat optimum, so another rounding of the same
    data ends elsewhere by more than a retune allows. The gradient there is known to far better than that. Up to
    :data:`NEWTON_STEPS` Newton steps solve ``Z^T g(x + Z d) = 0`` for ``d``, ``Z`` the null space of the active
    constraints' rows (margins within :data:`ACTIVE_DB` of :data:`GUARD_DB`, bounds reached), the reduced
    Hessian from differences of the gradient. A step is kept only when the reduced Hessian is positive definite,
    the step is a correction (at most :data:`NEWTON_STEP_MAX` in every coordinate), every margin stays above half
    of :data:`GUARD_DB` and the objective does not rise beyond its rounding; otherwise ``x`` stands.

    Parameters
    ----------
    at : callable
        ``x -> (objective, gradient, margins, jacobian)`` or ``None`` (:func:`slsqp_design`'s evaluation).
    x, lo, hi : ndarray, shape (n,)
    n_constraints : int

    Returns
    -------
    ndarray, shape (n,)
    """
    here = at(x)
    for _ in range(NEWTON_STEPS):
        if here is None:
            return x
        objective, grad, margins, jac = here
        rows = [jac[i] for i in range(n_constraints) if margins[i] - GUARD_DB < ACTIVE_DB]
        rows += [np.eye(len(x))[j] for j in range(len(x)) if x[j] <= lo[j] or x[j] >= hi[j]]
        if rows:
            _, sv, vt = np.linalg.svd(np.array(rows))
            rank = int(np.sum(sv > 1e-10 * sv[0]))
            z = vt[rank:].T
        else:
            z = np.eye(len(x))
        if z.shape[1] == 0:
            return x
        gz = z.T @ grad
        hz = np.empty((z.shape[1], z.shape[1]))
        for k in range(z.shape[1]):
            moved = at(x + NEWTON_DIFFERENCE * z[:, k])
            if moved is None:
                return x
            hz[:, k] = (z.T @ moved[1] - gz) / NEWTON_DIFFERENCE
        hz = 0.5 * (hz + hz.T)
        if np.linalg.eigvalsh(hz)[0] <= 0.0:
            return x
        step = z @ np.linalg.solve(hz, -gz)
        if np.max(np.abs(step)) > NEWTON_STEP_MAX:
            return x
        x_new = np.clip(x + step, lo, hi)
        there = at(x_new)
        if there is None or np.min(there[2]) < 0.5 * GUARD_DB or there[0] > objective + 1e-12:
            return x
        x, here = x_new, there  # the next step starts from the evaluation just made (the memo may have dropped it)
    return x


def lowest_of_starts(
    evaluate: Callable[[FloatArray], Evaluation | None],
    starts: Sequence[FloatArray],
    lo: FloatArray,
    hi: FloatArray,
    n_constraints: int,
    passes: Callable[[FloatArray], bool],
    *,
    below: float = np.inf,
    tighten: Callable[[FloatArray, Any], Tightened | None] | None = None,
) -> tuple[FloatArray, float] | None:
    """The lowest polished end of SLSQP from ``starts`` that ``passes``, if its objective is under ``below``.

    Each start is searched (:data:`SEARCH_FTOL`); the ends are taken from the lowest objective up, each polished
    (:func:`slsqp_design` at :data:`POLISH_FTOL` from where it ended) and judged by ``passes``, until the next end
    is :data:`NEAR_DB` above the best polished one. Ends within :data:`SAME_BASIN` of one already polished are
    skipped. With ``tighten``, a polished end that breaks a constraint the design does not carry (``|S|`` between
    the judged points) is polished again under the constraints ``tighten`` adds, up to :data:`EXCHANGE_ROUNDS`
    times (an exchange method: the points where the answer breaks the bound join the constraints), and dropped
    when it still breaks one.

    Parameters
    ----------
    evaluate, lo, hi, n_constraints
        As for :func:`slsqp_design`.
    starts : sequence of ndarray, shape (n,)
        The start points (held to the box).
    passes : callable
        ``x -> bool``: whether the design at ``x`` passes (the gate after the optimisation).
    below : float
        The objective (dB) an answer must be under (the design it would replace).
    tighten : callable, optional
        ``(x, added) -> (evaluate, n_constraints, added)``: the design with the constraints ``x`` breaks added to
        those ``added`` before (None at each end's first polish), or None when ``x`` breaks none.

    Returns
    -------
    (x, objective) or None
        None when no polished end passes under ``below``.
    """
    ends = []
    for i, x0 in enumerate(starts):
        x, objective = slsqp_design(evaluate, np.clip(x0, lo, hi), lo, hi, n_constraints, ftol=SEARCH_FTOL)
        if objective is not None and objective < below + NEAR_DB:
            ends.append((objective, i, x))
    ends.sort(key=lambda e: (e[0], e[1]))
    best: tuple[FloatArray, float] | None = None
    polished_from: list[FloatArray] = []
    for objective, _, x in ends:
        if best is not None and objective > best[1] + NEAR_DB:
            break
        if any(np.max(np.abs(x - y)) < SAME_BASIN for y in polished_from):
            continue
        polished_from.append(x)
        xp, objective_p = _polished(evaluate, x, lo, hi, n_constraints, tighten)
        if objective_p is None or objective_p >= below or (best is not None and objective_p >= best[1]):
            continue
        if passes(xp):
            best = (xp, objective_p)
    return best


def _polished(
    evaluate: Callable[[FloatArray], Evaluation | None],
    x: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    n_constraints: int,
    tighten: Callable[[FloatArray, Any], Tightened | None] | None,
) -> tuple[FloatArray, float | None]:
    """:func:`slsqp_design` at :data:`POLISH_FTOL` from ``x``, tightened and polished again while it breaks a
    constraint ``tighten`` adds (:func:`lowest_of_starts`); objective None when it is not admissible or still
    breaks one after :data:`EXCHANGE_ROUNDS`."""
    xp, objective = slsqp_design(evaluate, x, lo, hi, n_constraints, ftol=POLISH_FTOL, finish=True)
    if tighten is None:
        return xp, objective
    added = None
    for _ in range(EXCHANGE_ROUNDS):
        more = tighten(xp, added) if objective is not None else None
        if more is None:
            return xp, objective
        evaluate_more, n_more, added = more
        xp, objective = slsqp_design(evaluate_more, xp, lo, hi, n_more, ftol=POLISH_FTOL, finish=True)
    return xp, None if objective is None or tighten(xp, added) is not None else objective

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
  direction only to about 1e-6 relative, or on a failed line search where several margins and bounds meet; the
  Newton finish on the KKT system of its active set (:func:`newton_finish`) fixes it to about 1e-11 on the same
  test, and ``benchmarks/placement_rounding.py`` measures the placement of the modal stages move by at most
  1.2e-13.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from ift_ros.core.model.lti import FloatArray

GUARD_DB = 1e-6
"""The margin SLSQP keeps above ``S_b - margin`` (dB): its answer lies on the active constraint, and whether the
strict check after it passes must not be decided by rounding (the computations of ``|S|`` differ by ~1e-9 dB)."""
SEARCH_FTOL = 1e-6
"""SLSQP's accuracy goal (dB) while searching from each start: enough to rank the ends, and to end each search in
its own basin whatever the rounding (the module docstring)."""
POLISH_FTOL = 1e-14
"""Its goal (dB) for the answer, before :func:`newton_finish`: together they move the argument by at most 1.2e-13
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
NEWTON_STEPS = 6
"""Most Newton steps on the KKT system after a polish (:func:`newton_finish`; two or three reach
:data:`NEWTON_CONVERGED` from SLSQP's end)."""
NEWTON_CONVERGED = 1e-12
"""A Newton step under this in every coordinate ends the finish (the design's coordinates, log units)."""
ACTIVE_DB = 1e-7
"""A margin within this much (dB) of :data:`GUARD_DB` counts as an active constraint of the polished answer."""
ON_BOUND = 1e-9
"""A coordinate within this of a bound (log units) lies on it: SLSQP ends on a bound only to its rounding."""
INDEPENDENT = 1e-9
"""Active margin rows whose pivot falls below this times the largest (QR with pivoting) depend on the others."""
WRONG_SIGN = 1e-9
"""A multiplier of the wrong sign by more than this times the gradient's largest coordinate releases its margin
or bound."""
NEWTON_STEP_MAX = 1e-3
"""Largest coordinate of the finish's move kept (a longer one is not a correction of a polished answer)."""
NEWTON_RISE_DB = 1e-9
"""How much (dB) the finish may raise the objective: holding the active margins on :data:`GUARD_DB` from SLSQP's
end (within about 1e-10 dB of it) costs their multipliers times that."""
NEWTON_DIFFERENCE = 1e-6
"""The step of the gradient's differences that give the Lagrangian's Hessian (in the design's coordinates)."""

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
    """``x``, a polished SLSQP answer, moved to the KKT point of its active set: where the gradient of the
    Lagrangian vanishes and every active margin is :data:`GUARD_DB`.

    SLSQP stops once the objective falls by less than its own rounding (about 1e-15 of a few tens of dB), which
    fixes the argument along a direction of curvature ``c`` (dB per unit squared) only to about
    ``sqrt(1e-14 / c)``: 1e-6 relative for a filter's damping on a flat optimum, so another rounding of the same
    data ends elsewhere by more than a retune allows. It may also stop on a failed line search where several
    margins and bounds meet (a shaping filter reshaping a notch on a mode). The KKT point of the active set is a
    property of the data, wherever SLSQP stopped near it:

    * the active set (:func:`_active_set`): margins within :data:`ACTIVE_DB` of :data:`GUARD_DB`, coordinates
      within :data:`ON_BOUND` of a bound (put on it), rows that depend on the others dropped, and a margin or
      bound whose multiplier has the wrong sign released, one at a time;
    * the Hessian of the Lagrangian on the free coordinates, from differences of its gradient
      (:data:`NEWTON_DIFFERENCE`) at SLSQP's multipliers: the objective's own Hessian misses the margins'
      curvature, which near a mode is what holds the answer (its reduced Hessian can be indefinite where the
      Lagrangian's is not);
    * up to :data:`NEWTON_STEPS` Newton steps on the KKT system with that Hessian held (a chord method: its fixed
      point, the KKT point, does not depend on the Hessian's differences), until a step is under
      :data:`NEWTON_CONVERGED` in every coordinate.

    The end is kept only when the steps converged, the Lagrangian's reduced Hessian is positive definite (a
    minimum on the active set), the end is a correction (at most :data:`NEWTON_STEP_MAX` from ``x`` in every
    coordinate), every margin stays above half of :data:`GUARD_DB` and the objective rises by at most
    :data:`NEWTON_RISE_DB` (what holding the active margins on :data:`GUARD_DB` costs); otherwise ``x`` stands.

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
    x = np.asarray(x, dtype=float)
    here = at(x)
    if here is None or len(here[2]) != n_constraints:
        return x
    y = np.where(x - lo < ON_BOUND, lo, np.where(hi - x < ON_BOUND, hi, x))
    start = at(y)
    if start is None:
        return x
    rows, free, lam = _active_set(y, lo, hi, start)
    if not free.size:
        return x
    hessian = _lagrangian_hessian(at, y, free, rows, lam, start)
    if hessian is None:
        return x
    a = start[3][np.ix_(rows, free)]
    z = np.linalg.svd(a)[2][rows.size :].T if rows.size else np.eye(free.size)
    if z.shape[1] and np.linalg.eigvalsh(z.T @ hessian @ z)[0] <= 0.0:
        return x
    kkt = np.block([[hessian, -a.T], [a, np.zeros((rows.size, rows.size))]])
    there = start
    for _ in range(NEWTON_STEPS):
        _, grad, margins, jac = there
        rhs = np.concatenate([-grad[free], GUARD_DB - margins[rows]])
        kkt[free.size :, : free.size] = jac[np.ix_(rows, free)]
        kkt[: free.size, free.size :] = -jac[np.ix_(rows, free)].T
        try:
            step = np.linalg.solve(kkt, rhs)[: free.size]
        except np.linalg.LinAlgError:
            return x
        y = y.copy()
        y[free] += step
        if np.any(y < lo) or np.any(y > hi) or np.max(np.abs(y - x)) > NEWTON_STEP_MAX:
            return x
        moved = at(y)
        if moved is None:
            return x
        there = moved
        if np.max(np.abs(step)) < NEWTON_CONVERGED:
            if np.min(there[2]) < 0.5 * GUARD_DB or there[0] > here[0] + NEWTON_RISE_DB:
                return x
            return y
    return x


def _active_set(
    x: FloatArray, lo: FloatArray, hi: FloatArray, here: Evaluation
) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.intp], FloatArray]:
    """The active margins (independent rows), the free coordinates and the margins' multipliers at ``x`` (on its
    bounds where it is within :data:`ON_BOUND`), for :func:`newton_finish`.

    A margin within :data:`ACTIVE_DB` of :data:`GUARD_DB` is active and a coordinate on a bound is fixed; a margin
    row that depends on the others (rank of the rows, :data:`INDEPENDENT`) is dropped, as it adds no constraint at
    first order; then the multipliers of ``gradient = J_A^T lam`` on the free coordinates (least squares), and
    while one has the wrong sign (a margin's below zero, a bound's reduced gradient pointing into the box) the
    worst is released and the multipliers taken again.
    """
    _, grad, margins, jac = here
    rows = np.flatnonzero(margins - GUARD_DB < ACTIVE_DB)
    at_lo, at_hi = x <= lo, x >= hi
    if rows.size and not np.all(at_lo | at_hi):
        import scipy.linalg  # here, not at the top: every node process imports this module through ros.convert

        a = jac[np.ix_(rows, np.flatnonzero(~(at_lo | at_hi)))]
        r, pivots = scipy.linalg.qr(a.T, mode="r", pivoting=True)
        d = np.abs(np.diag(r))
        rank = int(np.sum(d > INDEPENDENT * d[0])) if d.size and d[0] > 0.0 else 0
        rows = np.sort(rows[pivots[:rank]])
    scale = float(np.max(np.abs(grad))) or 1.0
    lam = np.zeros(0)
    for _ in range(rows.size + len(x)):
        free = np.flatnonzero(~(at_lo | at_hi))
        a = jac[np.ix_(rows, free)]
        lam = np.asarray(np.linalg.lstsq(a.T, grad[free], rcond=None)[0]) if rows.size else np.zeros(0)
        reduced = grad - jac[rows].T @ lam
        wrong = np.concatenate([-lam, np.where(at_lo, -reduced, 0.0) + np.where(at_hi, reduced, 0.0)])
        k = int(np.argmax(wrong)) if wrong.size else 0
        if not wrong.size or wrong[k] <= WRONG_SIGN * scale:
            return rows, free, lam
        if k < rows.size:
            rows = np.delete(rows, k)
        else:
            at_lo[k - rows.size] = at_hi[k - rows.size] = False
    return rows, np.flatnonzero(~(at_lo | at_hi)), lam


def _lagrangian_hessian(
    at: Callable[[FloatArray], Evaluation | None],
    x: FloatArray,
    free: npt.NDArray[np.intp],
    rows: npt.NDArray[np.intp],
    lam: FloatArray,
    here: Evaluation,
) -> FloatArray | None:
    """The Hessian of ``objective - lam . margins[rows]`` on the ``free`` coordinates at ``x``, from forward
    differences of its gradient (:data:`NEWTON_DIFFERENCE`), symmetrised; None where a difference leaves the
    admissible designs."""

    def gradient(e: Evaluation) -> FloatArray:
        return np.asarray(e[1][free] - e[3][np.ix_(rows, free)].T @ lam)

    g0 = gradient(here)
    h = np.empty((free.size, free.size))
    for k, j in enumerate(free):
        y = x.copy()
        y[j] += NEWTON_DIFFERENCE
        moved = at(y)
        if moved is None:
            return None
        h[:, k] = (gradient(moved) - g0) / NEWTON_DIFFERENCE
    return 0.5 * (h + h.T)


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

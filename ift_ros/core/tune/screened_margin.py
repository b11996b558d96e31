"""A margin constraint at every point of a grid, handed to SLSQP only at the points that can bind.

SLSQP's subproblem is a least-squares problem over every constraint row: with thousands of FRF points it costs
milliseconds per iteration, while the ``|S|`` constraint binds at a few dozen points near the loop's crossover and
its resonances. :class:`ScreenedMargin` hands SLSQP the points whose margin lies within ``keep_db`` of its lower
limit at the start; after each solve, :meth:`ScreenedMargin.widen` checks every point at the answer and, when one
that was left out is violated, keeps it (and every point then within ``keep_db``) for a solve from the start
again. An answer is returned only when it keeps the margin at every point, so it solves the full problem: the
points left out are inactive there.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from ift_ros.core.model.lti import BoolArray, FloatArray
from ift_ros.errors import InvalidParameterError

if TYPE_CHECKING:
    import scipy.optimize as opt


class ScreenedMargin:
    """``margin(x) >= lb`` at every point, as a constraint on the points that can bind.

    Parameters
    ----------
    evaluate : callable
        ``x -> (margin, jacobian)``: the margin at every point, shape (M,), and its Jacobian, shape (M, n).
    x0 : ndarray, shape (n,)
        The start of the solve.
    lb : float
        The margin's lower limit.
    keep_db : float
        A point is handed to SLSQP when its margin is below ``lb + keep_db`` (at the start, or at an answer that
        violated a point left out).
    max_solves : int
        After this many solves that left a violated point out, every point is kept.
    """

    def __init__(
        self,
        evaluate: Callable[[FloatArray], tuple[FloatArray, FloatArray]],
        x0: FloatArray,
        *,
        lb: float,
        keep_db: float = 3.0,
        max_solves: int = 3,
    ) -> None:
        if not keep_db > 0.0:
            raise InvalidParameterError("keep_db", keep_db, "must be > 0")
        self._evaluate = evaluate
        self.lb = float(lb)
        self.keep_db = float(keep_db)
        self.max_solves = int(max_solves)
        m, _ = evaluate(np.asarray(x0, dtype=float))
        self.kept: BoolArray = np.asarray(m < self.lb + self.keep_db)
        self.kept[int(np.argmin(m))] = True  # at least one row
        self.solves = 0

    def constraint(self) -> opt.NonlinearConstraint:
        """The constraint on the points kept, with its Jacobian."""
        import scipy.optimize as opt

        idx = np.flatnonzero(self.kept)

        def fun(x: FloatArray) -> FloatArray:
            return np.asarray(self._evaluate(x)[0][idx])

        def jac(x: FloatArray) -> FloatArray:
            return np.asarray(self._evaluate(x)[1][idx])

        return opt.NonlinearConstraint(fun, self.lb, np.inf, jac=jac)

    def widen(self, x: FloatArray) -> bool:
        """After a solve ending at ``x``: whether a point left out is violated there (then solve again, with it and
        every point within ``keep_db`` of the limit at ``x`` kept; every point after ``max_solves`` such solves)."""
        m, _ = self._evaluate(np.asarray(x, dtype=float))
        if not np.any((m < self.lb) & ~self.kept):
            return False
        self.solves += 1
        self.kept = np.asarray(self.kept | (m < self.lb + self.keep_db))
        if self.solves >= self.max_solves:
            self.kept = np.ones_like(self.kept)
        return True

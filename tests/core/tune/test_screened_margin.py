"""The screened margin constraint: SLSQP on the points kept, widened until the answer keeps every point, against
linprog on the full problem."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.optimize as opt

from ift_ros.core.model.lti import FloatArray
from ift_ros.core.tune.screened_margin import ScreenedMargin
from ift_ros.errors import InvalidParameterError

# 400 half-planes a_i x <= b_i around the origin at distances 1..41: the near ones face away from the descent
# direction -C, so the rows that bind at the optimum are far from their limit at the start
C = np.array([-1.0, -0.3])  # minimise C x
ANGLES = np.linspace(0.0, 2.0 * np.pi, 400, endpoint=False)
A = np.column_stack([np.cos(ANGLES), np.sin(ANGLES)])
B = 1.0 + 20.0 * (1.0 + np.cos(ANGLES - np.arctan2(-C[1], -C[0])))


def _evaluate(x: FloatArray) -> tuple[FloatArray, FloatArray]:
    return np.asarray(B - A @ x), np.asarray(-A)


def _cost(x: FloatArray) -> float:
    return float(C @ x)


def _cost_grad(x: FloatArray) -> FloatArray:
    return C


def _solve(screen: ScreenedMargin, x0: FloatArray) -> tuple[FloatArray, int]:
    solves = 0
    while True:
        res = opt.minimize(
            _cost,
            x0,
            jac=_cost_grad,
            method="SLSQP",
            bounds=opt.Bounds([-50.0, -50.0], [50.0, 50.0]),
            constraints=[screen.constraint()],
            options={"maxiter": 200, "ftol": 1e-12},
        )
        solves += 1
        if not screen.widen(np.asarray(res.x)):
            return np.asarray(res.x), solves


def test_the_answer_is_the_full_problems() -> None:
    """Started where only the near rows are kept, the solve widens until its answer is linprog's on all 400 rows
    (to 1e-7), every row kept or satisfied there."""
    x0 = np.zeros(2)
    screen = ScreenedMargin(_evaluate, x0, lb=0.0, keep_db=3.0)
    assert 0 < int(screen.kept.sum()) < len(B)
    x, solves = _solve(screen, x0)
    full = opt.linprog(C, A_ub=A, b_ub=B, bounds=[(-50.0, 50.0)] * 2)
    assert full.x is not None
    assert np.max(np.abs(x - np.asarray(full.x, dtype=float))) < 1e-7
    assert np.min(B - A @ x) >= -1e-9
    assert solves >= 2  # the first answer violates a row left out


def test_kept_rows_and_widening() -> None:
    """The rows kept are those within keep_db of the limit at the start (and the tightest one); a violated row
    left out is kept after widen(), and after max_solves such solves every row is."""
    x0 = np.zeros(2)
    screen = ScreenedMargin(_evaluate, x0, lb=0.0, keep_db=3.0, max_solves=2)
    np.testing.assert_array_equal(screen.kept, B < 3.0)
    far = np.array([0.0, 30.0])
    assert screen.widen(far)
    assert np.all(screen.kept[(B - A @ far) < 3.0]) and np.all(screen.kept[B < 3.0]) and not np.all(screen.kept)
    assert not screen.widen(far)  # what it violates is kept
    assert screen.widen(np.array([0.0, -30.0]))
    assert np.all(screen.kept)
    assert not screen.widen(np.array([50.0, 50.0]))  # nothing is left out


def test_the_tightest_row_is_kept_when_none_is_near() -> None:
    """With every row farther than keep_db from the limit, the tightest is kept (SLSQP gets one row at least)."""
    screen = ScreenedMargin(_evaluate, np.zeros(2), lb=-10.0, keep_db=0.5)
    assert np.flatnonzero(screen.kept).tolist() == [int(np.argmin(B))]


@pytest.mark.parametrize("keep_db", [0.0, -1.0, float("nan")])
def test_a_keep_band_not_positive_is_refused(keep_db: float) -> None:
    with pytest.raises(InvalidParameterError, match="keep_db"):
        ScreenedMargin(_evaluate, np.zeros(2), lb=0.0, keep_db=keep_db)

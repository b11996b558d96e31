"""The polish's Newton finish: a polished answer moved to the KKT point of its active set, checked against
minima worked out by hand (a margin's curvature, a bound reached within rounding, a margin counted twice); a step
that is not a correction, or that would break a margin, is not taken."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.optimize as opt

from ift_ros.core.model.lti import FloatArray
from ift_ros.core.tune.slsqp_design import GUARD_DB, Evaluation, newton_finish, slsqp_design

LO, HI = np.full(2, -10.0), np.full(2, 10.0)


def _flat(x: FloatArray) -> Evaluation:
    """``30 + 100 (x0 - 1)^2 + 0.012 (cosh(x1 - 2) - 1) + 0.001 sin(x0 + x1)`` dB: ``x1`` a flat direction (its
    curvature about 0.012 dB per unit squared); one margin ``10 - x0`` far from binding."""
    u, w = x[1] - 2.0, 0.001 * np.cos(x[0] + x[1])
    f = 30.0 + 100.0 * (x[0] - 1.0) ** 2 + 0.012 * (np.cosh(u) - 1.0) + 0.001 * np.sin(x[0] + x[1])
    g = np.array([200.0 * (x[0] - 1.0) + w, 0.012 * np.sinh(u) + w])
    return float(f), g, np.array([10.0 - x[0]]), np.array([[-1.0, 0.0]])


def _on_a_line(x: FloatArray) -> Evaluation:
    """``30 + 0.006 |x - (1, 1)|^2`` dB under the margin ``1 - x0 - x1 >= GUARD_DB``: its minimum is the point of
    the line ``x0 + x1 = 1 - GUARD_DB`` nearest ``(1, 1)``, ``x0 = x1 = (1 - GUARD_DB) / 2``."""
    f = 30.0 + 0.006 * float(np.sum((x - 1.0) ** 2))
    return f, 0.012 * (x - 1.0), np.array([1.0 - x[0] - x[1]]), np.array([[-1.0, -1.0]])


def test_a_polish_along_a_flat_direction_ends_at_its_minimum() -> None:
    """SLSQP polished from (1.2, 1.5) stops where the objective stops falling by more than its rounding; finished,
    the answer is where the gradient vanishes (scipy's ``root`` on the gradient, from (1, 2)) to 1e-9."""

    def gradient(x: FloatArray) -> FloatArray:
        return _flat(x)[1]

    found = opt.root(gradient, np.array([1.0, 2.0]), tol=1e-14)
    assert found.success
    xf, objective = slsqp_design(_flat, np.array([1.2, 1.5]), LO, HI, 1, finish=True)
    assert np.max(np.abs(xf - found.x)) < 1e-9
    assert objective == pytest.approx(_flat(found.x)[0], abs=1e-13)


def test_the_finish_moves_along_an_active_margin_to_the_minimum_on_it() -> None:
    """From the line's point 1e-5 off the minimum along the line: one Newton step on the line's direction lands on
    ``((1 - GUARD_DB) / 2, (1 - GUARD_DB) / 2)``, the margin still ``GUARD_DB``."""
    m = (1.0 - GUARD_DB) / 2.0
    x = newton_finish(_on_a_line, np.array([m + 1e-5, m - 1e-5]), LO, HI, 1)
    assert x == pytest.approx([m, m], abs=1e-12)
    assert 1.0 - x[0] - x[1] == pytest.approx(GUARD_DB, abs=1e-12)


def test_a_step_that_is_no_correction_is_not_taken() -> None:
    """0.1 away from the flat minimum the Newton step (0.1) is longer than a correction of a polished answer: the
    point stands as it is."""
    x0 = np.array([1.0, 2.1])
    assert np.array_equal(newton_finish(_flat, x0, LO, HI, 1), x0)


def _beyond_a_line(x: FloatArray) -> Evaluation:
    """``30 + 0.006 |x - c|^2`` dB, ``c = ((1 - GUARD_DB) / 2 + 1e-4) (1, 1)``, under ``1 - x0 - x1 >= GUARD_DB``:
    the free minimum ``c`` lies 2e-4 beyond the line."""
    c = ((1.0 - GUARD_DB) / 2.0 + 1e-4) * np.ones(2)
    f = 30.0 + 0.006 * float(np.sum((x - c) ** 2))
    return f, 0.012 * (x - c), np.array([1.0 - x[0] - x[1]]), np.array([[-1.0, -1.0]])


def test_a_step_that_would_break_a_margin_is_not_taken() -> None:
    """From ``x0 = x1 = (1 - GUARD_DB) / 2 - 1e-6`` the margin is ``GUARD_DB`` + 2e-6, not active; the free Newton
    step (1e-4, a correction) would end where the margin is ``GUARD_DB`` - 2e-4 < 0, so the point stands."""
    x0 = ((1.0 - GUARD_DB) / 2.0 - 1e-6) * np.ones(2)
    assert np.array_equal(newton_finish(_beyond_a_line, x0, LO, HI, 1), x0)


def _in_a_disc(x: FloatArray) -> Evaluation:
    """``30 - x0`` dB under the margin ``1 - x0^2 - x1^2 >= GUARD_DB``: the objective is flat (no curvature at all),
    the margin's curvature alone holds the minimum, ``(sqrt(1 - GUARD_DB), 0)``."""
    return 30.0 - float(x[0]), np.array([-1.0, 0.0]), np.array([1.0 - x[0] ** 2 - x[1] ** 2]), -2.0 * x[None, :]


def test_the_finish_follows_the_margins_curvature_where_the_objective_has_none() -> None:
    """From the disc's edge 1e-4 rad off the minimum: the Lagrangian's Hessian (the margin's curvature times its
    multiplier) makes the finish land on ``(sqrt(1 - GUARD_DB), 0)`` to 1e-12, the margin on ``GUARD_DB``; the
    objective's own Hessian (zero) would leave the point where it is."""
    r, t = np.sqrt(1.0 - GUARD_DB), 1e-4
    x = newton_finish(_in_a_disc, r * np.array([np.cos(t), np.sin(t)]), LO, HI, 1)
    assert x == pytest.approx([r, 0.0], abs=1e-12)
    assert _in_a_disc(x)[2][0] == pytest.approx(GUARD_DB, abs=1e-12)


def _against_a_bound(x: FloatArray) -> Evaluation:
    """``30 + 0.006 ((x0 + 11)^2 + (x1 - 1)^2) + 0.001 x0 x1`` dB: with ``x0`` on its bound -10 the minimum in
    ``x1`` is ``1 + 0.01 / 0.012``; one margin ``10 - x0`` far from binding."""
    f = 30.0 + 0.006 * ((x[0] + 11.0) ** 2 + (x[1] - 1.0) ** 2) + 0.001 * x[0] * x[1]
    g = np.array([0.012 * (x[0] + 11.0) + 0.001 * x[1], 0.012 * (x[1] - 1.0) + 0.001 * x[0]])
    return float(f), g, np.array([10.0 - x[0]]), np.array([[-1.0, 0.0]])


def test_a_coordinate_within_rounding_of_its_bound_lies_on_it() -> None:
    """``x0`` 4e-15 inside its bound (where SLSQP leaves it), ``x1`` 1e-5 off: the finish puts ``x0`` on the bound
    and ``x1`` on ``1 + 0.01 / 0.012`` to 1e-12; taken as free, ``x0``'s Newton step (to the free minimum, far
    outside the box) would be no correction and the point would stand."""
    x1 = 1.0 + 0.01 / 0.012
    x = newton_finish(_against_a_bound, np.array([-10.0 + 4e-15, x1 + 1e-5]), LO, HI, 1)
    assert x[0] == -10.0
    assert x[1] == pytest.approx(x1, abs=1e-12)


def test_a_margin_counted_twice_is_one_constraint() -> None:
    """The line's margin given twice (as the measured and the debiased FRF give one mode's group): the finish
    drops the dependent row and lands on the line's minimum as with one."""

    def twice(x: FloatArray) -> Evaluation:
        f, g, m, j = _on_a_line(x)
        return f, g, np.concatenate([m, m]), np.vstack([j, j])

    m = (1.0 - GUARD_DB) / 2.0
    x = newton_finish(twice, np.array([m + 1e-5, m - 1e-5]), LO, HI, 2)
    assert x == pytest.approx([m, m], abs=1e-12)

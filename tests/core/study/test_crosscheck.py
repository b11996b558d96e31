"""The one rule a recomputed result is judged by (ift_ros.core.study.crosscheck.compare), on hand-made sequences."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from ift_ros.core.model.lti import FloatArray
from ift_ros.core.study.crosscheck import (
    OPTIMISED_REL_TOLERANCE,
    REL_TOLERANCE,
    RESIMULATED_REL_TOLERANCE,
    Agreement,
    compare,
    max_rel_difference,
)

RECORDED = np.array([[0.0, 0.0], [0.25, 0.4], [0.44, 0.6]])


def test_identical_is_bit_for_bit() -> None:
    a = compare(RECORDED.copy(), RECORDED, decisions=([(True, 0)], [(True, 0)]))
    assert (a.verdict, a.max_rel_difference, a.ok) == ("bit for bit", 0.0, True)
    assert a.describe() == "bit for bit"


def test_rounding_is_within_the_tolerance_and_reports_the_difference() -> None:
    got = RECORDED.copy()
    got[2, 0] += 2.2e-13 * 0.44  # 2.2e-13 relative to the column's largest |value| (0.44), as a BLAS kernel rounds
    a = compare(got, RECORDED)
    assert a.verdict == "within tolerance" and a.ok
    assert a.max_rel_difference == pytest.approx(2.2e-13, rel=1e-3)
    assert a.describe() == "within 1e-09 (max relative difference 2.2e-13)"


def test_beyond_the_tolerance_diverges() -> None:
    got = RECORDED.copy()
    got[1, 1] *= 1 + 3 * REL_TOLERANCE  # relative to 0.6, the column's largest: 2e-9
    a = compare(got, RECORDED)
    assert a.verdict == "diverged" and not a.ok
    assert a.max_rel_difference == pytest.approx(3 * REL_TOLERANCE * 0.4 / 0.6, rel=1e-6)
    assert "> 1e-09" in a.describe()


def test_another_iteration_count_or_decision_diverges() -> None:
    assert compare(RECORDED[:2], RECORDED).reason == "shape (2, 2) against the recorded (3, 2)"
    a = compare(RECORDED, RECORDED, decisions=([(True, 0), (False, 2)], [(True, 0), (True, 2)]))
    assert not a.ok and a.reason == "decision 1: (False, 2) against (True, 2)"
    assert not compare(RECORDED, RECORDED, decisions=([(True, 0)], [])).ok


def test_a_column_zero_throughout_counts_only_if_the_other_is_not() -> None:
    assert max_rel_difference([[0.0, 1.0]], [[0.0, 1.0]]) == 0.0
    assert max_rel_difference([[1e-300, 1.0]], [[0.0, 1.0]]) == float("inf")
    assert not compare([[float("nan"), 1.0]], [[0.0, 1.0]]).ok
    assert compare([[float("nan"), 1.0]], [[float("nan"), 1.0]]).verdict == "bit for bit"


# A column whose largest |recorded| is exactly 1 and a difference on an element recorded as 0: the relative difference
# is the perturbation itself, with no rounding (0.5e-9, 1e-9, 2e-9 ... are represented as given).
ONE = np.array([[1.0, 3.0], [0.0, -4.0]])


def _perturbed(d: float) -> FloatArray:
    got = ONE.copy()
    got[1, 0] = d
    return got


@pytest.mark.parametrize(
    ("which", "tolerance", "below", "beyond"),
    [
        ("default", 1e-9, "within 1e-09 (max relative difference 5e-10)", "max relative difference 2e-09 > 1e-09"),
        ("same data", 1e-9, "within 1e-09 (max relative difference 5e-10)", "max relative difference 2e-09 > 1e-09"),
        ("resimulated", 1e-5, "within 1e-05 (max relative difference 5e-06)", "max relative difference 2e-05 > 1e-05"),
        ("optimised", 1e-6, "within 1e-06 (max relative difference 5e-07)", "max relative difference 2e-06 > 1e-06"),
    ],
)
def test_each_tolerance_holds_at_half_and_at_itself_and_diverges_at_twice(
    which: str, tolerance: float, below: str, beyond: str
) -> None:
    """REL_TOLERANCE is 1e-9 (and compare's default), RESIMULATED_REL_TOLERANCE 1e-5, OPTIMISED_REL_TOLERANCE 1e-6;
    a difference equal to the tolerance is within it."""
    constant = {"same data": REL_TOLERANCE, "resimulated": RESIMULATED_REL_TOLERANCE}.get(
        which, OPTIMISED_REL_TOLERANCE
    )

    def judged(d: float) -> Agreement:
        if which == "default":
            return compare(_perturbed(d), ONE)
        return compare(_perturbed(d), ONE, rel_tolerance=constant)

    half, at, twice = judged(0.5 * tolerance), judged(tolerance), judged(2.0 * tolerance)
    assert (half.verdict, half.max_rel_difference, half.rel_tolerance, half.reason) == (
        "within tolerance",
        0.5 * tolerance,
        tolerance,
        "",
    )
    assert half.ok and half.describe() == below
    assert (at.verdict, at.max_rel_difference) == ("within tolerance", tolerance)
    assert (twice.verdict, twice.max_rel_difference, twice.reason) == ("diverged", 2.0 * tolerance, beyond)
    assert not twice.ok and twice.describe() == "DIVERGED: " + beyond


N_DECISIONS = 4


@pytest.mark.parametrize("index", range(N_DECISIONS))
def test_a_decision_that_differs_at_any_index_diverges(index: int) -> None:
    """Every decision is compared, the first and the last included, even with the parameters bit for bit."""
    recorded = [(True, i) for i in range(N_DECISIONS)]
    mine = list(recorded)
    mine[index] = (False, index)
    a = compare(ONE, ONE, decisions=(mine, recorded))
    assert (a.verdict, a.max_rel_difference, a.ok) == ("diverged", float("inf"), False)
    assert a.reason == f"decision {index}: (False, {index}) against (True, {index})"
    assert compare(ONE, ONE, decisions=(list(recorded), recorded)).verdict == "bit for bit"


def test_decisions_of_another_length_diverge_naming_both_counts() -> None:
    a = compare(ONE, ONE, decisions=([1, 2], [1]))
    assert (a.verdict, a.max_rel_difference, a.reason) == ("diverged", float("inf"), "2 decisions against 1")
    assert compare(ONE, ONE, decisions=([], [0])).reason == "0 decisions against 1"


def test_equal_decisions_leave_the_verdict_to_the_parameters() -> None:
    a = compare(_perturbed(2e-9), ONE, decisions=([True], [True]))
    assert a.verdict == "diverged" and a.reason == "max relative difference 2e-09 > 1e-09"
    assert compare(_perturbed(5e-10), ONE, decisions=([True], [True])).verdict == "within tolerance"


def test_another_shape_diverges_with_an_infinite_difference() -> None:
    a = compare(ONE[:, :1], ONE, rel_tolerance=1e-5)
    assert (a.verdict, a.max_rel_difference, a.rel_tolerance) == ("diverged", float("inf"), 1e-5)
    assert a.reason == "shape (2, 1) against the recorded (2, 2)"
    assert max_rel_difference([1.0, 2.0], [1.0, 2.0, 3.0]) == float("inf")


def test_the_difference_is_relative_to_each_columns_largest_recorded_magnitude() -> None:
    # column 0: |0.5| over 2 (the -2, by magnitude); column 1: 0.5 over 100
    recorded = [[-2.0, 100.0], [1.0, 50.0]]
    assert max_rel_difference([[-2.0, 100.0], [1.5, 50.0]], recorded) == 0.25
    assert max_rel_difference([[-2.0, 100.5], [1.0, 50.0]], recorded) == 0.005
    assert max_rel_difference([[3.0]], [[1.0]]) == 2.0  # over the recorded 1, not the recomputed 3
    assert max_rel_difference([1.0, 2.5], [1.0, 2.0]) == 0.25  # 1-D: one column
    assert max_rel_difference(2.5, 2.0) == 0.25
    assert max_rel_difference([], []) == 0.0


def test_a_nan_recorded_on_both_sides_neither_counts_nor_scales() -> None:
    recorded = [[float("nan")], [2.0]]
    assert max_rel_difference([[float("nan")], [2.2]], recorded) == pytest.approx(0.1, rel=1e-12)
    assert max_rel_difference([[1.0], [2.0]], recorded) == float("inf")
    assert max_rel_difference([[float("nan")], [2.0]], [[1.0], [2.0]]) == float("inf")


def test_exact_numbers_are_judged_as_their_float64_values() -> None:
    """Fractions and integers beyond 64 bits, on either side, are converted to float64 before they are judged."""
    assert max_rel_difference([[Fraction(5, 4)]], [[1.0]]) == 0.25
    assert max_rel_difference([[1.25]], [[Fraction(1)]]) == 0.25
    assert compare([[Fraction(1, 3)]], [[1.0 / 3.0]]).verdict == "bit for bit"
    assert compare([[1.0 / 3.0]], [[Fraction(1, 3)]]).verdict == "bit for bit"
    assert compare([2**70], [float(2**70)]).verdict == "bit for bit"


def test_a_nan_recorded_does_not_scale_the_column() -> None:
    """The column's scale is its largest |recorded| apart from NaN: a NaN does not count as a magnitude of 1."""
    assert max_rel_difference([[float("nan")], [0.625]], [[float("nan")], [0.5]]) == 0.25  # 0.125 over 0.5
    assert max_rel_difference([[float("nan")], [0.5]], [[float("nan")], [0.0]]) == float("inf")


@pytest.mark.filterwarnings("error")
def test_a_column_zero_throughout_is_judged_without_a_floating_point_warning() -> None:
    """No division by the zero scale happens (no RuntimeWarning), whether the other side is zero or not."""
    assert max_rel_difference([[0.0, 1.0]], [[0.0, 1.0]]) == 0.0
    assert max_rel_difference([[1e-300, 1.0]], [[0.0, 1.0]]) == float("inf")
    assert compare([[0.5, 1.0]], [[0.0, 1.0]]).max_rel_difference == float("inf")


@pytest.mark.parametrize(
    ("recomputed", "decisions", "verdict"),
    [
        (ONE, None, "bit for bit"),
        (_perturbed(5e-6), None, "within tolerance"),
        (_perturbed(2e-5), None, "diverged"),
        (ONE, ([True, False], [True, True]), "diverged"),
        (ONE, ([True], [True, True]), "diverged"),
    ],
    ids=["bit for bit", "within", "beyond", "another decision", "another count"],
)
def test_every_verdict_carries_the_tolerance_it_was_judged_against(
    recomputed: FloatArray, decisions: tuple[list[bool], list[bool]] | None, verdict: str
) -> None:
    a = compare(recomputed, ONE, decisions=decisions, rel_tolerance=1e-5)
    assert (a.verdict, a.rel_tolerance) == (verdict, 1e-5)

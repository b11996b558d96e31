"""The one rule a recomputed result is judged by (ift_ros.core.study.crosscheck.compare), on hand-made sequences."""

from __future__ import annotations

import numpy as np
import pytest

from ift_ros.core.study.crosscheck import REL_TOLERANCE, compare, max_rel_difference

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

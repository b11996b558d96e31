"""The |S| constraint folded into soft minima: never above a group's smallest margin, within tau ln(n) of it, its
Jacobian a finite difference, no group across two FRFs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ift_ros.core.tune.grouped_margin import GroupedMargin
from ift_ros.errors import InvalidParameterError


def test_groups_are_adjacent_points_and_never_span_two_frfs() -> None:
    g = GroupedMargin.over([5, 3], size=2)
    # FRF 1: points 0-1, 2-3, 4; FRF 2: points 5-6, 7
    assert g.starts.tolist() == [0, 2, 4, 5, 7] and g.n_groups == 5 and g.n_points == 8


def test_each_group_is_a_soft_minimum_never_above_its_smallest_margin() -> None:
    rng = np.random.default_rng(3)
    m = rng.uniform(-2.0, 6.0, 100)
    g = GroupedMargin.over([60, 40], size=16, tau_db=0.05)
    value, _ = g.fold(m, np.zeros((100, 2)))
    bounds = [(0, 16), (16, 32), (32, 48), (48, 60), (60, 76), (76, 92), (92, 100)]
    for v, (a, b) in zip(value, bounds, strict=True):
        smallest = m[a:b].min()
        assert smallest - 0.05 * math.log(b - a) - 1e-12 <= v <= smallest + 1e-12
    # n equal margins: exactly tau ln(n) below them (hand-worked: -tau ln(n e^{-m/tau}) = m - tau ln n)
    equal, _ = GroupedMargin.over([4], size=4, tau_db=0.1).fold(np.full(4, 1.5), np.zeros((4, 1)))
    assert equal[0] == pytest.approx(1.5 - 0.1 * math.log(4.0), abs=1e-12)


def test_the_jacobian_is_a_finite_difference_of_the_soft_minima() -> None:
    rng = np.random.default_rng(7)
    a = rng.normal(size=(50, 3))  # margins linear in x: m(x) = b + A x
    b = rng.uniform(0.0, 0.3, 50)
    g = GroupedMargin.over([30, 20], size=8, tau_db=0.05)
    x = rng.normal(scale=0.01, size=3)
    _, jac = g.fold(b + a @ x, a)
    h = 1e-6
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        up, _ = g.fold(b + a @ (x + e), a)
        down, _ = g.fold(b + a @ (x - e), a)
        np.testing.assert_allclose(jac[:, k], (up - down) / (2 * h), rtol=1e-5, atol=1e-7)


def test_a_far_negative_margin_stays_in_its_own_group() -> None:
    m = np.zeros(8)
    m[1] = -50.0
    value, _ = GroupedMargin.over([4, 4], size=4).fold(m, np.zeros((8, 1)))
    assert value[0] == pytest.approx(-50.0, abs=1e-9) and value[1] < 0.0 and value[1] > -0.03


@pytest.mark.parametrize("lengths", [[], [0, 3], [5, -1]])
def test_bad_groupings_are_refused(lengths: list[int]) -> None:
    with pytest.raises(InvalidParameterError):
        GroupedMargin.over(lengths)


def test_margins_of_the_wrong_length_are_refused() -> None:
    with pytest.raises(InvalidParameterError, match="margin_db"):
        GroupedMargin.over([4]).fold(np.zeros(5), np.zeros((5, 1)))

"""Shaping filters: each one added lowers the error python-control reads under the same bound, keeps the
refinement's structure rules, and is designed with gradients a finite difference confirms; the placement keeps the
notches that helped most and drops the others only where the filters do better."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.identify.output_noise import OutputNoise
from ift_ros.core.model.controllers import ControllerParams
from ift_ros.core.study.crosscheck import OPTIMISED_REL_TOLERANCE
from ift_ros.core.tune import placement
from ift_ros.core.tune.disturbance_weights import DisturbanceWeights, disturbance_weights
from ift_ros.core.tune.grouped_margin import GroupedMargin
from ift_ros.core.tune.placement import LoopDesign, Placement, PlacementSettings, place_controller
from ift_ros.core.tune.shaping import (
    FILTER_HZ_LO,
    KP_RANGE,
    LOOP_NAMES,
    JudgedPoints,
    ShapingProblem,
    add_shaping_filters,
)
from ift_ros.errors import InvalidParameterError
from tests.core.tune.test_placement_decisions import BOUND as BOUND_G
from tests.core.tune.test_placement_decisions import START as START_G
from tests.core.tune.test_placement_decisions import THREE
from tests.core.tune.test_placement_for_disturbance import BOUND, MASS, PHI_V, SETTINGS, START, F, _plant, _s

NOISE = OutputNoise(F, PHI_V * np.abs(_s(START, F)) ** 2)  # what the start's loop left in the FRF experiment
FRF = FrequencyResponse(F, _plant(F), np.ones(F.size), noise=NOISE)
LIMIT_DB = 6.0 - 0.5


def _error_power(params: ControllerParams) -> float:
    """The output disturbance's power the loop leaves, read with python-control (m^2)."""
    return float(np.sum(PHI_V * np.abs(_s(params, F)) ** 2) * 2.0)


@pytest.fixture(scope="module")
def shaped() -> dict[int, Placement]:
    return {k: place_controller(FRF, START, BOUND, replace(SETTINGS, shaped_filters=k)) for k in (0, 1, 2)}


def test_each_shaping_filter_lowers_the_error_under_the_same_bound(shaped: dict[int, Placement]) -> None:
    power = [_error_power(shaped[k].params) for k in (0, 1, 2)]
    assert power[1] < 0.8 * power[0] and power[2] < 0.8 * power[1]
    for k in (0, 1, 2):
        assert np.max(20 * np.log10(np.abs(_s(shaped[k].params, F)))) <= LIMIT_DB + 1e-6
        assert len(shaped[k].params.notches) == shaped[k].design.shaping == k  # this stage has no resonance


def test_the_shaping_filters_keep_the_refinements_structure_rules(shaped: dict[int, Placement]) -> None:
    for k in (1, 2):
        pl = shaped[k]
        assert pl.shaping_filters == pl.params.notches
        for n in pl.shaping_filters:
            assert 1 / 1.1 - 1e-9 <= n.fp_hz / n.fz_hz <= 1.1 + 1e-9
            assert n.zeta_z <= n.zeta_p * (1 + 1e-12) and n.fz_hz >= FILTER_HZ_LO * (1 - 1e-12)
        assert shaped[0].params.kp / KP_RANGE <= pl.params.kp <= shaped[0].params.kp * KP_RANGE


def _problem(loop: ControllerParams, n_filters: int) -> tuple[ShapingProblem, DisturbanceWeights, JudgedPoints]:
    w = disturbance_weights(NOISE, FRF, START, MASS)
    judged = JudgedPoints(F, _plant(F), np.full(F.size, LIMIT_DB), GroupedMargin.over([F.size]))
    lower, upper = (0.0, 0.5, 0.01, 20.0, 0.1), (0.0, 1500.0, 1500.0, 2250.0, 2.0)
    return ShapingProblem(loop, n_filters, w, judged, ratio_max=1.1, lower=lower, upper=upper), w, judged


def test_the_objective_is_python_controls_error_power_and_its_gradients_finite_differences(
    shaped: dict[int, Placement],
) -> None:
    problem, w, _ = _problem(shaped[0].params, 2)
    x = problem.start((100.0, 700.0)) + np.linspace(-0.05, 0.05, len(problem.names))
    q = problem.params(x)
    assert q is not None
    r = problem.evaluate(x)
    assert r is not None
    objective, gradient, margins, jacobian = r
    # python-control's S on the weights' points; below the FRF's first point (6 Hz) the weights' plant is the fitted
    # mass line without the stage's delay, a difference of order 1e-6 dB in the total
    c = np.asarray(_s(q, w.f_hz))
    assert objective == pytest.approx(10 * math.log10(float(w.weights_m2 @ np.abs(c) ** 2) / w.total_m2), abs=1e-5)
    h = 1e-6
    for k in range(len(x)):
        e = np.zeros(len(x))
        e[k] = h
        up, down = problem.evaluate(x + e), problem.evaluate(x - e)
        assert up is not None and down is not None
        assert gradient[k] == pytest.approx((up[0] - down[0]) / (2 * h), rel=1e-4, abs=1e-6)
        np.testing.assert_allclose(jacobian[:, k], (up[2] - down[2]) / (2 * h), rtol=1e-4, atol=1e-5)
    assert margins.shape == (problem.judged.grouping.n_groups,)


def test_only_a_design_that_passes_is_returned(shaped: dict[int, Placement]) -> None:
    loop = shaped[0].params
    _, w, judged = _problem(loop, 1)
    lower, upper = (0.0, 0.5, 0.01, 20.0, 0.1), (0.0, 1500.0, 1500.0, 2250.0, 2.0)
    assert add_shaping_filters(loop, 1, w, judged, lambda q: False, ratio_max=1.1, lower=lower, upper=upper) is None
    seen: list[ControllerParams] = []

    def soft_only(q: ControllerParams) -> bool:
        seen.append(q)
        return q.kp <= loop.kp  # refuses the stiffer designs the filters reach

    got = add_shaping_filters(loop, 1, w, judged, soft_only, ratio_max=1.1, lower=lower, upper=upper)
    assert seen and (got is None or got.params.kp <= loop.kp)


@pytest.mark.parametrize(("n_filters", "ratio"), [(0, 1.1), (3, 1.1), (1, 0.9), (1, math.nan)])
def test_bad_problems_are_refused(shaped: dict[int, Placement], n_filters: int, ratio: float) -> None:
    w = disturbance_weights(NOISE, FRF, START, MASS)
    judged = JudgedPoints(F, _plant(F), np.full(F.size, LIMIT_DB), GroupedMargin.over([F.size]))
    with pytest.raises(InvalidParameterError):
        ShapingProblem(shaped[0].params, n_filters, w, judged, ratio_max=ratio, lower=(0.0,) * 5, upper=(1.0,) * 5)


# --- which notches the placement keeps, on a design step stood in for by a table of objectives ---


def _table_placement(table: dict[tuple[tuple[float, ...], int], float], monkeypatch: pytest.MonkeyPatch) -> Placement:
    """The greedy picks 800 Hz first, then 1500 Hz (objectives -10.5, -10.9 dB); the shaped designs read the table."""
    greedy = {(): -10.0, (800.0,): -10.5, (1500.0,): -10.3, (4750.0,): -9.0, (800.0, 1500.0): -10.9}

    def design(work: Any, rigid: Any, base: ControllerParams, notches: Any, *a: Any, **kw: Any) -> LoopDesign | None:
        hz = tuple(round(n.fz_hz, 6) for n in notches)
        k = kw.get("shaping", 0)
        v = greedy.get(hz, -9.0) if k == 0 else table.get((hz, k))
        return None if v is None else LoopDesign(base, v, -1.0, 100.0, shaping=k)

    monkeypatch.setattr(placement, "design_loop", design)
    monkeypatch.setattr(placement, "disturbance_weights", lambda *a: "weights")
    frf = replace(THREE, noise=OutputNoise(THREE.f_hz, np.ones(THREE.f_hz.size)))
    st = PlacementSettings(min_peak_db=10.0, welch_fit=False, max_notches=2)
    return place_controller(frf, START_G, BOUND_G, st)


def test_the_notch_that_helped_most_is_kept_where_one_filter_beside_it_does_best(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    pl = _table_placement({((800.0,), 1): -11.2, ((), 2): -11.1}, monkeypatch)
    assert pl.notched == (0,) and pl.design.objective_db == -11.2 and pl.design.shaping == 1


def test_every_notch_is_dropped_where_two_filters_do_best(monkeypatch: pytest.MonkeyPatch) -> None:
    pl = _table_placement({((800.0,), 1): -11.2, ((), 2): -11.5}, monkeypatch)
    assert pl.notched == () and pl.design.objective_db == -11.5 and pl.design.shaping == 2


def test_the_notches_stay_where_no_filter_does_better(monkeypatch: pytest.MonkeyPatch) -> None:
    pl = _table_placement({((800.0,), 1): -10.8, ((), 2): -10.9}, monkeypatch)
    assert pl.notched == (0, 1) and pl.design.objective_db == -10.9 and pl.design.shaping == 0


def test_the_shaped_loop_keeps_the_bound_between_the_frfs_points(shaped: dict[int, Placement]) -> None:
    """A sharp shaping filter can put a peak of |S| between two points of the 2 Hz FRF; the design holds its
    bound at the points between them too, so python-control reads it under the bound on a 0.1 Hz grid (the plant
    between the points is interpolated, 0.05 dB allowed for that)."""
    fine = np.arange(F[0], F[-1], 0.1)
    for k in (1, 2):
        assert np.max(20 * np.log10(np.abs(_s(shaped[k].params, fine)))) <= LIMIT_DB + 0.05


def test_a_shaped_design_does_not_move_with_the_rounding_of_its_frf(shaped: dict[int, Placement]) -> None:
    """Another BLAS kernel or thread count rounds the FRF's last bits differently; the design must not move by more
    than the retune's tolerance with it (stopped at the search's ftol, it moved by 8e-4 to 0.8)."""
    loop = shaped[0].params
    _, w, judged = _problem(loop, 1)
    lower, upper = (0.0, 0.5, 0.01, 20.0, 0.1), (0.0, 1500.0, 1500.0, 2250.0, 2.0)

    def design(points: JudgedPoints) -> np.ndarray:
        got = add_shaping_filters(loop, 1, w, points, lambda q: True, ratio_max=1.1, lower=lower, upper=upper)
        assert got is not None
        (n,) = got.params.notches
        return np.array([*got.params.feedback_vector(LOOP_NAMES), n.fz_hz, n.zeta_z, n.fp_hz, n.zeta_p])

    reference = design(judged)
    rng = np.random.default_rng(0)
    for _ in range(3):
        rounded = replace(judged, plant=judged.plant * (1.0 + 1e-14 * rng.standard_normal(judged.plant.size)))
        assert np.max(np.abs(design(rounded) - reference) / np.abs(reference)) <= OPTIMISED_REL_TOLERANCE

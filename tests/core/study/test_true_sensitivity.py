"""The study's judge on the true plant: max |S| refined at every near-largest grid peak, g, unsafe(epsilon), stability.

The loop of most tests is built so that its answers are known apart from the judge: a mass with a lightly damped
resonance at 1500 Hz, partly cancelled by a notch, under a PID at 100 Hz. Its |S| has a broad peak near 229 Hz
(crossover) and a narrow one at 1500 Hz (the notch's residual) that is truly 0.3 dB higher. Each test chooses the
grid so that a decision of the judge matters, and python-control (the plant ZOH-discretised from the same continuous
transfer function, the controller from :mod:`ift_ros.testing.judge`) gives the true maxima on a 200000-point grid
refined by scipy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import control
import numpy as np
import pytest
import scipy.optimize as opt

from ift_ros.core.model.controllers import ControllerParams, LowPass, Notch, realise
from ift_ros.core.model.lti import ComplexArray, FloatArray, StateSpace
from ift_ros.core.model.plants import DiscretePlant, from_continuous_tf, wafer_stage_eq27
from ift_ros.core.scenario import Scenario, load_scenario
from ift_ros.core.study.true_sensitivity import GRID_POINTS, TrueSensitivity, true_grid, true_sensitivity
from ift_ros.core.tune.ift import SensitivityBound
from ift_ros.testing.judge import controller_tf

TS = 1e-4
MASS_KG = 10.0
RESONANCE_HZ = 1500.0
RESONANCE_ZETA = 0.003
RESONANCE_GAIN = 0.5
_W = 2.0 * math.pi * RESONANCE_HZ
NUM_S = [1.0 + RESONANCE_GAIN, 2.0 * RESONANCE_ZETA * _W, _W**2]
"""``1/(m s^2) + g/(m (s^2 + 2 zeta w s + w^2))`` over one denominator, descending powers of s."""
DEN_S = [float(x) for x in np.polymul([MASS_KG, 0.0, 0.0], [1.0, 2.0 * RESONANCE_ZETA * _W, _W**2])]
KP = MASS_KG * (2.0 * math.pi * 100.0) ** 2 / 3.0
KP_CRITICAL = 4.1203e6
"""The gain (N/m) above which the loop is unstable (python-control's poles, checked in the test that uses it)."""
BROAD = (150.0, 400.0)
NARROW = (1400.0, 1600.0)
"""Windows (Hz) holding the broad and the narrow peak of |S|."""


def pid(kp: float = KP, scale: float = 1.0) -> ControllerParams:
    """The loop's PID; ``scale`` multiplies every frequency and divides the sample time (the same discrete loop)."""
    return ControllerParams(
        kp=kp,
        fd_hz=100.0 / 3.0 * scale,
        fi_hz=12.5 * scale,
        lowpass=LowPass(500.0 * scale, 0.7),
        notches=(Notch(RESONANCE_HZ * scale, 0.175, RESONANCE_HZ * scale, 0.3),),
        ts_s=TS / scale,
    )


@dataclass(frozen=True)
class Peak:
    s_db: float
    f_hz: float


@dataclass(frozen=True)
class Oracle:
    """|S| of the loop by python-control alone (not the project's plant, controller or judge)."""

    plant: Any
    controller: Any

    def s_db(self, f_hz: FloatArray) -> FloatArray:
        z = np.exp(2j * np.pi * np.asarray(f_hz, dtype=float) * TS)
        loop = np.asarray(self.controller(z)) * np.asarray(self.plant(z))
        return np.asarray(-20.0 * np.log10(np.abs(1.0 + loop)))

    def peak(self, lo_hz: float, hi_hz: float) -> Peak:
        """The largest |S| in ``[lo_hz, hi_hz]``: a 200000-point grid, then a bounded search around its best point."""
        f = np.geomspace(lo_hz, hi_hz, 200_000)
        k = int(np.argmax(self.s_db(f)))
        r = opt.minimize_scalar(
            lambda x: -float(self.s_db(np.array([x]))[0]),
            bounds=(f[k - 1], f[k + 1]),
            method="bounded",
            options={"xatol": 1e-10 * f[k]},
        )
        return Peak(-float(r.fun), float(r.x))

    def stable(self, params: ControllerParams) -> bool:
        cl = control.feedback(controller_tf(params) * self.plant, 1)
        return bool(np.max(np.abs(control.poles(cl))) < 1.0)


@dataclass(frozen=True)
class Loop:
    plant: DiscretePlant
    params: ControllerParams
    oracle: Oracle
    broad: Peak
    narrow: Peak


@pytest.fixture(scope="module")
def loop() -> Loop:
    params = pid()
    oracle = Oracle(control.c2d(control.tf(NUM_S, DEN_S), TS, "zoh"), controller_tf(params))
    lp = Loop(from_continuous_tf(NUM_S, DEN_S, ts_s=TS), params, oracle, oracle.peak(*BROAD), oracle.peak(*NARROW))
    assert lp.narrow.s_db - lp.broad.s_db == pytest.approx(0.305, abs=0.01)  # the construction
    return lp


def log_grid(anchor_hz: float, ratio: float, phase: float, lo_hz: float = 100.0, hi_hz: float = 3000.0) -> FloatArray:
    """``anchor_hz * ratio**(k + phase)`` for every integer k that keeps it in ``[lo_hz, hi_hz]``."""
    k_lo = math.ceil(math.log(lo_hz / anchor_hz) / math.log(ratio) - phase)
    k_hi = math.floor(math.log(hi_hz / anchor_hz) / math.log(ratio) - phase)
    return np.asarray(anchor_hz * ratio ** (np.arange(k_lo, k_hi + 1) + phase))


def window_max(oracle: Oracle, f: FloatArray, window: tuple[float, float]) -> float:
    inside = f[(f >= window[0]) & (f <= window[1])]
    return float(np.max(oracle.s_db(inside)))


def judged(lp: Loop, f: FloatArray, bound: SensitivityBound | None = None) -> TrueSensitivity:
    return true_sensitivity(lp.plant, lp.params, SensitivityBound(9.5) if bound is None else bound, f_hz=f)


# -- the refinement -----------------------------------------------------------------------------------------
@pytest.mark.parametrize(("gap_db", "refined"), [(-0.5, True), (-0.9, True), (-1.1, False)])
def test_every_grid_peak_within_1_db_of_the_grid_largest_is_refined(loop: Loop, gap_db: float, refined: bool) -> None:
    """The grid reads the narrow peak ``gap_db`` below the broad one (it lies midway between two points), yet it is
    truly the higher: within 1 dB the judge refines it and returns its true maximum; 1.1 dB below it stays unrefined
    and the judge returns the broad peak's."""

    def gap(ratio: float) -> float:
        f = log_grid(loop.narrow.f_hz, ratio, 0.5)
        return window_max(loop.oracle, f, NARROW) - window_max(loop.oracle, f, BROAD) - gap_db

    f = log_grid(loop.narrow.f_hz, opt.brentq(gap, 1.0005, 1.01, xtol=1e-12), 0.5)
    assert gap(float(f[1] / f[0])) == pytest.approx(0.0, abs=1e-6)
    v = judged(loop, f)
    want = loop.narrow if refined else loop.broad
    assert v.max_s_db == pytest.approx(want.s_db, abs=1e-4)
    assert v.f_peak_hz == pytest.approx(want.f_hz, rel=1e-4)
    assert v.g_db == pytest.approx(want.s_db - 9.5, abs=1e-4)


@pytest.mark.parametrize("phase", [0.25, -0.25], ids=["peak-below-a-point", "peak-above-a-point"])
def test_the_refinement_searches_both_sides_of_a_grid_peak(loop: Loop, phase: float) -> None:
    """The true narrow peak lies a quarter spacing below (or above) its nearest grid point: the search between both
    neighbours finds it, frequency and value."""
    f = log_grid(loop.narrow.f_hz, 1.0025, phase)
    nearest = int(np.argmin(np.abs(f - loop.narrow.f_hz)))
    assert (f[nearest] > loop.narrow.f_hz) == (phase > 0)
    assert loop.narrow.s_db - window_max(loop.oracle, f, NARROW) > 0.1  # the grid alone reads it low
    v = judged(loop, f)
    assert v.max_s_db == pytest.approx(loop.narrow.s_db, abs=1e-4)
    assert v.f_peak_hz == pytest.approx(loop.narrow.f_hz, rel=1e-5)


@pytest.mark.parametrize("end", ["first", "last"])
def test_a_largest_grid_point_at_either_end_of_the_grid_is_refined(loop: Loop, end: str) -> None:
    """The grid ends a quarter spacing past the narrow peak, so its largest point is its first (last) one, not a
    local maximum of its interior: the judge still searches next to it and finds the true peak."""
    if end == "first":
        f = log_grid(loop.narrow.f_hz, 1.0025, -0.25, lo_hz=loop.narrow.f_hz / 1.003)
    else:
        f = log_grid(loop.narrow.f_hz, 1.0025, 0.25, hi_hz=loop.narrow.f_hz * 1.003)
    s = loop.oracle.s_db(f)
    assert int(np.argmax(s)) == (0 if end == "first" else len(f) - 1)
    assert loop.narrow.s_db - float(np.max(s)) > 0.1
    v = judged(loop, f)
    assert v.max_s_db == pytest.approx(loop.narrow.s_db, abs=1e-4)
    assert v.f_peak_hz == pytest.approx(loop.narrow.f_hz, rel=1e-5)


def test_a_local_maximum_next_to_the_first_point_is_refined(loop: Loop) -> None:
    """The grid's second point is a local maximum of the broad peak, read 0.02 dB low (its neighbours are 160 and
    400 Hz), and the grid's largest lies at the narrow peak: the judge refines the second point too, so g under a bound
    of 4 dB up to 500 Hz is the broad peak's true |S| minus 4 dB."""
    bound = SensitivityBound(((100.0, 4.0), (500.0, 4.0), (1000.0, 9.5), (3000.0, 9.5)))
    f = np.concatenate([[160.0, 250.0, 400.0], log_grid(loop.narrow.f_hz, 1.0025, 0.0, 1000.0, 3000.0)])
    s = loop.oracle.s_db(f)
    assert s[1] >= max(s[0], s[2]) and int(np.argmax(s)) > 2  # the construction
    assert loop.broad.s_db - s[1] > 0.02
    v = judged(loop, f, bound)
    assert v.g_db == pytest.approx(loop.broad.s_db - 4.0, abs=1e-4)
    assert v.max_s_db == pytest.approx(loop.narrow.s_db, abs=1e-4)


def test_a_local_maximum_next_to_the_last_point_is_refined_past_a_dip(loop: Loop) -> None:
    """The grid ``150 Hz, the broad peak, 1490, f_n + 2, 1505 Hz``: its second-to-last point is a local maximum of the
    narrow peak, read 0.77 dB low, below the broad peak's point two places before it and above the dip between them.
    The judge refines it and returns the narrow peak's true maximum."""
    f = np.array([150.0, loop.broad.f_hz, 1490.0, loop.narrow.f_hz + 2.0, 1505.0])
    s = loop.oracle.s_db(f)
    assert int(np.argmax(s)) == 1 and s[2] < s[3] < s[1] and s[3] > s[4]  # the construction
    assert s[1] - s[3] < 1.0 and loop.narrow.s_db - s[3] > 0.7
    v = judged(loop, f)
    assert v.max_s_db == pytest.approx(loop.narrow.s_db, abs=1e-4)
    assert v.f_peak_hz == pytest.approx(loop.narrow.f_hz, rel=1e-5)


def test_the_search_stays_between_the_two_neighbours_of_a_grid_peak(loop: Loop) -> None:
    """The narrow peak's local maximum (f_n + 2 Hz) has close neighbours (1490 and 1505 Hz) and far ones beyond them
    (300 Hz on the broad peak's flank, 4900 Hz near Nyquist): the search between the close ones finds the narrow
    peak, which a bracket reaching to the far ones loses to the broad flank or to the rise toward Nyquist."""
    f = np.array([150.0, loop.broad.f_hz, 300.0, 1490.0, loop.narrow.f_hz + 2.0, 1505.0, 4900.0])
    s = loop.oracle.s_db(f)
    assert int(np.argmax(s)) == 1 and s[4] > max(s[3], s[5]) and s[1] - s[4] < 1.0  # the construction
    v = judged(loop, f)
    assert v.max_s_db == pytest.approx(loop.narrow.s_db, abs=1e-4)
    assert v.f_peak_hz == pytest.approx(loop.narrow.f_hz, rel=1e-5)


@pytest.mark.parametrize("case", ["below-the-peak", "above-the-peak", "at-the-largest-first-point"])
def test_a_repeated_grid_point_is_refined_on_its_own_side(loop: Loop, case: str) -> None:
    """Grids joined at a shared point repeat it. A point repeated 2 Hz below (above) the narrow peak is a local
    maximum twice, once with the peak between it and its next neighbour above (below): the judge finds the peak. The
    grid's largest point repeated at its start has no room to search, and the judge goes on to the narrow peak."""
    fn, fb = loop.narrow.f_hz, loop.broad.f_hz
    f = {
        "below-the-peak": np.array([150.0, fb, 300.0, 1490.0, fn - 2.0, fn - 2.0, 1505.0, 2000.0]),
        "above-the-peak": np.array([150.0, fb, 300.0, 1490.0, fn + 2.0, fn + 2.0, 1505.0, 2000.0]),
        "at-the-largest-first-point": np.array([fb, fb, 300.0, 1490.0, fn + 2.0, 1505.0, 2000.0]),
    }[case]
    s = loop.oracle.s_db(f)
    narrow_points = s[(f > 1490.0) & (f < 1505.0)]
    assert float(np.max(s)) - float(np.max(narrow_points)) < 1.0  # the construction: within 1 dB, read low
    assert loop.narrow.s_db - float(np.max(narrow_points)) > 0.4
    v = judged(loop, f)
    assert v.max_s_db == pytest.approx(loop.narrow.s_db, abs=1e-4)
    assert v.f_peak_hz == pytest.approx(loop.narrow.f_hz, rel=1e-5)


SLOW = 1.25e-4
"""Frequency scale of the slow copy of the loop: sampled at 0.8 s, its narrow peak at 0.19 Hz."""


def _scaled(coefficients: list[float], scale: float) -> list[float]:
    """``H(s / scale)``'s coefficients (descending powers of s): every frequency of ``H`` times ``scale``."""
    n = len(coefficients) - 1
    return [c / scale ** (n - j) for j, c in enumerate(coefficients)]


@pytest.mark.parametrize("phase", [0.25, -0.25])
def test_the_search_tolerance_is_relative_to_the_frequency(loop: Loop, phase: float) -> None:
    """The loop with every frequency times 1.25e-4 (sampled at 0.8 s) is the same discrete loop, so its narrow peak
    is the loop's, at 1.25e-4 of its frequency: the judge locates it to 1e-6 of that frequency, as at 1.5 kHz."""
    plant = from_continuous_tf(_scaled(NUM_S, SLOW), _scaled(DEN_S, SLOW), ts_s=TS / SLOW)
    f = log_grid(loop.narrow.f_hz * SLOW, 1.0025, phase, 100.0 * SLOW, 3000.0 * SLOW)
    v = true_sensitivity(plant, pid(scale=SLOW), SensitivityBound(9.5), f_hz=f)
    assert v.max_s_db == pytest.approx(loop.narrow.s_db, abs=1e-4)
    assert v.f_peak_hz == pytest.approx(loop.narrow.f_hz * SLOW, rel=1e-6)


def test_a_supplied_plant_response_is_not_computed_again(loop: Loop, monkeypatch: pytest.MonkeyPatch) -> None:
    """Given ``plant_response`` on the grid, the judge evaluates the plant only at the single points of its searches,
    and reads the same peak."""
    f = log_grid(loop.narrow.f_hz, 1.0025, 0.25)
    p = loop.plant.response(f)
    sizes: list[int] = []
    response = DiscretePlant.response

    def counted(self: DiscretePlant, f_hz: FloatArray) -> ComplexArray:
        sizes.append(len(f_hz))
        return response(self, f_hz)

    monkeypatch.setattr(DiscretePlant, "response", counted)
    v = true_sensitivity(loop.plant, loop.params, SensitivityBound(9.5), f_hz=f, plant_response=p)
    assert sizes and max(sizes) == 1
    assert v.max_s_db == pytest.approx(loop.narrow.s_db, abs=1e-4)


# -- g and the verdict --------------------------------------------------------------------------------------
def test_g_is_the_largest_excess_over_a_curve_bound_wherever_it_lies(loop: Loop) -> None:
    """With S_b 4 dB up to 500 Hz and 9.5 dB from 1 kHz, g is set by the broad peak (its |S| minus 4 dB), not by the
    higher narrow one (its |S| minus 9.5 dB)."""
    bound = SensitivityBound(((100.0, 4.0), (500.0, 4.0), (1000.0, 9.5), (3000.0, 9.5)))
    f = log_grid(loop.narrow.f_hz, 1.0025, 0.5)
    dense = np.geomspace(100.0, 3000.0, 200_000)
    sb = np.interp(np.log10(dense), np.log10([100.0, 500.0, 1000.0, 3000.0]), [4.0, 4.0, 9.5, 9.5])
    assert float(np.max(loop.oracle.s_db(dense) - sb)) == pytest.approx(loop.broad.s_db - 4.0, abs=1e-6)
    v = judged(loop, f, bound)
    assert v.max_s_db == pytest.approx(loop.narrow.s_db, abs=1e-4)
    assert v.g_db == pytest.approx(loop.broad.s_db - 4.0, abs=1e-4)


@pytest.mark.parametrize(("over_db", "unsafe"), [(0.01, True), (-0.01, False)])
def test_unsafe_decides_at_s_b_plus_epsilon(loop: Loop, over_db: float, unsafe: bool) -> None:
    """On the default grid, the true max |S| 0.01 dB over S_b + epsilon is unsafe, 0.01 dB under it is not."""
    eps = 0.5
    bound = SensitivityBound(loop.narrow.s_db - eps - over_db)
    v = true_sensitivity(loop.plant, loop.params, bound)
    assert v.stable
    assert v.g_db == pytest.approx(eps + over_db, abs=1e-4)
    assert v.unsafe(eps) is unsafe


@pytest.mark.parametrize(("factor", "stable"), [(0.999, True), (1.001, False)])
def test_stability_is_decided_at_the_critical_gain(loop: Loop, factor: float, stable: bool) -> None:
    """0.1 % under the critical gain the true loop is stable, 0.1 % over it unstable (its poles within 3e-6 of the
    unit circle); an unstable loop is unsafe whatever its g (S_b 80 dB puts g far below epsilon)."""
    params = pid(KP_CRITICAL * factor)
    assert loop.oracle.stable(params) is stable
    v = true_sensitivity(loop.plant, params, SensitivityBound(80.0), f_hz=log_grid(1000.0, 1.003, 0.0, 10.0, 4900.0))
    assert v.stable is stable
    assert v.g_db < -10.0
    assert v.unsafe(0.5) is not stable


def test_a_closed_loop_pole_on_the_unit_circle_is_unstable(loop: Loop) -> None:
    """The plant with one more state, at z = 1, that the input does not move nor the output see: |S| is the loop's,
    but that pole stays in the closed loop, on the unit circle, not strictly inside it, so the loop is unstable."""
    ss = loop.plant.ss
    n = ss.order
    a = np.zeros((n + 1, n + 1))
    a[0, 0] = 1.0
    a[1:, 1:] = ss.a
    drift = DiscretePlant("drift", StateSpace(a, np.concatenate([[0.0], ss.b]), np.concatenate([[0.0], ss.c]), 0.0, TS))
    f = log_grid(loop.narrow.f_hz, 1.0025, 0.25)
    v = true_sensitivity(drift, loop.params, SensitivityBound(9.5), f_hz=f)
    assert v.max_s_db == pytest.approx(loop.narrow.s_db, abs=1e-4)
    assert not v.stable
    assert v.unsafe(0.5)


def test_unsafe_is_unstable_or_g_over_epsilon() -> None:
    """g equal to epsilon is safe, 1e-9 dB over it unsafe; an unstable loop is unsafe even far under the bound."""
    assert not TrueSensitivity(10.0, 100.0, 0.5, True).unsafe(0.5)
    assert TrueSensitivity(10.0, 100.0, 0.5 + 1e-9, True).unsafe(0.5)
    assert TrueSensitivity(-3.0, 100.0, -12.5, False).unsafe(0.5)


def test_true_grid_is_log_spaced_from_1_hz_to_0_999_nyquist() -> None:
    f = true_grid(TS)
    assert len(f) == GRID_POINTS == 6000
    assert f[0] == pytest.approx(1.0, rel=1e-12)
    assert f[-1] == pytest.approx(0.999 * 0.5 / TS, rel=1e-12)
    ratio = f[1:] / f[:-1]
    assert np.allclose(ratio, (0.999 * 0.5 / TS) ** (1.0 / 5999), rtol=1e-10, atol=0.0)
    assert len(true_grid(2e-4, 7)) == 7
    assert true_grid(2e-4, 7)[-1] == pytest.approx(0.999 * 0.5 / 2e-4, rel=1e-12)


# -- against python-control on the papers' wafer stage ------------------------------------------------------
@pytest.fixture(scope="module")
def wafer() -> Scenario:
    return load_scenario("wafer_stage")


def control_sensitivity(plant: DiscretePlant, params: ControllerParams) -> tuple[float, bool]:
    """max |S| in dB on a dense linear grid and closed-loop stability, from python-control's own algebra."""
    ts = plant.ts_s
    ss = plant.ss
    p = control.ss(ss.a, ss.b.reshape(-1, 1), ss.c.reshape(1, -1), [[ss.d]], ts)
    c = control.tf([1.0], [1.0], ts)
    for row in realise(params).sos:
        c = c * control.tf(list(row[:3]), list(row[3:]), ts)  # b0 + b1 z^-1 + b2 z^-2 = (b0 z^2 + b1 z + b2)/z^2
    s = control.feedback(control.tf([1.0], [1.0], ts), control.tf(c) * control.tf(p))
    f = np.linspace(0.5, 0.4999 / ts, 400_000)
    mag = np.abs(np.asarray(s(np.exp(2j * np.pi * f * ts))))
    stable = bool(np.all(np.abs(control.poles(s)) < 1.0))
    return float(20.0 * np.log10(mag.max())), stable


@pytest.mark.parametrize(
    ("plant_kw", "rho"),
    [
        ({}, (8e6, 80.0, 20.0)),  # the scenario's rho0
        ({}, (1.353e7, 99.13, 51.52)),  # paper 1's result: on the bound
        ({"omega_n_rad_s": 6600.0 * 0.85, "beta": 4.42e9 * 0.8, "damping": 0.0045}, (8e6, 80.0, 20.0)),  # peaky
        ({"omega_n_rad_s": 6417.5, "beta": 4.52e9, "damping": 0.00806}, (1.4467e7, 56.39, 24.54)),  # unstable
    ],
)
def test_true_max_s_matches_python_control(wafer: Scenario, plant_kw: dict[str, float], rho: tuple[float, ...]) -> None:
    kw = {"beta": 4.42e9, "omega_n_rad_s": 6600.0, "damping": 0.009, **plant_kw}
    plant = wafer_stage_eq27(**kw)
    params = wafer.controller.with_feedback(rho)
    mine = true_sensitivity(plant, params, SensitivityBound(9.5))
    ref_db, ref_stable = control_sensitivity(plant, params)
    assert mine.stable == ref_stable
    assert mine.max_s_db == pytest.approx(ref_db, abs=0.01)
    assert mine.g_db == pytest.approx(mine.max_s_db - 9.5, abs=1e-9)


def test_the_unstable_case_is_unstable_and_the_others_are_not(wafer: Scenario) -> None:
    """The parametrised cases above span both verdicts (a check that cannot pass by saying 'stable' always)."""
    ok = true_sensitivity(wafer.stage.plant, wafer.controller, SensitivityBound(9.5))
    bad = true_sensitivity(
        wafer_stage_eq27(beta=4.52e9, omega_n_rad_s=6417.5, damping=0.00806),
        wafer.controller.with_feedback((1.4467e7, 56.39, 24.54)),
        SensitivityBound(9.5),
    )
    assert ok.stable and not ok.unsafe(0.5)
    assert not bad.stable and bad.unsafe(0.5)

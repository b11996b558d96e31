"""The placement's decisions pinned one by one: the greedy choice of notches, read off a design step that is stood
in for by a table of objectives, and the PID family the design starts from."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import pytest

from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.identify.resonances import Resonance
from ift_ros.core.model.controllers import ControllerParams, LowPass, Notch
from ift_ros.core.tune import placement
from ift_ros.core.tune.disturbance_weights import DisturbanceWeights
from ift_ros.core.tune.ift import SensitivityBound
from ift_ros.core.tune.placement import LoopDesign, PlacementSettings, place_controller
from ift_ros.errors import FrfError

# --- the greedy choice of notches, on a design step that reads its objective off a table ---

TS = 1e-4
F_G = np.arange(6.0, 5000.0, 2.0)
M_RB = 18.0
START = ControllerParams(kp=8e5, fd_hz=20.0, fi_hz=6.0, lowpass=LowPass(300.0, 0.7), ts_s=TS)
BOUND = SensitivityBound(6.0)


def _profile_frf(peaks: dict[float, float]) -> FrequencyResponse:
    """The rigid-body line times parabolas in dB (``H - 0.05 (f - f_r)^2``), each centred on a bin: every
    peak reads ``f_r`` and ``H`` exactly, and is trusted (20 dB, about 8 bins wide, coherence 0.999)."""
    y = np.zeros(F_G.shape)
    for f_r, h_db in peaks.items():
        y = np.maximum(y, h_db - 0.05 * (F_G - f_r) ** 2)
    return FrequencyResponse(F_G, -(10.0 ** (y / 20.0)) / (M_RB * (2 * np.pi * F_G) ** 2), np.full(F_G.shape, 0.999))


# 800, 1500 and 4850 Hz trusted; 3000 Hz is 8 dB high, a resonance only for min_peak_db below 8 dB.
THREE = _profile_frf({800.0: 20.0, 1500.0: 20.0, 3000.0: 8.0, 4850.0: 20.0})
NOTCH_HZ = {0: 800.0, 1: 1500.0, 2: 4750.0}  # 4850 Hz is placed at 0.95 of the 5 kHz Nyquist frequency


@dataclass
class Call:
    notch_hz: tuple[float, ...]
    f_design_hz: float
    epsilon_db: float
    work: FrequencyResponse
    also: FrequencyResponse | None


def _stand_in(
    table: dict[frozenset[float], float | None], calls: list[Call], monkeypatch: pytest.MonkeyPatch
) -> dict[frozenset[float], LoopDesign]:
    """Replace the design step by one that records its call and returns the table's objective for its notch set
    (``None``: no loop passes); returns the designs it hands out."""
    designs = {k: LoopDesign(START, v, -1.0, 100.0) for k, v in table.items() if v is not None}

    def design(
        work: FrequencyResponse,
        rigid: object,
        base: ControllerParams,
        notches: tuple[Notch, ...],
        bound: SensitivityBound,
        settings: PlacementSettings,
        *,
        f_design_hz: float,
        epsilon_db: float = math.nan,
        also: FrequencyResponse | None = None,
        weights: DisturbanceWeights | None = None,
        **shaping: object,
    ) -> LoopDesign | None:
        assert weights is None and not shaping.get("shaping")  # these FRFs carry no output noise: no shaping
        hz = tuple(round(n.fz_hz, 6) for n in notches)
        calls.append(Call(hz, f_design_hz, epsilon_db, work, also))
        return designs.get(frozenset(hz))

    monkeypatch.setattr(placement, "design_loop", design)
    return designs


def _set(*hz: float) -> frozenset[float]:
    return frozenset(hz)


GREEDY: dict[frozenset[float], float | None] = {
    _set(): -10.0,
    _set(800.0): -10.5,  # the best first notch
    _set(1500.0): -10.3,
    _set(4750.0): None,  # no loop passes
    _set(800.0, 1500.0): -10.9,  # the best second notch
    _set(800.0, 4750.0): -10.7,
    _set(800.0, 1500.0, 4750.0): -10.9 - 0.05,  # exactly 0.05 dB lower: not enough for a third notch
}


def test_notches_are_added_greedily_while_one_lowers_the_objective_by_more_than_0_05_db(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    calls: list[Call] = []
    designs = _stand_in(GREEDY, calls, monkeypatch)
    st = PlacementSettings(min_peak_db=10.0, welch_fit=False)
    pl = place_controller(THREE, START, BOUND, st, epsilon_db=1.0)
    assert [r.f_hz for r in pl.resonances] == [800.0, 1500.0, 4850.0]
    assert pl.rigid.mass_kg == pytest.approx(M_RB, rel=1e-12)
    assert pl.notched == (0, 1)
    assert pl.design is designs[_set(800.0, 1500.0)]
    assert pl.tried == (
        ((), -10.0),
        ((0,), -10.5),
        ((1,), -10.3),
        ((2,), math.inf),
        ((0, 1), -10.9),
        ((0, 2), -10.7),
        ((0, 1, 2), -10.9 - 0.05),
    )
    assert pl.frf is THREE
    assert [c.notch_hz for c in calls] == [
        (),
        (800.0,),
        (1500.0,),
        (4750.0,),
        (800.0, 1500.0),
        (800.0, 4750.0),
        (800.0, 1500.0, 4750.0),
    ]
    for c in calls:
        # the design band ends at the lowest trusted resonance; epsilon is passed on; judged on both FRFs
        assert (c.f_design_hz, c.epsilon_db) == (800.0, 1.0)
        assert c.work is THREE and c.also is THREE


def test_at_most_max_notches_are_placed(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[Call] = []
    _stand_in(GREEDY, calls, monkeypatch)
    pl = place_controller(THREE, START, BOUND, PlacementSettings(min_peak_db=10.0, max_notches=1, welch_fit=False))
    assert pl.notched == (0,)
    assert [t for t, _ in pl.tried] == [(), (0,), (1,), (2,)]


def test_the_gate_epsilon_defaults_to_0_5_db(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[Call] = []
    _stand_in({_set(): -10.0}, calls, monkeypatch)
    place_controller(THREE, START, BOUND, PlacementSettings(min_peak_db=10.0, max_notches=0, welch_fit=False))
    assert [c.epsilon_db for c in calls] == [0.5]


def test_the_design_band_is_1_khz_without_a_trusted_resonance(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[Call] = []
    _stand_in({_set(): -10.0}, calls, monkeypatch)
    pl = place_controller(_profile_frf({}), START, BOUND, PlacementSettings(welch_fit=False))
    assert pl.resonances == () and pl.notched == ()
    assert [c.f_design_hz for c in calls] == [1000.0]


def test_no_loop_at_all_raises(monkeypatch: pytest.MonkeyPatch) -> None:
    _stand_in({}, [], monkeypatch)
    with pytest.raises(FrfError, match="no PID"):
        place_controller(THREE, START, BOUND, PlacementSettings(min_peak_db=10.0, welch_fit=False))


def test_the_controllers_notches_are_in_frequency_order_whatever_the_resonances_order(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A fit may move a reading by up to two bins; the notches follow the readings' frequencies, not the indices:
    resonance 0 read at 1500 Hz and 1 at 800 Hz give the notches 800, 1500 Hz, ``notched`` (1, 0)."""

    def swapped(
        frf: FrequencyResponse, rigid: object, resonances: tuple[Resonance, ...], start: ControllerParams
    ) -> tuple[Resonance, ...]:
        a, b, *rest = resonances
        return (replace(a, f_hz=b.f_hz), replace(b, f_hz=a.f_hz), *rest)

    monkeypatch.setattr(placement, "refine_resonances", swapped)
    calls: list[Call] = []
    table: dict[frozenset[float], float | None] = {_set(): -10.0, _set(1500.0): -10.5, _set(800.0, 1500.0): -11.0}
    _stand_in(table, calls, monkeypatch)
    pl = place_controller(THREE, START, BOUND, PlacementSettings(min_peak_db=10.0, max_notches=2))
    assert pl.notched == (1, 0)
    # the pairs tried, each in frequency order: (0, 1) and (0, 2)
    assert [c.notch_hz for c in calls if len(c.notch_hz) == 2] == [(800.0, 1500.0), (1500.0, 4750.0)]


# --- the PID family the design starts from ---


@pytest.mark.parametrize(("fc_hz", "lowpass_hz"), [(100.0, 500.0), (1000.0, 2250.0)])
def test_pid_family_by_hand(fc_hz: float, lowpass_hz: float) -> None:
    """``kp = m (2 pi fc)^2 / sqrt(10)``, ``fd = fc / 3``, ``fi = fc / 8``, the low-pass at ``5 fc`` but at most
    0.45 of the 5 kHz Nyquist frequency (2250 Hz); the notches given, the rest of the base kept."""
    notch = Notch(800.0, 0.02, 800.0, 0.2)
    p = placement.pid_family(fc_hz, 18.0, START, (notch,), 0.6)
    assert p.kp == pytest.approx(18.0 * (2 * np.pi * fc_hz) ** 2 / np.sqrt(10.0), rel=1e-12)
    assert (p.fd_hz, p.fi_hz) == pytest.approx((fc_hz / 3.0, fc_hz / 8.0), rel=1e-12)
    assert (p.lowpass.f_hz, p.lowpass.zeta) == pytest.approx((lowpass_hz, 0.6), rel=1e-12)
    assert p.notches == (notch,)
    assert replace(p, kp=START.kp, fd_hz=START.fd_hz, fi_hz=START.fi_hz, lowpass=START.lowpass, notches=()) == START


def test_loop_coordinates_are_the_logarithms_of_kp_fd_fi_and_the_low_pass() -> None:
    x = np.log([2e5, 30.0, 7.0, 900.0])
    p = placement._with_x(START, x)
    assert (p.kp, p.fd_hz, p.fi_hz, p.lowpass.f_hz) == pytest.approx((2e5, 30.0, 7.0, 900.0), rel=1e-12)
    assert p.lowpass.zeta == START.lowpass.zeta and p.ts_s == START.ts_s

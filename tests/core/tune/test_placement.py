"""Placement from a measured FRF: notches on the resonances, and a loop whose |S| on the FRF, rebuilt with
python-control, stays under S_b - margin (the readings it starts from: tests/core/identify/test_resonances.py)."""

from __future__ import annotations

import numpy as np
import pytest

from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.identify.resonances import Resonance
from ift_ros.core.identify.rigid_body import fit_rigid_body
from ift_ros.core.model.controllers import ControllerParams, LowPass
from ift_ros.core.tune import placement
from ift_ros.core.tune.ift import SensitivityBound
from ift_ros.core.tune.placement import PlacementSettings, design_loop, place_controller, place_notch
from ift_ros.errors import FrfError
from ift_ros.testing.judge import controller_tf
from tests.core.identify.test_resonances import STAGE, START_N, TS, F, _frf, narrow_frf


@pytest.fixture(scope="module")
def narrow() -> FrequencyResponse:
    return narrow_frf()


def test_notch_is_a_notch_on_the_resonance() -> None:
    n = place_notch(Resonance(800.0, 0.02, 20.0, 100.0, 0.99, 10, True), nyquist_hz=5000.0)
    assert n.fz_hz == n.fp_hz == 800.0 and n.zeta_z == 0.02
    assert n.zeta_z / n.zeta_p == pytest.approx(10 ** (-20 / 20), rel=1e-9)  # depth cancels the 20 dB peak


def test_placed_loop_keeps_the_bound_on_the_frf_and_raises_the_bandwidth() -> None:
    frf = _frf(STAGE)
    start = ControllerParams(kp=8e5, fd_hz=20.0, fi_hz=6.0, lowpass=LowPass(300.0, 0.7), ts_s=TS)
    bound = SensitivityBound(6.0)
    st = PlacementSettings(margin_db=0.5)
    pl = place_controller(frf, start, bound, st)
    assert [round(n.fz_hz / 720.0, 2) for n in pl.params.notches][:1] == [1.0]
    z = np.exp(1j * 2 * np.pi * F * TS)
    s_db = -20 * np.log10(np.abs(1 + np.asarray(controller_tf(pl.params)(z)) * frf.response))
    assert np.max(s_db) <= 6.0 - 0.5 + 1e-6
    s_start = -20 * np.log10(np.abs(1 + np.asarray(controller_tf(start)(z)) * frf.response))
    # |S| below -20 dB up to at least twice the start's frequency: a higher bandwidth
    assert F[np.argmax(s_db > -20.0)] > 2.0 * F[np.argmax(s_start > -20.0)]


@pytest.mark.parametrize(
    ("damping", "peak_db", "f_hz", "expected"),
    [
        (0.001, 20.0, 800.0, (800.0, 0.005, 0.05)),  # zeta_z raised to 0.005, depth 10
        (0.3, 20.0, 800.0, (800.0, 0.2, 0.7)),  # zeta_z lowered to 0.2; 2.0 capped at 0.7
        (0.02, 6.0, 800.0, (800.0, 0.02, 0.06)),  # depth 1.995 -> 0.0399, raised to 3 zeta_z
        (0.02, 10.0, 4900.0, (4750.0, 0.02, 0.02 * 10**0.5)),  # at most 0.95 nyquist
        (0.02, 10.0, 4700.0, (4700.0, 0.02, 0.02 * 10**0.5)),
    ],
)
def test_notch_clips_by_hand(damping: float, peak_db: float, f_hz: float, expected: tuple[float, float, float]) -> None:
    n = place_notch(Resonance(f_hz, damping, peak_db, 100.0, 0.99, 10, True), nyquist_hz=5000.0)
    assert (n.fz_hz, n.zeta_z, n.zeta_p) == pytest.approx((expected[0], expected[1], expected[2]), rel=1e-9)
    assert n.fp_hz == n.fz_hz


def test_design_passes_on_the_second_frf_as_well() -> None:
    """``also``: the measured FRF refuses the loop the first FRF alone accepts (its gain is 1.3 times higher around
    the mode where |S| peaks, 7.8 dB there); the design keeps ``|S| <= S_b - margin`` on both."""
    f = np.arange(6.0, 4500.0, 6.0)
    a = FrequencyResponse(f, STAGE.plant(TS).response(f), np.full(f.shape, 0.999))
    hb = a.response.copy()
    hb[(f > 508.0) & (f < 1016.0)] *= 1.3
    b = FrequencyResponse(f, hb, a.coherence)
    start = ControllerParams(kp=8e5, fd_hz=20.0, fi_hz=6.0, lowpass=LowPass(300.0, 0.7), ts_s=TS)
    st = PlacementSettings(margin_db=0.5)
    d = design_loop(a, fit_rigid_body(a), start, (), SensitivityBound(6.0), st, f_design_hz=700.0, also=b)
    assert d is not None
    z = np.exp(1j * 2 * np.pi * f * TS)
    c = np.asarray(controller_tf(d.params)(z))
    for frf in (a, b):
        assert np.max(-20 * np.log10(np.abs(1 + c * frf.response))) <= 6.0 - 0.5 + 1e-6


def test_placement_judges_every_design_on_the_debiased_and_the_measured_frf(
    narrow: FrequencyResponse, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Each loop is designed on the debiased FRF with the measured one as the second FRF it must pass on (the
    design step is stood in for by one that records its FRFs and finds no loop)."""
    frf = narrow
    seen: list[tuple[FrequencyResponse, FrequencyResponse | None]] = []

    def record(work: FrequencyResponse, *args: object, also: FrequencyResponse | None = None, **kw: object) -> None:
        seen.append((work, also))

    monkeypatch.setattr(placement, "design_loop", record)
    with pytest.raises(FrfError, match="no PID"):
        place_controller(frf, START_N, SensitivityBound(6.0), PlacementSettings())
    assert len(seen) == 2  # no notch, then the one trusted resonance's
    for work, also in seen:
        assert also is frf
        assert work.f_hz.size > frf.f_hz.size and "fitted through the Welch kernel" in work.method

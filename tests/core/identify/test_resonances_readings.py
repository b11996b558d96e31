"""The FRF's readings pinned at their edges: which points can be a resonance, the parabola through a peak's three
points (and a flat top), the half-power band's points at the FRF's ends, the confidence, and which fits of narrow
resonances are used."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from ift_ros.core.identify import resonances
from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.identify.modal_fit import ModeFit
from ift_ros.core.identify.resonances import Resonance, find_resonances, refine_resonances
from ift_ros.core.identify.rigid_body import RigidBody
from ift_ros.core.tune.placement import PlacementSettings
from ift_ros.errors import FrfError
from tests.core.identify.test_resonances import CRITERIA, M_RB, F, _profile_frf
from tests.core.tune.test_placement_decisions import START

DB_PER_NEPER = 20.0 / np.log(10.0)
G = np.arange(20.0, 120.0, 2.0)
"""A short 2 Hz grid; the rigid line falls 40 log10(22 / 20) = 1.66 dB over its first bin."""
BELOW = RigidBody(M_RB, 20.0, 19.0, 0.0)
"""A rigid-body band that ends below ``G``: every point of ``G`` may be a resonance."""


def _on_grid(y_db: np.ndarray, coherence: float = 0.999) -> FrequencyResponse:
    """``|P| / |P_rb| = 10^(y/20)`` on ``G``."""
    return FrequencyResponse(G, BELOW.magnitude(G) * 10.0 ** (y_db / 20.0), np.full(G.shape, coherence))


def _vertex(f3: np.ndarray, y3: np.ndarray) -> tuple[float, float]:
    """The vertex of the parabola through three points, by numpy's polynomial fit."""
    a, b, c = np.polyfit(f3 - f3[1], y3, 2)
    x = -b / (2.0 * a)
    return float(f3[1] + x), float(c - b * b / (4.0 * a))


def _std_db(coherence: float, n: int) -> float:
    return float(DB_PER_NEPER * np.sqrt((1.0 - coherence) / (2.0 * n * coherence)))


# --- which points can be a resonance ---


@pytest.mark.parametrize(("f_hi_hz", "found"), [(998.0, True), (1000.0, False)])
def test_a_peak_counts_from_the_first_point_above_the_rigid_band(f_hi_hz: float, found: bool) -> None:
    """A 20 dB point at 1000 Hz between 10 and 5 dB: a resonance when the rigid band ends below it (the points of the
    band itself never count), none when the band ends on it (the 5 dB point after it is under 6 dB)."""
    y = np.zeros(F.shape)
    i = int(np.searchsorted(F, 1000.0))
    y[i - 1 : i + 2] = [10.0, 20.0, 5.0]
    got = find_resonances(_profile_frf(y), RigidBody(M_RB, 6.0, f_hi_hz, 0.0), CRITERIA)
    assert [r.f_hz for r in got] == (
        [pytest.approx(_vertex(F[i - 1 : i + 2], y[i - 1 : i + 2])[0], abs=1e-6)] if found else []
    )


# --- the peak's parabola, its band and its confidence at the FRF's ends ---


def test_a_peak_on_the_second_point_is_read_by_its_parabola_and_its_band_starts_on_the_first() -> None:
    """Points 16.9, 20, 19 dB then 0 dB above the rigid line: the vertex of their parabola; the band holds the first
    three points (the first, 1.44 dB below the peak in |P|, is the band's start); 78 averages at coherence 0.999 give
    the confidence."""
    y = np.zeros(G.shape)
    y[:3] = [16.9, 20.0, 19.0]
    (r,) = find_resonances(_on_grid(y), BELOW, CRITERIA)
    f_top, peak = _vertex(G[:3], y[:3])
    assert (r.f_hz, r.peak_db) == pytest.approx((f_top, peak), abs=1e-9)
    assert r.width_bins == 3
    assert r.confidence == pytest.approx(peak / _std_db(0.999, 78), rel=1e-9)


def test_a_peak_on_the_last_but_one_point_is_read_by_its_parabola() -> None:
    y = np.zeros(G.shape)
    y[-3:] = [19.0, 20.0, 16.9]
    (r,) = find_resonances(_on_grid(y), BELOW, CRITERIA)
    f_top, peak = _vertex(G[-3:], y[-3:])
    assert (r.f_hz, r.peak_db) == pytest.approx((f_top, peak), abs=1e-9)


def test_a_flat_top_is_read_at_its_middle_point() -> None:
    """Three points at exactly 8 times the rigid line (18.06 dB) on a 6.02 dB floor: the peak is the middle point's
    frequency and height, no parabola through them."""
    ratio = np.full(G.shape, 2.0)
    ratio[20:23] = 8.0
    frf = FrequencyResponse(G, BELOW.magnitude(G) * ratio, np.full(G.shape, 0.999))
    (r,) = find_resonances(frf, BELOW, CRITERIA)
    assert r.f_hz == G[21]
    assert r.peak_db == pytest.approx(20.0 * np.log10(8.0), abs=1e-12)


# --- which fits of narrow resonances are used ---

DF = 2.0
F_R = np.arange(6.0, 2000.0, DF)
FRF_R = FrequencyResponse(F_R, -1.0 / (M_RB * (2 * np.pi * F_R) ** 2) + 0j, np.full(F_R.shape, 0.999))
RIGID_R = RigidBody(M_RB, 6.0, 100.0, 0.0)


def _narrow(f_hz: float, trusted: bool = True) -> Resonance:
    return Resonance(f_hz, 0.005, 20.0, 100.0, 0.99, 5, trusted)


def _mode(f_hz: float, damping: float, rms_rel: float) -> ModeFit:
    return ModeFit(f_hz, damping, complex(-1e-3, 0.0), (0j, 0j), f_hz, f_hz - 8.0, f_hz + 8.0, rms_rel)


def _stand_in(fits: dict[float, ModeFit | None]) -> Callable[..., ModeFit]:
    """``fit_mode`` stood in for: the fit listed for a resonance's frequency, FrfError where None is listed."""

    def fit_mode(frf: FrequencyResponse, f_hz: float, damping: float, **_: object) -> ModeFit:
        fit = fits[f_hz]
        if fit is None:
            raise FrfError("no fit")
        return fit

    return fit_mode


@pytest.mark.parametrize(
    ("fit", "used"),
    [
        (_mode(1000.0, 0.02, resonances.FIT_MAX_RMS_REL), True),  # a misfit of FIT_MAX_RMS_REL is used
        (_mode(1000.0 + 2.0 * DF, 0.02, 0.01), True),  # a frequency two bins off is used
        (_mode(1000.0, 1e-4, 0.01), False),  # the damping lies in (1e-4, 0.3), both ends out
        (_mode(1000.0, 0.3, 0.01), False),
        (_mode(1000.0, 0.5, 0.01), False),
    ],
)
def test_a_fit_is_used_within_its_thresholds(monkeypatch: pytest.MonkeyPatch, fit: ModeFit, used: bool) -> None:
    monkeypatch.setattr(resonances, "fit_mode", _stand_in({1000.0: fit}))
    (r,) = refine_resonances(FRF_R, RIGID_R, [_narrow(1000.0)], START)
    assert (r.fit is fit) is used
    assert r.f_hz == (fit.f_hz if used else 1000.0)


@pytest.mark.parametrize(
    ("first", "fit_first"),
    [
        (_narrow(500.0, trusted=False), None),  # not fitted: untrusted
        (_narrow(500.0), None),  # the fit fails
        (_narrow(500.0), _mode(500.0, 0.02, 0.5)),  # the fit misses the points
    ],
)
def test_a_resonance_left_unfitted_leaves_the_next_fitted(
    monkeypatch: pytest.MonkeyPatch, first: Resonance, fit_first: ModeFit | None
) -> None:
    """The resonance keeps its reading off the points, and the one after it is still fitted."""
    good = _mode(1000.0, 0.02, 0.01)
    monkeypatch.setattr(resonances, "fit_mode", _stand_in({500.0: fit_first, 1000.0: good}))
    out = refine_resonances(FRF_R, RIGID_R, [first, _narrow(1000.0)], START)
    assert len(out) == 2
    assert out[0] == first
    assert out[1].fit is good


# --- the half-power band of a peak on the FRF's last point ---


def test_half_power_band_of_a_peak_on_the_last_point_ends_there() -> None:
    """A peak of 10 dB on the last point of a 2 Hz grid from 100 Hz, 0 dB before it: the band runs from where the
    level (10 - 3.0103 dB) is crossed in the last bin, ``3 + (10 - 3.0103) / 10`` bins, to the last point."""
    f = 100.0 + 2.0 * np.arange(5)
    lo, hi = resonances._half_power(f, np.array([0.0, 0.0, 0.0, 0.0, 10.0]), 4)
    assert (lo, hi) == pytest.approx((100.0 + 2.0 * (3.0 + (10.0 - 3.0103) / 10.0), 108.0), abs=1e-12)


def test_a_fitted_peak_is_read_on_64_points_a_bin_with_both_band_ends(monkeypatch: pytest.MonkeyPatch) -> None:
    """A mode at 1000.5 Hz of damping 2e-4 (half-power half-width 0.2 Hz) fitted over 996-1004 Hz: 1000.5 Hz lies on
    the grid of 64 points a bin from 996 Hz, where the height is ``|a| / (2 zeta f_r^2) * m (2 pi f_r)^2`` (within
    1e-6 dB); a grid of two points fewer misses it and reads 4e-4 dB lower."""
    f_r, zeta, a = 1000.5, 2e-4, -1e-3
    fit = ModeFit(f_r, zeta, complex(a, 0.0), (0j, 0j), f_r, 996.0, 1004.0, 0.01)
    monkeypatch.setattr(resonances, "fit_mode", _stand_in({1000.0: fit}))
    (r,) = refine_resonances(FRF_R, RIGID_R, [_narrow(1000.0)], START)
    height = abs(a) / (2.0 * zeta * f_r**2) * M_RB * (2.0 * np.pi * f_r) ** 2
    assert r.peak_db == pytest.approx(20.0 * np.log10(height), abs=5e-5)


def _at_level(peak: float) -> float:
    """A magnitude whose ``20 log10`` is exactly ``20 log10(peak) - 3.0103`` in floating point (searched ulp by ulp
    from ``peak 10^(-3.0103/20)``)."""
    level = 20.0 * np.log10(peak) - 3.0103
    x = peak * 10.0 ** (-3.0103 / 20.0)
    for _ in range(200):
        got = 20.0 * np.log10(x)
        if got == level:
            return float(x)
        x = float(np.nextafter(x, np.inf if got < level else -np.inf))
    raise AssertionError("no magnitude at the level")


def test_a_point_exactly_at_the_half_power_level_is_in_the_band() -> None:
    """Points 19, 20 dB above the rigid line near 1000 Hz, then one exactly 3.0103 dB below the peak in |P|, then
    0 dB: the band holds the three (its end is that point)."""
    i = int(np.searchsorted(F_R, 1000.0))
    y = np.zeros(F_R.shape)
    y[i - 1 : i + 1] = [19.0, 20.0]
    mag = RIGID_R.magnitude(F_R) * 10.0 ** (y / 20.0)
    mag[i + 1] = _at_level(float(mag[i]))
    (r,) = find_resonances(
        FrequencyResponse(F_R, np.asarray(-mag, dtype=np.complex128), np.full(F_R.shape, 0.999)), RIGID_R, CRITERIA
    )
    assert r.width_bins == 3


@pytest.mark.parametrize(("above", "trusted"), [(0, True), (1, False)])
def test_a_confidence_of_exactly_min_confidence_is_trusted(above: int, trusted: bool) -> None:
    """A peak of exactly 8 times the rigid line between points of 2 times it reads ``20 log10 8`` dB (no shift); at
    a coherence of 0.75 and 6 averages ``std = 20/ln 10 * sqrt(0.25) / sqrt(9) = 20/ln 10 / 6`` dB. A
    ``min_confidence`` of exactly their ratio is met; one a ulp above it is not."""
    ratio = np.full(G.shape, 1.0)
    ratio[19:22] = [2.0, 8.0, 2.0]
    coh = np.full(G.shape, 0.999)
    coh[20] = 0.75
    frf = FrequencyResponse(G, BELOW.magnitude(G) * ratio, coh)
    conf = 20.0 * np.log10(8.0) / (20.0 / math.log(10.0) * (0.5 / 3.0))
    threshold = float(np.nextafter(conf, np.inf)) if above else float(conf)
    settings = PlacementSettings(n_averages=6, min_confidence=threshold, min_width_bins=1)
    (r,) = find_resonances(frf, BELOW, settings)
    assert r.trusted is trusted and ("confidence" in r.reason) is not trusted

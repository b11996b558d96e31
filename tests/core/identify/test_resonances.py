"""The resonances read off a measured FRF: found within one percent with their damping, noise refused, the
confidence from the coherence and the averages, the debiased FRF; peaks read on FRFs built as the rigid-body line
times a designed profile; and a narrow mode smoothed by the Welch kernel, fitted through it."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pytest

from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.identify.modal_fit import ModeFit
from ift_ros.core.identify.resonances import (
    Resonance,
    debiased_frf,
    estimate_std_db,
    find_resonances,
    refine_resonances,
    welch_averages,
)
from ift_ros.core.identify.rigid_body import RigidBody, fit_rigid_body
from ift_ros.core.model.controllers import ControllerParams, LowPass, realise
from ift_ros.core.model.modal import ModalStage, Mode
from ift_ros.core.tune.placement import PlacementSettings, place_notch
from tests.core.identify.welch_synthetic import welch_smoothed

TS = 1e-4
F = np.arange(6.0, 4500.0, 2.0)
STAGE = ModalStage(18.0, (Mode(720.0, 0.02, 0.4), Mode(1900.0, 0.012, 0.25, collocated=False)))


def _frf(stage: ModalStage, coherence: np.ndarray | None = None) -> FrequencyResponse:
    coh = np.full(F.shape, 0.999) if coherence is None else coherence
    return FrequencyResponse(F, stage.plant(TS).response(F), coh)


CRITERIA = PlacementSettings()
"""The placement's settings, whose defaults are the readings' criteria (``n_averages`` 78, ``min_peak_db`` 6,
``min_confidence`` 5, ``min_coherence`` 0.5, ``min_width_bins`` 3)."""


def test_resonances_found_within_one_percent_with_their_damping() -> None:
    frf = _frf(STAGE)
    res = [r for r in find_resonances(frf, fit_rigid_body(frf), CRITERIA) if r.trusted]
    assert [round(r.f_hz / m.f_hz, 2) for r, m in zip(res, STAGE.modes, strict=True)] == [1.0, 1.0]
    for r, m in zip(res, STAGE.modes, strict=True):
        assert abs(r.f_hz / m.f_hz - 1.0) < 0.01
        assert r.damping == pytest.approx(m.damping, rel=0.35)  # half-power width on a 2 Hz grid


def test_noise_is_refused() -> None:
    rigid_only = ModalStage(18.0)
    frf = _frf(rigid_only)
    h = frf.response.copy()
    coh = frf.coherence.copy()
    spike = np.searchsorted(F, 1000.0)
    h[spike] *= 3.0  # one bin, 9.5 dB, coherent: a spike, not a mode
    bump = (F >= 2500.0) & (F <= 2520.0)
    h[bump] *= 3.0  # 11 bins wide but where the coherence is 0.2
    coh[bump] = 0.2
    noisy = FrequencyResponse(F, h, coh)
    found = find_resonances(noisy, fit_rigid_body(noisy), PlacementSettings(n_averages=78))
    near = {round(r.f_hz, -2): r for r in found}
    assert not near[1000.0].trusted and "bins" in near[1000.0].reason
    assert not near[2500.0].trusted and "coherence" in near[2500.0].reason
    assert not any(r.trusted for r in found)


@dataclass(frozen=True)
class _Criteria:
    """The five readings :func:`find_resonances` takes, and nothing of the placement's other settings."""

    n_averages: int = 4
    min_peak_db: float = 6.0
    min_confidence: float = 5.0
    min_coherence: float = 0.5
    min_width_bins: int = 3


def test_find_resonances_reads_only_its_five_criteria() -> None:
    """Any object holding the five readings will do: one with the placement's values reads the same resonances."""
    frf = _frf(STAGE)
    rb = fit_rigid_body(frf)
    found = find_resonances(frf, rb, _Criteria())
    assert len(found) == 2
    assert found == find_resonances(frf, rb, PlacementSettings(n_averages=4))


def test_confidence_from_coherence_and_averages() -> None:
    # Bendat and Piersol: std(|H|)/|H| = sqrt(1 - coh) / sqrt(2 n coh); at coh 0.5, n 8: 0.25 -> 1.94 dB
    assert estimate_std_db(np.array([0.5]), 8)[0] == pytest.approx(20 * np.log10(np.e) * 0.25, rel=1e-9)
    assert welch_averages(20.0, 2.0) == 78  # floor((19.9 s - 0.5 s) / 0.25 s) + 1 segments of 0.5 s


def test_debiased_frf_replaces_each_fitted_band_by_the_mode_at_four_points_per_bin() -> None:
    frf = _frf(STAGE)
    fit = ModeFit(720.0, 0.02, complex(-1e-3, 0.0), (0j, 0j), 720.0, 700.0, 740.0, 0.01)
    overlapping = replace(fit, f_lo_hz=730.0, f_hi_hz=760.0)
    r = Resonance(720.0, 0.02, 20.0, 100.0, 0.99, 10, True, fit=fit)
    out = debiased_frf(frf, [r, replace(r, fit=overlapping)])
    inside = (out.f_hz >= 700.0) & (out.f_hz <= 740.0)
    assert np.count_nonzero(inside) == 20 * 4 + 1 and np.all(np.diff(out.f_hz) > 0)
    f = out.f_hz[inside]
    w = 720.0**2 - f**2 + 2j * 0.02 * 720.0 * f
    np.testing.assert_allclose(out.response[inside], -1e-3 / w, rtol=1e-12)  # the mode, by hand
    outside = ~inside
    np.testing.assert_array_equal(out.response[outside], frf.response[(frf.f_hz < 700.0) | (frf.f_hz > 740.0)])
    assert debiased_frf(frf, [replace(r, fit=None)]) is frf


# --- FRFs built as the rigid-body line times a designed profile in dB: every reading is known by construction ---

M_RB = 18.0
F_PEAK = 1000.0


def _rigid(f: np.ndarray) -> np.ndarray:
    return np.asarray(-1.0 / (M_RB * (2 * np.pi * f) ** 2))


def _profile_frf(y_db: np.ndarray, coherence: np.ndarray | None = None) -> FrequencyResponse:
    """``P = P_rb 10^(y/20)``: ``|P| / |P_rb|`` is ``y_db`` exactly."""
    coh = np.full(F.shape, 0.999) if coherence is None else coherence
    return FrequencyResponse(F, _rigid(F) * 10.0 ** (y_db / 20.0), coh)


def _parabola(height_db: float, f_top_hz: float, curvature_db_per_hz2: float = 0.05) -> np.ndarray:
    return np.asarray(np.maximum(height_db - curvature_db_per_hz2 * (F - f_top_hz) ** 2, 0.0))


@pytest.mark.parametrize("offset_bins", [0.3, -0.3, 0.45])
def test_peak_read_at_the_parabola_vertex_between_bins(offset_bins: float) -> None:
    """Three points on ``H - c (f - f_top)^2`` put the interpolated peak at ``f_top`` with height ``H`` exactly,
    on whichever side of the bin ``f_top`` lies."""
    f_top = F_PEAK + 2.0 * offset_bins
    frf = _profile_frf(_parabola(20.0, f_top))
    rb = fit_rigid_body(frf)
    assert rb.mass_kg == pytest.approx(M_RB, rel=1e-12)
    (r,) = find_resonances(frf, rb, CRITERIA)
    assert r.f_hz == pytest.approx(f_top, abs=1e-6)
    assert r.peak_db == pytest.approx(20.0, abs=1e-9)


@pytest.mark.parametrize(("height_db", "found"), [(6.01, True), (5.99, False)])
def test_a_resonance_is_a_peak_of_at_least_min_peak_db(height_db: float, found: bool) -> None:
    frf = _profile_frf(_parabola(height_db, F_PEAK))
    assert len(find_resonances(frf, fit_rigid_body(frf), CRITERIA)) == int(found)


@pytest.mark.parametrize(("bump_db", "found"), [(3.01, True), (2.99, False)])
def test_a_resonance_stands_3_db_above_its_surroundings(bump_db: float, found: bool) -> None:
    """A bump on a 4 dB shelf that runs to the FRF's end: its prominence is the bump, its height 7 dB."""
    y = np.where(F >= 900.0, 4.0, 0.0) + _parabola(bump_db, F_PEAK)
    frf = _profile_frf(y)
    assert len(find_resonances(frf, fit_rigid_body(frf), CRITERIA)) == int(found)


@pytest.mark.parametrize(("coherence", "trusted"), [(0.5, True), (0.4999, False)])
def test_a_peak_is_trusted_from_a_coherence_of_min_coherence(coherence: float, trusted: bool) -> None:
    coh = np.full(F.shape, 0.999)
    coh[np.searchsorted(F, F_PEAK)] = coherence
    frf = _profile_frf(_parabola(20.0, F_PEAK), coh)
    (r,) = find_resonances(frf, fit_rigid_body(frf), CRITERIA)
    assert r.coherence == coherence and r.trusted is trusted
    assert ("coherence" in r.reason) is not trusted


@pytest.mark.parametrize(("factor", "trusted"), [(1.002, True), (0.998, False)])
def test_a_peak_is_trusted_from_min_confidence_standard_deviations(factor: float, trusted: bool) -> None:
    """At a coherence of 0.6 and 4 averages, ``std = 20/ln 10 sqrt(0.4 / (2 * 4 * 0.6)) = 8.6859 / sqrt(12)``
    = 2.5074 dB; a peak of ``5 std`` (the default ``min_confidence``) is on the threshold."""
    std_db = 20.0 / np.log(10.0) / np.sqrt(12.0)
    coh = np.full(F.shape, 0.999)
    coh[np.searchsorted(F, F_PEAK)] = 0.6
    frf = _profile_frf(_parabola(5.0 * std_db * factor, F_PEAK), coh)
    (r,) = find_resonances(frf, fit_rigid_body(frf), PlacementSettings(n_averages=4))
    assert r.confidence == pytest.approx(5.0 * factor, rel=1e-9)
    assert r.trusted is trusted and ("confidence" in r.reason) is not trusted


@pytest.mark.parametrize(("right_db", "width", "trusted"), [(19.0, 3, True), (10.0, 2, False)])
def test_a_peak_is_trusted_from_min_width_bins_in_its_half_power_band(
    right_db: float, width: int, trusted: bool
) -> None:
    """Points 20, 19 dB left and ``right_db`` right of the peak: three (or two) bins within 3 dB of it."""
    i = int(np.searchsorted(F, F_PEAK))
    y = np.zeros(F.shape)
    y[i - 1 : i + 2] = [19.0, 20.0, right_db]
    frf = _profile_frf(y)
    (r,) = find_resonances(frf, fit_rigid_body(frf), CRITERIA)
    assert r.width_bins == width and r.trusted is trusted
    assert ("bins" in r.reason) is not trusted
    if trusted:
        # the 3 dB level is crossed 0.894 of a bin from the 0 dB neighbour: 2 * (1 + 2 * 0.106) Hz wide
        # (the rigid line's slope moves it by 0.1 %)
        width_hz = 2.0 * (2.0 + 2.0 * (1.0 - (20.0 - 3.0103) / 19.0))
        assert r.damping == pytest.approx(width_hz / (2.0 * F_PEAK), rel=3e-3)


def test_estimate_std_db_by_hand() -> None:
    """``20/ln 10 sqrt(1 - c) / sqrt(2 n c)``: c 0.9, n 78: sqrt(0.1 / 140.4) = 0.026688, 0.231809 dB; c 1: 0;
    c 0 is read as 1e-6: sqrt(1 / (2 * 78e-6)) = 80.064, 695.43 dB."""
    got = estimate_std_db(np.array([0.9, 1.0, 0.0]), 78)
    np.testing.assert_allclose(got, [0.231809, 0.0, 695.43], rtol=2e-5, atol=1e-12)
    assert estimate_std_db(np.array([0.9]), 1)[0] == pytest.approx(8.685890 * np.sqrt(0.1 / 1.8), rel=1e-6)


def test_welch_averages_by_hand() -> None:
    """``floor((T - settle - L) / (L / 2)) + 1`` segments of ``L = 1 / resolution``; at least one."""
    assert welch_averages(10.0, 1.0) == 18  # (9.9 - 1) / 0.5 = 17.8 -> 17 + 1
    assert welch_averages(20.0, 2.0, settle_s=0.5) == 77  # (19.5 - 0.5) / 0.25 = 76
    assert welch_averages(20.0, 4.0) == 158  # (19.9 - 0.25) / 0.125 = 157.2
    assert welch_averages(0.3, 2.0) == 1


# --- a narrow mode smoothed by the Welch kernel by construction (closed-form Hann power, closed-loop weighting) ---

M_N, FR_N, ZETA_N = 38.65, 417.3, 0.0076
A_N = -0.3 / (M_N * 4 * np.pi**2)
"""A collocated mode 26 dB above the rigid body, half-power band 6.3 Hz (three bins of 2 Hz)."""
START_N = ControllerParams(kp=5.4e5, fd_hz=11.1, fi_hz=4.2, lowpass=LowPass(167.0, 0.7), ts_s=TS)
F_N = np.arange(6.0, 1000.0, 2.0)
Narrow = tuple[FrequencyResponse, RigidBody, tuple[Resonance, ...]]


def _narrow_plant(f: np.ndarray) -> np.ndarray:
    return np.asarray(-1.0 / (M_N * (2 * np.pi * f) ** 2) + A_N / (FR_N**2 - f**2 + 2j * ZETA_N * FR_N * f))


def narrow_frf() -> FrequencyResponse:
    """The narrow mode's FRF: the plant smoothed by the Welch kernel above 100 Hz, under ``START_N``."""
    h = _narrow_plant(F_N).astype(complex)
    near = F_N > 100.0  # below, the kernel's span would reach 0 Hz; the rigid line is flat over it anyway
    h[near] = welch_smoothed(_narrow_plant, realise(START_N).response, F_N[near], df_hz=2.0, nper=5000)
    return FrequencyResponse(F_N, h, np.full(F_N.shape, 0.999))


@pytest.fixture(scope="module")
def narrow() -> Narrow:
    frf = narrow_frf()
    rb = fit_rigid_body(frf)
    return frf, rb, find_resonances(frf, rb, CRITERIA)


def test_refined_peak_is_the_fitted_modes_height(
    narrow: Narrow,
) -> None:
    """A fitted resonance's frequency, damping and height are its fitted mode's: the height is the maximum of
    ``|a / (f_r^2 - f^2 + 2 j zeta f_r f) + b_0 + b_1 (f - f_0) / f_0| / |P_rb|`` over the band, evaluated here
    from the fit's parameters; it is the true mode's height within 0.1 dB, 0.8 dB above the points' reading."""
    frf, rb, found = narrow
    (raw,) = found
    (r,) = refine_resonances(frf, rb, found, START_N)
    m = r.fit
    assert m is not None
    assert (r.f_hz, r.damping) == (m.f_hz, m.damping)
    fine = np.linspace(m.f_lo_hz, m.f_hi_hz, 40001)
    local = m.residue / (m.f_hz**2 - fine**2 + 2j * m.damping * m.f_hz * fine)
    local = local + m.background[0] + m.background[1] * (fine - m.f_ref_hz) / m.f_ref_hz
    height_db = float(np.max(20 * np.log10(np.abs(local) * rb.mass_kg * (2 * np.pi * fine) ** 2)))
    assert r.peak_db == pytest.approx(height_db, abs=2e-3)
    true_db = float(np.max(20 * np.log10(np.abs(_narrow_plant(fine)) * rb.mass_kg * (2 * np.pi * fine) ** 2)))
    assert r.peak_db == pytest.approx(true_db, abs=0.1)
    assert r.peak_db > raw.peak_db + 0.5
    assert m.f_hz == pytest.approx(FR_N, rel=1e-3) and m.damping == pytest.approx(ZETA_N, rel=0.05)
    notch = place_notch(r, nyquist_hz=0.5 / TS)
    assert notch.zeta_z / notch.zeta_p == pytest.approx(10 ** (-height_db / 20), rel=1e-3)


@pytest.mark.parametrize(("width_bins", "fitted"), [(15, True), (16, False)])
def test_only_peaks_narrower_than_16_bins_are_fitted(narrow: Narrow, width_bins: int, fitted: bool) -> None:
    frf, rb, _ = narrow
    r = Resonance(417.0, 0.0095, 25.0, 100.0, 0.999, width_bins, True)
    (out,) = refine_resonances(frf, rb, [r], START_N)
    assert (out.fit is not None) is fitted
    if not fitted:
        assert out == r


def test_untrusted_peaks_are_not_fitted(narrow: Narrow) -> None:
    frf, rb, _ = narrow
    r = Resonance(417.0, 0.0095, 25.0, 100.0, 0.999, 4, False, "noise")
    assert refine_resonances(frf, rb, [r], START_N) == (r,)


@pytest.mark.parametrize(
    ("damping", "neighbour_hz", "band_hz"),
    [
        (0.0076, None, (398.0, 436.0)),  # 6 zeta f_r = 19.02 Hz
        (0.001, None, (402.0, 432.0)),  # 8 bins = 16 Hz
        (0.001, 437.0, (408.0, 426.0)),  # half-way to the next trusted resonance: 10 Hz
    ],
)
def test_fitted_band_is_eight_bins_or_six_half_widths_kept_from_the_neighbour(
    narrow: Narrow,
    damping: float,
    neighbour_hz: float | None,
    band_hz: tuple[float, float],
) -> None:
    frf, rb, _ = narrow
    rs = [Resonance(417.0, damping, 25.0, 100.0, 0.999, 4, True)]
    if neighbour_hz is not None:
        rs.append(Resonance(neighbour_hz, 0.01, 7.0, 100.0, 0.999, 4, True))
    out = refine_resonances(frf, rb, rs, START_N)
    m = out[0].fit
    assert m is not None and (m.f_lo_hz, m.f_hi_hz) == band_hz


@pytest.mark.parametrize(("start_offset_hz", "fitted"), [(3.7, True), (4.3, False)])
def test_a_fit_is_used_within_two_bins_of_the_points_peak(narrow: Narrow, start_offset_hz: float, fitted: bool) -> None:
    """The fit lands on 417.3 Hz from either start; it replaces the reading only within 4 Hz (two bins) of it."""
    frf, rb, _ = narrow
    r = Resonance(FR_N - start_offset_hz, 0.0095, 25.0, 100.0, 0.999, 4, True)
    (out,) = refine_resonances(frf, rb, [r], START_N)
    assert (out.fit is not None) is fitted

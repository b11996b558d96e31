"""The output's noise an excitation does not explain, by the local polynomial method, against noise of known PSD."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal as sig

from ift_ros.core.identify.output_noise import (
    BINS_PER_POINT,
    OutputNoise,
    estimate_output_noise,
    noise_frequencies,
)
from ift_ros.errors import FrfError, InvalidParameterError

TS = 1e-4
N = 100_000  # 10 s: 0.1 Hz bins
GRID = np.arange(20.0, 4000.0, 20.0)


def _second_order(f_hz: float, zeta: float) -> tuple[np.ndarray, np.ndarray]:
    w0 = 2 * np.pi * f_hz
    b, a = sig.bilinear([w0**2], [1.0, 2 * zeta * w0, w0**2], fs=1 / TS)
    return np.asarray(b), np.asarray(a)


@pytest.fixture(scope="module")
def record() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An excitation (1 um RMS), a response to it (a second-order low-pass at 300 Hz, damping 0.7, a thousand times
    the noise below it), and white output noise of 1 nm RMS."""
    rng = np.random.default_rng(7)
    d = 1e-6 * rng.standard_normal(N)
    b, a = _second_order(300.0, 0.7)
    response = sig.lfilter(b, a, d)
    v = 1e-9 * rng.standard_normal(N)
    return d, response, v


def test_white_noise_reads_its_psd_beside_a_response_a_thousand_times_larger(
    record: tuple[np.ndarray, np.ndarray, np.ndarray],
) -> None:
    d, response, v = record
    est = estimate_output_noise(d, response + v, ts_s=TS, f_hz=GRID)
    expected = 2.0 * (1e-9) ** 2 * TS  # one-sided PSD of white noise of that RMS, m^2/Hz
    ratio = est.psd_m2_hz / expected
    # 150 degrees of freedom per point: a standard deviation of 1/sqrt(150) = 8 %; the median over 199 points
    assert np.median(ratio) == pytest.approx(1.0, rel=0.03, abs=0.0)
    assert np.all((ratio > 0.6) & (ratio < 1.5))


def test_without_noise_the_response_leaves_nothing_where_a_welch_residual_leaves_its_leakage(
    record: tuple[np.ndarray, np.ndarray, np.ndarray],
) -> None:
    d, response, _ = record
    est = estimate_output_noise(d, response, ts_s=TS, f_hz=GRID)
    nper = round(1.0 / (20.0 * TS))
    f, pdd = sig.welch(d, fs=1 / TS, nperseg=nper)
    _, pyy = sig.welch(response, fs=1 / TS, nperseg=nper)
    _, pdy = sig.csd(d, response, fs=1 / TS, nperseg=nper)
    welch_residual = np.interp(GRID, f, pyy - np.abs(pdy) ** 2 / pdd)
    noise_psd = 2.0 * (1e-9) ** 2 * TS
    assert np.max(est.psd_m2_hz) < 1e-3 * noise_psd  # the transient and the response are removed
    assert np.max(welch_residual) > 10.0 * noise_psd  # the Hann window's leakage of the response is not


def test_coloured_noise_reads_its_shape(record: tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
    d, response, _ = record
    rng = np.random.default_rng(8)
    sos = sig.butter(2, 200.0, fs=1 / TS, output="sos")
    v = sig.sosfilt(sos, 1e-9 * rng.standard_normal(N))
    est = estimate_output_noise(d, response + v, ts_s=TS, f_hz=GRID)
    _, h = sig.sosfreqz(sos, worN=GRID, fs=1 / TS)
    expected = 2.0 * (1e-9) ** 2 * TS * np.abs(h) ** 2
    for lo, hi in ((20.0, 150.0), (150.0, 400.0), (400.0, 1500.0)):
        band = (lo <= GRID) & (hi > GRID)
        assert est.psd_m2_hz[band].sum() / expected[band].sum() == pytest.approx(1.0, rel=0.1, abs=0.0)


def test_a_resonance_far_above_the_noise_leaves_leakage_at_its_peak_only() -> None:
    # the documented limit: a mode of damping 0.02 whose response stands 5e4 above the noise at its peak
    rng = np.random.default_rng(9)
    d = 1e-6 * rng.standard_normal(N)
    b, a = _second_order(300.0, 0.02)
    v = 1e-9 * rng.standard_normal(N)
    est = estimate_output_noise(d, sig.lfilter(b, a, d) + v, ts_s=TS, f_hz=GRID)
    ratio = est.psd_m2_hz / (2.0 * (1e-9) ** 2 * TS)
    peak = GRID == 300.0
    assert 10.0 < ratio[peak][0] < 300.0
    away = np.abs(GRID - 300.0) > 20.0
    assert np.all((ratio[away] > 0.6) & (ratio[away] < 1.5))


def test_points_too_close_to_zero_for_a_neighbourhood_are_left_out(
    record: tuple[np.ndarray, np.ndarray, np.ndarray],
) -> None:
    d, response, v = record
    # 0.1 Hz bins, 21-bin neighbourhoods: a point at 0.5 Hz needs bins below 0, one at 3 Hz does not
    est = estimate_output_noise(d, response + v, ts_s=TS, f_hz=np.array([0.5, 3.0, 20.0]))
    assert est.f_hz.tolist() == [3.0, 20.0]
    with pytest.raises(FrfError, match="cannot hold"):
        estimate_output_noise(d, response + v, ts_s=TS, f_hz=np.array([0.2, 0.5]))


def test_noise_frequencies_step_below_the_frfs_first_point_then_take_its_points() -> None:
    f = noise_frequencies(np.array([6.0, 8.0, 10.0]), low_step_hz=0.5)
    np.testing.assert_array_equal(f, [0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5, 5.0, 5.5, 6.0, 8.0, 10.0])
    assert BINS_PER_POINT == 10


def test_bad_records_are_refused_with_the_reason() -> None:
    d = np.ones(1000)
    with pytest.raises(FrfError, match="one length"):
        estimate_output_noise(d, np.ones(999), ts_s=TS, f_hz=GRID)
    with pytest.raises(FrfError, match="no excitation"):
        estimate_output_noise(np.zeros(1000), d, ts_s=TS, f_hz=GRID)
    with pytest.raises(InvalidParameterError, match="ts_s"):
        estimate_output_noise(d, d, ts_s=0.0, f_hz=GRID)
    with pytest.raises(FrfError, match="strictly increasing"):
        estimate_output_noise(d, d, ts_s=TS, f_hz=np.array([5.0, 4.0]))
    with pytest.raises(FrfError, match="non-negative"):
        OutputNoise(np.array([1.0, 2.0]), np.array([1.0, -1.0]))
    with pytest.raises(FrfError, match="positive and strictly increasing"):
        OutputNoise(np.array([0.0, 2.0]), np.array([1.0, 1.0]))

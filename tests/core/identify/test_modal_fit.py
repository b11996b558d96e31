"""A narrow resonance fitted through the Welch kernel: the kernel's moments by hand, and the fitted mode against
the true plant (python-control) where the measured points are biased by the window."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
import scipy.optimize as opt

from ift_ros.core.emulate.rig import InProcessRig
from ift_ros.core.emulate.testbed import SimulatedTestbed
from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.identify.modal_fit import ModeFit, fit_mode, welch_kernel
from ift_ros.core.identify.resonances import find_resonances
from ift_ros.core.identify.rigid_body import fit_rigid_body
from ift_ros.core.model.controllers import ControllerParams, LowPass, realise
from ift_ros.core.model.modal import ModalStage, Mode
from ift_ros.core.scenario import load_scenario
from ift_ros.core.tune.placement import PlacementSettings
from ift_ros.errors import FrfError
from ift_ros.testing.judge import plant_response
from tests.core.identify.welch_synthetic import hann_power, kernel_offsets, welch_smoothed

TS = 1e-4
NARROW = ModalStage(38.65, (Mode(417.38, 0.0076, 0.54), Mode(1771.5, 0.0207, 0.54)))
"""A first mode whose half-power band (6.3 Hz) spans three bins of a 2 Hz FRF."""


def test_hann_kernel_has_unit_weight_and_a_third_of_a_bin_squared() -> None:
    k = welch_kernel(5000)
    assert k.weights.sum() == pytest.approx(1.0, abs=1e-12)
    # hand-worked: for w = sin^2(pi t), int w'^2 / (4 pi^2 int w^2) = (pi^2/2) / (4 pi^2 3/8) = 1/3 bin^2;
    # the kernel kept to +-4 bins holds all but ~0.1 % of it
    assert float(k.offsets_bins**2 @ k.weights) == pytest.approx(1.0 / 3.0, rel=2e-3)
    assert k.offsets_bins[np.argmax(k.weights)] == 0.0


@pytest.fixture(scope="module")
def measured() -> tuple[FrequencyResponse, object]:
    sc = load_scenario("modal_stage_low_mode")
    start = replace(sc.controller, kp=5.4e5, fd_hz=11.1, fi_hz=4.2, lowpass=replace(sc.controller.lowpass, f_hz=167.0))
    stage = replace(sc.stage, plant=NARROW.plant(TS))
    rig = InProcessRig(SimulatedTestbed(stage, sc.trajectory, start), sc.frf)
    return rig.identify_frf(experiment_id=1), start


def test_fit_recovers_the_narrow_mode_the_window_smoothed(measured: tuple) -> None:  # type: ignore[type-arg]
    frf, start = measured
    true_mode = NARROW.modes[0]
    r = next(x for x in find_resonances(frf, fit_rigid_body(frf), PlacementSettings()) if abs(x.f_hz - 417.0) < 5.0)
    assert r.damping > 1.2 * true_mode.damping  # the points read the mode wide
    fit = fit_mode(frf, r.f_hz, r.damping, half_width_hz=25.0, ts_s=TS, controller_response=realise(start).response)
    # what the fit achieves here: frequency +6.7e-5, damping +3.0 %, response within 2.7 %, peak -2.6 %; without
    # the closed-loop weighting of the kernel the damping is 5.3 % off, the response 3.9 % and the peak 4.1 %
    assert fit.f_hz == pytest.approx(true_mode.f_hz, rel=1e-4)
    assert fit.damping == pytest.approx(true_mode.damping, rel=0.042)
    band = (frf.f_hz >= fit.f_lo_hz) & (frf.f_hz <= fit.f_hi_hz)
    f = frf.f_hz[band]
    truth = plant_response(NARROW, f, TS)
    raw_err = np.abs(frf.response[band] / truth - 1.0)
    fit_err = np.abs(fit.response(f) / truth - 1.0)
    assert raw_err.max() > 0.10  # the window's bias at the peak
    assert fit_err.max() < 0.037
    fine = np.linspace(fit.f_lo_hz, fit.f_hi_hz, 801)
    peak_true = np.max(np.abs(plant_response(NARROW, fine, TS)))
    assert np.max(np.abs(fit.response(fine))) == pytest.approx(peak_true, rel=0.036)
    assert np.max(np.abs(frf.response[band])) < 0.9 * peak_true


def test_fit_refuses_too_few_points_and_a_grid_that_is_not_uniform(measured: tuple) -> None:  # type: ignore[type-arg]
    frf, start = measured
    c = realise(start).response
    with pytest.raises(FrfError, match="too few"):
        fit_mode(frf, 417.0, 0.01, half_width_hz=5.0, ts_s=TS, controller_response=c)
    f = frf.f_hz.copy()
    f[np.searchsorted(f, 417.0)] += 0.3
    bent = FrequencyResponse(f, frf.response, frf.coherence)
    with pytest.raises(FrfError, match="not uniform"):
        fit_mode(bent, 417.0, 0.01, half_width_hz=25.0, ts_s=TS, controller_response=c)
    with pytest.raises(FrfError, match="too short"):
        welch_kernel(4)


def test_hann_kernel_is_the_closed_form_power_of_the_periodic_window() -> None:
    """The sampled kernel is ``|W|^2`` of the periodic Hann window (Dirichlet closed form), normalised: 4 : 1 between
    the centre and one bin off, nothing at two bins, and a centre weight of 1/24 (``|W(0)|^2 = N^2/4`` over 16
    samples per bin times ``int |W|^2 = 3 N^2 / 8``)."""
    k = welch_kernel(5000)
    np.testing.assert_array_equal(k.offsets_bins, kernel_offsets())
    q = hann_power(kernel_offsets(), 5000)
    np.testing.assert_allclose(k.weights, q / q.sum(), rtol=1e-9, atol=1e-15)
    centre = len(k.weights) // 2
    assert k.weights[centre] / k.weights[centre + 16] == pytest.approx(4.0, rel=1e-9)
    assert k.weights[centre - 16] == pytest.approx(k.weights[centre + 16], rel=1e-12)
    assert k.weights[centre + 32] < 1e-12 * k.weights[centre]
    assert k.weights[centre] == pytest.approx(1.0 / 24.0, rel=1e-4)  # the +-4 bins hold all but ~1e-5 of it
    small = welch_kernel(64, span_bins=2, points_per_bin=4)
    assert small.offsets_bins.tolist() == [x / 4 for x in range(-8, 9)]
    q_small = hann_power(small.offsets_bins, 64)
    np.testing.assert_allclose(small.weights, q_small / q_small.sum(), rtol=1e-9, atol=1e-15)


LOCAL_F0 = 416.0
LOCAL = (417.3, 0.0076, complex(-2e-4, 1e-5), (complex(-4e-9, 1e-11), complex(2e-9, 0.0)))
"""A local model exactly of the fitted form: ``f_r``, ``zeta``, ``a``, ``(b_0, b_1)`` about ``LOCAL_F0``."""
START = ControllerParams(kp=5.4e5, fd_hz=11.1, fi_hz=4.2, lowpass=LowPass(167.0, 0.7), ts_s=TS)


def _local(f: np.ndarray) -> np.ndarray:
    fr, z, a, (b0, b1) = LOCAL
    return np.asarray(a / (fr**2 - f**2 + 2j * z * fr * f) + b0 + b1 * (f - LOCAL_F0) / LOCAL_F0)


def _local_frf(f: np.ndarray) -> FrequencyResponse:
    h = welch_smoothed(_local, realise(START).response, f, df_hz=2.0, nper=5000)
    return FrequencyResponse(f, h, np.ones_like(f))


def test_fit_recovers_a_mode_of_its_own_form_exactly_through_the_closed_loop_kernel() -> None:
    """Points smoothed by construction (closed-form kernel, ``S_dy / S_du`` under the controller) of a plant of the
    fitted form give back its frequency, damping, residue and background to 1e-6."""
    f = np.arange(380.0, 456.0, 2.0)
    frf = _local_frf(f)
    assert np.max(np.abs(frf.response / _local(f) - 1.0)) > 0.05  # the window reads the peak 8.6 % off
    fit = fit_mode(frf, LOCAL_F0, 0.012, half_width_hz=25.0, ts_s=TS, controller_response=realise(START).response)
    fr, z, a, (b0, b1) = LOCAL
    assert fit.f_hz == pytest.approx(fr, rel=1e-9)
    assert fit.damping == pytest.approx(z, rel=1e-6)
    assert abs(fit.residue - a) < 1e-6 * abs(a)
    assert abs(fit.background[0] - b0) < 1e-6 * abs(b0) and abs(fit.background[1] - b1) < 1e-6 * abs(b1)
    assert (fit.f_ref_hz, fit.f_lo_hz, fit.f_hi_hz) == (LOCAL_F0, 392.0, 440.0)
    assert fit.rms_rel < 1e-8


def test_fit_needs_eight_points_in_the_band() -> None:
    """+-7 Hz about a bin holds 7 points of a 2 Hz grid (refused); about a half bin, 8 (fitted)."""
    f = np.arange(380.0, 456.0, 2.0)
    frf = _local_frf(f)
    c = realise(START).response
    with pytest.raises(FrfError, match="7 FRF points"):
        fit_mode(frf, 416.0, 0.01, half_width_hz=7.0, ts_s=TS, controller_response=c)
    fit = fit_mode(frf, 417.0, 0.01, half_width_hz=7.0, ts_s=TS, controller_response=c)
    assert (fit.f_lo_hz, fit.f_hi_hz) == (410.0, 424.0)


def test_hann_kernel_of_eight_samples_is_the_shortest() -> None:
    """A segment of 8 samples has a kernel (the closed form's, normalised); one of 7 is refused."""
    k = welch_kernel(8)
    q = hann_power(kernel_offsets(), 8)
    np.testing.assert_allclose(k.weights, q / q.sum(), rtol=1e-9, atol=1e-15)
    with pytest.raises(FrfError, match="7 samples is too short"):
        welch_kernel(7)


def test_fit_smooths_through_the_kernel_of_one_over_df_ts_samples() -> None:
    """On a 2 Hz grid sampled at 1/16 s the Welch segment is 8 samples: points smoothed by that kernel give the mode
    back to 1e-9 (a kernel of 16 samples reads it 5e-5 off in frequency)."""
    f = np.arange(380.0, 456.0, 2.0)
    h = welch_smoothed(_local, realise(START).response, f, df_hz=2.0, nper=8)
    frf = FrequencyResponse(f, h, np.ones_like(f))
    fit = fit_mode(
        frf, LOCAL_F0, 0.012, half_width_hz=25.0, ts_s=1.0 / 16.0, controller_response=realise(START).response
    )
    fr, z, a, _ = LOCAL
    assert fit.f_hz == pytest.approx(fr, rel=1e-9)
    assert fit.damping == pytest.approx(z, rel=1e-7)
    assert abs(fit.residue - a) < 1e-7 * abs(a)
    assert fit.rms_rel < 1e-8


def test_response_is_evaluated_in_double_precision() -> None:
    """Frequencies given as float32 are evaluated as doubles: the response matches the model in float64 at the same
    values to 1e-12 (float32 arithmetic is 3e-6 off near the peak)."""
    fr, z, a, b = LOCAL
    mode = ModeFit(fr, z, a, b, LOCAL_F0, 392.0, 440.0, 0.0)
    f32 = np.linspace(392.0, 440.0, 97).astype(np.float32)
    got = mode.response(f32)  # type: ignore[arg-type]
    assert got.dtype == np.complex128
    np.testing.assert_allclose(got, _local(f32.astype(np.float64)), rtol=1e-12)


DF_EXACT = 1e6 / 2**20
"""A bin of ``10^6 / 2^20`` Hz: the grid ``380 + k df`` is exact in doubles and ``1e-6 df`` is exactly ``2^-20`` Hz."""


def test_fit_accepts_a_grid_off_by_one_millionth_of_a_bin_and_refuses_more() -> None:
    """One point moved by exactly ``1e-6 df`` (two spacings off by that) is still a uniform grid and the mode is
    fitted; moved by ``(1 + 2^-7) 1e-6 df`` the grid is refused."""
    assert 1e-6 * DF_EXACT == 2.0**-20
    c = realise(START).response
    ts = 1.0 / (64 * DF_EXACT)  # a segment of 64 samples
    for shift, uniform in ((2.0**-20, True), (2.0**-20 + 2.0**-27, False)):
        f = 380.0 + np.arange(80) * DF_EXACT
        f[40] += shift
        assert np.max(np.abs(np.diff(f) - DF_EXACT)) == shift  # exact: every value is a multiple of 2^-44
        h = welch_smoothed(_local, c, f, df_hz=DF_EXACT, nper=64)
        frf = FrequencyResponse(f, h, np.ones_like(f))
        if uniform:
            fit = fit_mode(frf, LOCAL_F0, 0.012, half_width_hz=25.0, ts_s=ts, controller_response=c)
            assert fit.f_hz == pytest.approx(LOCAL[0], rel=1e-9)
        else:
            with pytest.raises(FrfError, match="not uniform"):
                fit_mode(frf, LOCAL_F0, 0.012, half_width_hz=25.0, ts_s=ts, controller_response=c)


_LEAST_SQUARES = opt.least_squares


class _Optimiser:
    """Stands in for ``scipy.optimize.least_squares``: records each call and answers with ``answer`` (or the real
    optimiser's result when ``answer`` is None)."""

    def __init__(self, answer: SimpleNamespace | None = None) -> None:
        self.answer = answer
        self.calls: list[tuple[np.ndarray, dict[str, object]]] = []

    def __call__(self, fun: Callable[[np.ndarray], np.ndarray], x0: np.ndarray, **kw: Any) -> object:
        self.calls.append((np.array(x0), kw))
        return _LEAST_SQUARES(fun, x0, **kw) if self.answer is None else self.answer


def _start_frf(f: np.ndarray) -> FrequencyResponse:
    """Points exactly of the local form at the start's frequency and damping, unsmoothed (``LOCAL``'s residue and
    background about ``LOCAL_F0``, damping 0.01)."""
    _, _, a, (b0, b1) = LOCAL
    h = a / (LOCAL_F0**2 - f**2 + 2j * 0.01 * LOCAL_F0 * f) + b0 + b1 * (f - LOCAL_F0) / LOCAL_F0
    return FrequencyResponse(f, h, np.ones_like(f))


def test_fit_starts_at_the_peak_with_the_residue_and_background_that_fit_the_points(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """From points that are exactly ``a / (f_0^2 - f^2 + 2 j zeta_0 f_0 f) + b_0 + b_1 (f - f_0) / f_0``, the start
    is ``(f_0, ln zeta_0, a, b_0, b_1)``; each parameter is stepped on its own scale (a bin, 0.3 in log-damping,
    ``|a|``, ``|b_0|``, ``|b_0| + |b_1|``) within 200 evaluations."""
    spy = _Optimiser()
    monkeypatch.setattr(opt, "least_squares", spy)
    f = np.arange(380.0, 456.0, 2.0)
    fit_mode(_start_frf(f), LOCAL_F0, 0.01, half_width_hz=25.0, ts_s=TS, controller_response=realise(START).response)
    (x0, kw), *_ = spy.calls
    _, _, a, (b0, b1) = LOCAL
    start = [LOCAL_F0, np.log(0.01), a.real, a.imag, b0.real, b0.imag, b1.real, b1.imag]
    size = [LOCAL_F0, 1.0, abs(a), abs(a), abs(b0), abs(b0), abs(b1), abs(b1)]
    assert np.all(np.abs(x0 - start) <= 1e-9 * np.array(size))
    b = abs(b0) + abs(b1)
    np.testing.assert_allclose(np.asarray(kw["x_scale"]), [2.0, 0.3, abs(a), abs(a), abs(b0), abs(b0), b, b], rtol=1e-9)
    assert kw["max_nfev"] == 200


@pytest.mark.parametrize(("damping0", "zeta0"), [(0.0, 1e-4), (5e-5, 1e-4), (0.03, 0.03), (1.0, 0.5), (2.0, 0.5)])
def test_fit_starts_from_the_damping_read_clipped_to_1e_4_and_0_5(
    damping0: float, zeta0: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The start's damping is the one read off the points, held within ``[1e-4, 0.5]``."""
    spy = _Optimiser(SimpleNamespace(x=np.full(8, np.nan), success=False, message="stopped", fun=np.zeros(2)))
    monkeypatch.setattr(opt, "least_squares", spy)
    f = np.arange(380.0, 456.0, 2.0)
    with pytest.raises(FrfError, match="did not converge: stopped"):
        fit_mode(
            _start_frf(f), LOCAL_F0, damping0, half_width_hz=25.0, ts_s=TS, controller_response=realise(START).response
        )
    assert spy.calls[0][0][1] == pytest.approx(np.log(zeta0), abs=1e-12)


@pytest.mark.parametrize(("success", "x_finite"), [(False, True), (True, False)])
def test_fit_refuses_an_optimiser_that_stops_short_or_ends_off_the_numbers(
    success: bool, x_finite: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A fit whose optimiser reports failure (finite parameters), or success on parameters that are not finite, is
    refused with the optimiser's message."""
    x = np.array([417.0, np.log(0.01), -2e-4, 0.0, -4e-9, 0.0, 2e-9, 0.0]) if x_finite else np.full(8, np.nan)
    answer = SimpleNamespace(x=x, success=success, message="the budget is spent", fun=np.zeros(2))
    monkeypatch.setattr(opt, "least_squares", _Optimiser(answer))
    f = np.arange(380.0, 456.0, 2.0)
    with pytest.raises(FrfError, match="the mode fit near 416 Hz did not converge: the budget is spent"):
        fit_mode(
            _local_frf(f), LOCAL_F0, 0.012, half_width_hz=25.0, ts_s=TS, controller_response=realise(START).response
        )


def test_fit_fails_with_its_frequency_named_when_the_controller_response_is_not_finite() -> None:
    """A controller response of NaN leaves the optimiser no finite residual to start from: FrfError, naming the
    frequency and the optimiser's reason."""
    f = np.arange(380.0, 456.0, 2.0)

    def undefined(x: np.ndarray) -> np.ndarray:
        return np.full(np.shape(x), complex(np.nan, 0.0))

    with np.errstate(invalid="ignore"), pytest.raises(FrfError, match=r"the mode fit near 416 Hz failed: Residuals"):
        fit_mode(_local_frf(f), LOCAL_F0, 0.012, half_width_hz=25.0, ts_s=TS, controller_response=undefined)


def test_fit_reports_the_rms_of_the_relative_complex_misfit() -> None:
    """Points of the local form, each scaled by ``1 +- 0.01`` in turn, leave a misfit: ``rms_rel`` is
    ``sqrt(mean |smoothed - measured|^2 / |measured|^2)`` over the band, the smoothed model being the fitted
    parameters through the closed-form kernel, and lies near 0.01."""
    f = np.arange(380.0, 456.0, 2.0)
    c = realise(START).response
    frf = _local_frf(f)
    ripple = 1.0 + 0.01 * (-1.0) ** np.arange(f.size)
    rough = FrequencyResponse(f, frf.response * ripple, frf.coherence)
    fit = fit_mode(rough, LOCAL_F0, 0.012, half_width_hz=25.0, ts_s=TS, controller_response=c)
    band = (f >= fit.f_lo_hz) & (f <= fit.f_hi_hz)
    (b0, b1) = fit.background

    def fitted(x: np.ndarray) -> np.ndarray:
        return np.asarray(
            fit.residue / (fit.f_hz**2 - x**2 + 2j * fit.damping * fit.f_hz * x) + b0 + b1 * (x - LOCAL_F0) / LOCAL_F0
        )

    smoothed = welch_smoothed(fitted, c, f[band], df_hz=2.0, nper=5000)
    measured = rough.response[band]
    expected = float(np.sqrt(np.mean(np.abs(smoothed - measured) ** 2 / np.abs(measured) ** 2)))
    assert 0.005 < expected < 0.012
    assert fit.rms_rel == pytest.approx(expected, rel=1e-6)

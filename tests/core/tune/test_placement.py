"""Placement from a measured FRF: the rigid-body line, resonances (and the refusal of noise), notches, and a loop
whose |S| on the FRF, rebuilt with python-control, stays under S_b - margin."""

from __future__ import annotations

import numpy as np
import pytest

from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.model.controllers import ControllerParams, LowPass
from ift_ros.core.model.modal import ModalStage, Mode
from ift_ros.core.tune.ift import SensitivityBound
from ift_ros.core.tune.placement import (
    PlacementSettings,
    Resonance,
    estimate_std_db,
    find_resonances,
    fit_rigid_body,
    place_controller,
    place_notch,
    welch_averages,
)
from tests.judge import controller_tf

TS = 1e-4
F = np.arange(6.0, 4500.0, 2.0)
STAGE = ModalStage(18.0, (Mode(720.0, 0.02, 0.4), Mode(1900.0, 0.012, 0.25, collocated=False)))


def _frf(stage: ModalStage, coherence: np.ndarray | None = None) -> FrequencyResponse:
    coh = np.full(F.shape, 0.999) if coherence is None else coherence
    return FrequencyResponse(F, stage.plant(TS).response(F), coh)


def test_rigid_body_mass_from_the_low_band() -> None:
    rb = fit_rigid_body(_frf(STAGE))
    assert rb.mass_kg == pytest.approx(18.0, rel=5e-3)  # the hold adds a cos(w T/2)-like error, 1e-4 here
    assert rb.f_hi_hz < 720.0 / 2


def test_resonances_found_within_one_percent_with_their_damping() -> None:
    frf = _frf(STAGE)
    res = [r for r in find_resonances(frf, fit_rigid_body(frf)) if r.trusted]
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


def test_confidence_from_coherence_and_averages() -> None:
    # Bendat and Piersol: std(|H|)/|H| = sqrt(1 - coh) / sqrt(2 n coh); at coh 0.5, n 8: 0.25 -> 1.94 dB
    assert estimate_std_db(np.array([0.5]), 8)[0] == pytest.approx(20 * np.log10(np.e) * 0.25, rel=1e-9)
    assert welch_averages(20.0, 2.0) == 78  # floor((19.9 s - 0.5 s) / 0.25 s) + 1 segments of 0.5 s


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


def test_debiased_frf_replaces_each_fitted_band_by_the_mode_at_four_points_per_bin() -> None:
    from dataclasses import replace

    from ift_ros.core.identify.modal_fit import ModeFit
    from ift_ros.core.tune.placement import debiased_frf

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

"""A narrow resonance fitted through the Welch kernel: the kernel's moments by hand, and the fitted mode against
the true plant (python-control) where the measured points are biased by the window."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from ift_ros.core.emulate.rig import InProcessRig
from ift_ros.core.emulate.testbed import SimulatedTestbed
from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.identify.modal_fit import fit_mode, welch_kernel
from ift_ros.core.model.controllers import realise
from ift_ros.core.model.modal import ModalStage, Mode
from ift_ros.core.scenario import load_scenario
from ift_ros.core.tune.placement import find_resonances, fit_rigid_body
from ift_ros.errors import FrfError
from tests.judge import plant_response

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
    r = next(x for x in find_resonances(frf, fit_rigid_body(frf)) if abs(x.f_hz - 417.0) < 5.0)
    assert r.damping > 1.2 * true_mode.damping  # the points read the mode wide
    fit = fit_mode(frf, r.f_hz, r.damping, half_width_hz=25.0, ts_s=TS, controller_response=realise(start).response)
    assert fit.f_hz == pytest.approx(true_mode.f_hz, rel=5e-4)
    assert fit.damping == pytest.approx(true_mode.damping, rel=0.08)
    band = (frf.f_hz >= fit.f_lo_hz) & (frf.f_hz <= fit.f_hi_hz)
    f = frf.f_hz[band]
    truth = plant_response(NARROW, f, TS)
    raw_err = np.abs(frf.response[band] / truth - 1.0)
    fit_err = np.abs(fit.response(f) / truth - 1.0)
    assert raw_err.max() > 0.10  # the window's bias at the peak
    assert fit_err.max() < 0.05
    fine = np.linspace(fit.f_lo_hz, fit.f_hi_hz, 801)
    peak_true = np.max(np.abs(plant_response(NARROW, fine, TS)))
    assert np.max(np.abs(fit.response(fine))) == pytest.approx(peak_true, rel=0.06)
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

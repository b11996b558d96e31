"""A loop shaped for the measured disturbance: on a stage whose disturbance sits above the bandwidth a PID family
reaches, it rejects that band and leaves less error than the loop shaped for bandwidth, under the same bound."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.identify.output_noise import OutputNoise
from ift_ros.core.model.controllers import ControllerParams, LowPass
from ift_ros.core.tune.ift import SensitivityBound
from ift_ros.core.tune.placement import Placement, PlacementSettings, place_controller
from ift_ros.testing.judge import controller_tf

TS = 1e-4
MASS = 20.0
F = np.arange(6.0, 4500.0, 2.0)
START = ControllerParams(kp=9e5, fd_hz=20.0, fi_hz=6.0, lowpass=LowPass(300.0, 0.7), ts_s=TS)
BOUND = SensitivityBound(6.0)
SETTINGS = PlacementSettings(welch_fit=False, margin_db=0.5)


def _plant(f: np.ndarray) -> np.ndarray:
    """A 20 kg mass with one sample of delay and the hold's half sample."""
    return np.asarray(-1.0 / (MASS * (2 * np.pi * f) ** 2) * np.exp(-2j * np.pi * f * TS * 1.5))


def _s(params: ControllerParams, f: np.ndarray) -> np.ndarray:
    c = np.asarray(controller_tf(params)(np.exp(2j * np.pi * f * TS)))  # python-control's C(z)
    return np.asarray(1.0 / (1.0 + c * _plant(f)))


# the disturbance at the output: a band of 150-300 Hz (1.5 nm RMS) over a floor of 0.05 nm RMS to 4.5 kHz
PHI_V = np.where((F >= 150.0) & (F <= 300.0), 1.5e-9**2 / 150.0, 0.05e-9**2 / 4500.0)


@pytest.fixture(scope="module")
def placements() -> tuple[Placement, Placement, Placement]:
    noise = OutputNoise(F, PHI_V * np.abs(_s(START, F)) ** 2)  # what the start's loop left in the experiment
    frf = FrequencyResponse(F, _plant(F), np.ones(F.size), noise=noise)
    shaped = place_controller(frf, START, BOUND, SETTINGS, epsilon_db=0.5)
    for_bandwidth = place_controller(frf, START, BOUND, replace(SETTINGS, for_disturbance=False), epsilon_db=0.5)
    without_noise = place_controller(replace(frf, noise=None), START, BOUND, SETTINGS, epsilon_db=0.5)
    return shaped, for_bandwidth, without_noise


def _error_power(params: ControllerParams) -> float:
    return float(np.sum(PHI_V * np.abs(_s(params, F)) ** 2) * 2.0)


def test_the_loop_shaped_for_the_disturbance_leaves_less_of_it_under_the_same_bound(
    placements: tuple[Placement, Placement, Placement],
) -> None:
    shaped, for_bandwidth, _ = placements
    assert _error_power(shaped.params) < 0.5 * _error_power(for_bandwidth.params)
    for p in (shaped.params, for_bandwidth.params):
        assert np.max(20 * np.log10(np.abs(_s(p, F)))) <= 6.0 - 0.5 + 1e-6
    band = (F >= 150.0) & (F <= 300.0)
    assert np.max(np.abs(_s(shaped.params, F[band]))) < 1.0  # it rejects the band; the bandwidth design amplifies it
    assert np.max(np.abs(_s(for_bandwidth.params, F[band]))) > 1.0


def test_the_predicted_error_is_the_weighted_power_of_s(placements: tuple[Placement, Placement, Placement]) -> None:
    shaped, _, _ = placements
    # the design's objective, 10 log10 of the error power over the disturbance's, read with python-control; below
    # the FRF's first point the weights' plant is the fitted mass line without the stage's delay, a difference of
    # order 1e-6 dB in the total
    expected = 10.0 * np.log10(_error_power(shaped.params) / (float(np.sum(PHI_V)) * 2.0))
    assert shaped.design.objective_db == pytest.approx(expected, abs=1e-5)


def test_without_output_noise_the_loop_is_shaped_for_bandwidth(
    placements: tuple[Placement, Placement, Placement],
) -> None:
    _, for_bandwidth, without_noise = placements
    assert without_noise.params == for_bandwidth.params

"""The disturbance a design weighs |S|^2 with: the FRF experiment's output noise over the loop that shaped it."""

from __future__ import annotations

import numpy as np
import pytest

from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.identify.output_noise import OutputNoise
from ift_ros.core.model.controllers import ControllerParams, LowPass
from ift_ros.core.tune.disturbance_weights import DisturbanceWeights, disturbance_weights
from ift_ros.errors import FrfError
from ift_ros.testing.judge import controller_tf

PID = ControllerParams(kp=2e5, fd_hz=20.0, fi_hz=5.0, lowpass=LowPass(500.0, 0.7), ts_s=1e-4)
MASS = 10.0


def _mass_frf(f: np.ndarray) -> FrequencyResponse:
    return FrequencyResponse(f, -1.0 / (MASS * (2 * np.pi * f) ** 2) + 0j, np.ones_like(f))


def test_the_weights_are_the_noise_over_the_experiments_loop_times_the_spacing() -> None:
    frf = _mass_frf(np.arange(6.0, 100.0, 2.0))
    f = np.array([1.0, 1.5, 2.0, 6.0, 8.0, 10.0])
    psd = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]) * 1e-20
    w = disturbance_weights(OutputNoise(f, psd), frf, PID, MASS)
    c = np.asarray(controller_tf(PID)(np.exp(2j * np.pi * f * PID.ts_s)))  # python-control's C(z)
    p = -1.0 / (MASS * (2 * np.pi * f) ** 2)  # the mass line below the FRF and the FRF's mass above
    s0 = 1.0 / (1.0 + c * p)
    spacing = np.array([0.5, 0.5, 2.25, 3.0, 2.0, 2.0])  # half the distance between neighbours; one-sided at the ends
    np.testing.assert_allclose(w.weights_m2, psd / np.abs(s0) ** 2 * spacing, rtol=1e-9)
    np.testing.assert_allclose(w.plant, p, rtol=1e-12)


def test_noise_points_above_the_frf_are_dropped_and_all_above_is_refused() -> None:
    frf = _mass_frf(np.arange(6.0, 100.0, 2.0))
    w = disturbance_weights(OutputNoise(np.array([10.0, 98.0, 120.0]), np.ones(3) * 1e-20), frf, PID, MASS)
    assert w.f_hz.tolist() == [10.0, 98.0]
    with pytest.raises(FrfError, match="no point"):
        disturbance_weights(OutputNoise(np.array([120.0, 130.0]), np.ones(2)), frf, PID, MASS)
    with pytest.raises(FrfError, match="zero at every point"):
        disturbance_weights(OutputNoise(np.array([10.0, 20.0]), np.zeros(2)), frf, PID, MASS)


def test_the_prediction_is_the_weighted_power_of_s_in_db_and_its_gradient_a_finite_difference() -> None:
    w = DisturbanceWeights(np.array([1.0, 2.0]), np.ones(2, dtype=complex), np.array([1.0, 3.0]))
    s_db = np.array([0.0, -10.0 * np.log10(3.0)])  # |S|^2 = 1 and 1/3: J = 1 + 1 = 2 of 4
    assert w.predicted_db(s_db) == pytest.approx(10.0 * np.log10(0.5), rel=1e-12, abs=0.0)
    ds = np.array([[1.0, -2.0], [0.5, 0.25]])  # d|S|_dB / dx for two parameters
    grad = w.predicted_db_gradient(s_db, ds)
    h = 1e-6
    for i in range(2):
        fd = (w.predicted_db(s_db + h * ds[i]) - w.predicted_db(s_db - h * ds[i])) / (2 * h)
        assert grad[i] == pytest.approx(fd, rel=1e-7, abs=0.0)

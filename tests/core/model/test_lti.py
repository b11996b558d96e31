"""``lti.sos_response`` against ``scipy.signal.sosfreqz`` (the implementation whose arithmetic it writes out with
NumPy): the same numbers bit for bit, on random sections and on the shipped scenarios' controllers."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal as sig

from ift_ros.core.model.controllers import realise
from ift_ros.core.model.lti import sos_response
from ift_ros.core.scenario import load_scenario


@pytest.mark.parametrize("fs_hz", [1e4, 8e3, 2e4])
def test_random_cascades_match_scipy_bit_for_bit(fs_hz: float) -> None:
    rng = np.random.default_rng(int(fs_hz))
    for _ in range(300):
        sos = rng.standard_normal((int(rng.integers(1, 7)), 6))
        sos[:, 3] = 1.0
        f_hz = np.sort(rng.uniform(0.0, fs_hz / 2, int(rng.integers(1, 400))))
        _, expected = sig.sosfreqz(sos, worN=f_hz, fs=fs_hz)
        np.testing.assert_array_equal(sos_response(sos, f_hz, 1.0 / fs_hz), expected)


@pytest.mark.parametrize("scenario", ["wafer_stage", "modal_stage_low_mode", "modal_stage_noncollocated"])
def test_shipped_controllers_match_scipy_bit_for_bit(scenario: str) -> None:
    real = realise(load_scenario(scenario).controller)
    f_hz = np.geomspace(0.5, 0.49 / real.ts_s, 2000)
    _, expected = sig.sosfreqz(real.sos, worN=f_hz, fs=1.0 / real.ts_s)
    np.testing.assert_array_equal(sos_response(real.sos, f_hz, real.ts_s), expected)


def test_no_sections_is_one_and_a_scalar_frequency_one_point() -> None:
    np.testing.assert_array_equal(sos_response(np.zeros((0, 6)), np.array([1.0, 2.0]), 1e-4), [1.0, 1.0])
    sos = np.array([[1.0, -0.5, 0.25, 1.0, -0.2, 0.1]])
    _, expected = sig.sosfreqz(sos, worN=np.array([123.0]), fs=1e4)
    assert sos_response(sos, np.array(123.0), 1e-4).shape == (1,)
    np.testing.assert_array_equal(sos_response(sos, np.array(123.0), 1e-4), expected)

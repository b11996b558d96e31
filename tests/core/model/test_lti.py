"""``lti.sos_response`` against ``scipy.signal.sosfreqz``, ``lti.zoh_from_s`` and ``lti.zoh`` against ``tf2ss`` and
``cont2discrete``: the implementations whose arithmetic they write out with NumPy, the same numbers bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal as sig

from ift_ros.core.model.controllers import realise
from ift_ros.core.model.lti import sos_response, zoh, zoh_from_s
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


def _scipy_zoh(num_s: np.ndarray, den_s: np.ndarray, ts_s: float) -> tuple[np.ndarray, ...]:
    a, b, c, d = sig.tf2ss(num_s, den_s)
    ad, bd, cd, dd, _ = sig.cont2discrete((a, b, c, d), ts_s, method="zoh")
    return ad, np.ravel(bd), np.ravel(cd), np.squeeze(dd)


@pytest.mark.filterwarnings("ignore::scipy.signal.BadCoefficients")
def test_zoh_from_s_matches_scipy_tf2ss_and_cont2discrete_bit_for_bit() -> None:
    """Random proper transfer functions (leading zeros, a numerator coefficient under 1e-14, equal orders), the
    shipped mass-damper's, and the modal stage's modal realisation against ``cont2discrete`` directly."""
    rng = np.random.default_rng(7)
    cases = [(np.array([3.0]), np.array([2.0, 25.0, 0.0])), (np.array([1e-15, 2.0, 1.0]), np.array([1.0, 3.0, 2.0]))]
    cases += [(np.array([0.0, 0.0, 5.0]), np.array([0.0, 1.0, 0.4, 9.0]))]
    for _ in range(200):
        k = int(rng.integers(2, 7))
        cases.append(
            (
                rng.standard_normal(int(rng.integers(1, k + 1))),
                np.concatenate([[1.0 + rng.random()], rng.standard_normal(k - 1)]),
            )
        )
    for num_s, den_s in cases:
        ts_s = float(rng.choice([1e-4, 2.5e-4, 1e-3]))
        ss = zoh_from_s(num_s, den_s, ts_s)
        ad, bd, cd, dd = _scipy_zoh(num_s, den_s, ts_s)
        np.testing.assert_array_equal(ss.a, ad)
        np.testing.assert_array_equal(ss.b, bd)
        np.testing.assert_array_equal(ss.c, cd)
        assert ss.d == float(dd)


def test_zoh_of_a_modal_realisation_matches_cont2discrete_bit_for_bit() -> None:
    rng = np.random.default_rng(3)
    for n in (2, 4, 6):
        a = rng.standard_normal((n, n))
        b = rng.standard_normal((n, 1))
        ad, bd = zoh(a, b, 1e-4)
        ad_s, bd_s, *_ = sig.cont2discrete((a, b, np.ones((1, n)), np.zeros((1, 1))), 1e-4, method="zoh")
        np.testing.assert_array_equal(ad, ad_s)
        np.testing.assert_array_equal(bd, bd_s)

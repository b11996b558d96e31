"""Spectral lines of a disturbance in the FRF experiment (``ift_ros.core.identify.lines``): found and taken out, a
random narrow-band response kept; and the stage with a 3 Hz load sway, whose FRF they corrupt, certified by the
gate when its loop is sound and refused when it is not, against ``scipy``'s response of the true plant."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import scipy.signal as sig
from numba import njit

from ift_ros.core.emulate.rig import plan_frf
from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.identify.lines import find_lines, remove_lines
from ift_ros.core.model.controllers import ControllerParams, realise
from ift_ros.core.model.lti import ComplexArray, FloatArray
from ift_ros.core.scenario import load_scenario
from ift_ros.core.tune.ift import SensitivityBound
from ift_ros.core.tune.safety import check_controller

TS = 1e-4
MASS_KG, DAMPING_N_S_M = 3.0, 25.0
"""``tests/ros/delayed_stage.py``'s plant: ``m x'' + b x' = F(t - ts) + d(t)``, force applied one sample late."""
SWAY_N, SWAY_HZ = 0.2, 3.0
SCENARIO = load_scenario("mass_damper_quick")
SOUND = dataclasses.replace(SCENARIO.controller, kp=54400.0)
"""The scenario's loop shape on this plant's mass (kp x 6.8): crossover 36 Hz, max|S| 0.81 dB."""
BOUND = SensitivityBound(9.5)
EPSILON_DB = 0.5


def test_a_line_is_found_at_its_frequency_and_taken_out() -> None:
    rng = np.random.default_rng(3)
    n = 200_000
    t = np.arange(n) * TS
    noise = sig.sosfilt(sig.butter(4, 500.0, fs=1 / TS, output="sos"), rng.standard_normal(n)) * 1e-8
    line = 1e-5 * np.sin(2 * np.pi * 3.0123 * t + 0.7)
    found = find_lines(noise + line, ts_s=TS)
    assert len(found) == 1 and abs(found[0] - 3.0123) < 1e-4, found
    left = remove_lines(noise + line, found, ts_s=TS) - noise
    assert np.sqrt(np.mean(left**2)) < 1e-3 * 1e-5 / math.sqrt(2)  # within 0.1 % of the line's RMS
    assert find_lines(noise, ts_s=TS) == ()


def test_a_random_narrow_band_response_is_no_line() -> None:
    """A mode of damping 0.001 at 100 Hz driven by noise: its periodogram peak stands 30 dB and more over its
    neighbourhood, but its amplitude and phase wander from quarter to quarter."""
    rng = np.random.default_rng(5)
    w0, zeta = 2 * np.pi * 100.0, 0.001
    b, a = sig.bilinear([w0**2], [1.0, 2 * zeta * w0, w0**2], fs=1 / TS)
    x = sig.lfilter(b, a, rng.standard_normal(200_000)) * 1e-9
    assert find_lines(x, ts_s=TS) == ()


@njit(cache=False)
def _loop(sos: FloatArray, d: FloatArray, load: FloatArray, noise: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The delayed stage's FRF experiment at standstill, written out: ``e = -d - y``, ``u = C e`` (transposed direct
    form II), the plant's exact discretisation driven by the force of one sample ago plus the load."""
    n = len(d)
    decay = math.exp(-DAMPING_N_S_M / MASS_KG * TS)
    gain_v = (1.0 - decay) / DAMPING_N_S_M
    gain_p = (TS - MASS_KG / DAMPING_N_S_M * (1.0 - decay)) / DAMPING_N_S_M
    pos, vel, pending = 0.0, 0.0, 0.0
    z = np.zeros((sos.shape[0], 2))
    y, u = np.zeros(n), np.zeros(n)
    for k in range(n):
        y[k] = pos + noise[k]
        s = -d[k] - y[k]
        for i in range(sos.shape[0]):
            o = sos[i, 0] * s + z[i, 0]
            z0 = sos[i, 1] * s - sos[i, 4] * o + z[i, 1]
            z[i, 1] = sos[i, 2] * s - sos[i, 5] * o
            z[i, 0] = z0
            s = o
        u[k] = s
        applied = pending + load[k]
        pos, vel = (
            pos + (MASS_KG / DAMPING_N_S_M) * (1.0 - decay) * vel + gain_p * applied,
            decay * vel + gain_v * applied,
        )
        pending = u[k]
    return y, u


def _frf(params: ControllerParams, experiment_id: int, sway: bool) -> FrequencyResponse:
    plan = plan_frf(SCENARIO.frf, experiment_id=experiment_id, ts_s=TS)
    d = plan.excitation()
    t = np.arange(d.size) * TS
    load = SWAY_N * np.sin(2 * np.pi * SWAY_HZ * t) if sway else np.full(d.size, SWAY_N)
    noise = 1e-9 * np.random.default_rng([experiment_id, 7]).standard_normal(d.size)
    y, u = _loop(realise(params).sos, d, load, noise)
    return plan.estimate(d, u, y, ts_s=TS)


def _zoh_plant() -> tuple[FloatArray, FloatArray]:
    """``1 / (m s^2 + b s)`` held by a zero-order hold (scipy), numerator and denominator in ``z``."""
    num, den, _ = sig.cont2discrete((np.array([1.0]), np.array([MASS_KG, DAMPING_N_S_M, 0.0])), TS, method="zoh")
    return np.asarray(np.squeeze(num), dtype=float), np.asarray(den, dtype=float)


def _true_plant(f_hz: FloatArray) -> ComplexArray:
    """The plant's response (m/N): :func:`_zoh_plant`, and one sample late."""
    num, den = _zoh_plant()
    z = np.exp(2j * np.pi * f_hz * TS)
    return np.asarray(np.polyval(num, z) / np.polyval(den, z) / z)


def _true_max_s_db(params: ControllerParams) -> float:
    f = np.linspace(0.5, 2000.0, 200_000)
    c = sig.sosfreqz(realise(params).sos, worN=2 * np.pi * f * TS)[1]
    return float(np.max(-20.0 * np.log10(np.abs(1.0 + c * _true_plant(f)))))


def _closed_loop_stable(params: ControllerParams) -> bool:
    """The roots of ``z A_p A_c + B_p B_c`` (the delay's ``z``) inside the unit circle: ``W = P - Z`` with ``P = 0``."""
    num, den = _zoh_plant()
    bc, ac = sig.sos2tf(realise(params).sos)
    char = np.polyadd(np.polymul(np.polymul(den, ac), [1.0, 0.0]), np.polymul(num, bc))
    return bool(np.max(np.abs(np.roots(char))) < 1.0)


def test_the_loops_are_what_the_cases_assume() -> None:
    """Both loops stable on the true plant; the sound one within the bound by 9 dB, the scenario's 7.5 dB over."""
    assert _closed_loop_stable(SOUND) and _closed_loop_stable(SCENARIO.controller)
    assert abs(_true_max_s_db(SOUND) - 0.81) < 0.01
    assert abs(_true_max_s_db(SCENARIO.controller) - 17.04) < 0.01


@pytest.mark.parametrize("experiment_id", [1, 4, 7])
def test_the_sway_stage_s_sound_loop_is_certified_on_its_frf(experiment_id: int) -> None:
    """The 3 Hz line taken out, the FRF's first points (6-16 Hz) are within 15 % of the true plant (they were
    80-112 % off at 6 Hz with it in: the gate read the loop unstable or uncertain in 9 seeds of 10) and the gate
    certifies the loop (``W = 0 = P``, the bound kept)."""
    frf = _frf(SOUND, experiment_id, sway=True)
    assert "disturbance lines removed at 3 Hz" in frf.method, frf.method
    first = frf.f_hz <= 16.0
    err = np.abs(frf.response[first] / _true_plant(frf.f_hz[first]) - 1.0)
    assert np.max(err) < 0.15, err
    verdict = check_controller(SOUND, frf, bound=BOUND, epsilon_db=EPSILON_DB)
    assert verdict.safe, verdict.reason
    assert verdict.stability.winding == 0 and verdict.stability.integrators == 3  # the controller's 1, the plant's 2


@pytest.mark.parametrize("sway", [True, False])
def test_a_loop_over_the_bound_is_refused_with_or_without_the_sway(sway: bool) -> None:
    """The scenario's controller on this plant: max|S| 17.0 dB at 7.9 Hz (its crossover, the FRF's second point),
    over S_b + epsilon = 10 dB. The FRF's first points are 13-45 % off there, which reads it within the bound on
    4 seeds of 10 (sway taken out, and under the constant load): the gate refuses it on every seed, those on its
    first points, naming what a user does."""
    reasons = []
    for experiment_id in range(1, 11):
        verdict = check_controller(SCENARIO.controller, _frf(SCENARIO.controller, experiment_id, sway), bound=BOUND)
        assert not verdict.safe, f"seed {experiment_id}: accepted, g = {verdict.g_db:.2f} dB"
        reasons.append(verdict.reason)
    first = [r for r in reasons if "the FRF's first points cannot certify the loop" in r]
    assert len(first) >= 4 and all("frf.resolution_hz" in r for r in first), reasons
    print(f"sway {sway}: {len(first)} of 10 refused on the first points; {first[0]}")

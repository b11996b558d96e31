"""The FRF Nyquist test against closed-loop eigenvalues on the true plant (an independent computation)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.identify.stability import closed_loop_poles, loop_stability, nyquist_stability, plant_integrators
from ift_ros.core.model.controllers import ControllerRealisation, realise
from ift_ros.core.model.lti import biquad_from_z
from ift_ros.core.scenario import Scenario, load_scenario


@pytest.fixture(scope="module")
def sc() -> Scenario:
    return load_scenario("wafer_stage")


@pytest.fixture(scope="module")
def measured(sc: Scenario) -> FrequencyResponse:
    return sc.rig().identify_frf(experiment_id=1)


def _truth(sc: Scenario, real: ControllerRealisation) -> bool:
    ss = sc.stage.plant.ss
    return bool(np.max(np.abs(closed_loop_poles(ss.a, ss.b, ss.c, real))) < 1.0)


def test_closed_loop_poles_match_python_control(sc: Scenario) -> None:
    from ift_ros.core.study.crosscheck import python_control_loop

    real = realise(sc.controller)
    ours = np.sort_complex(closed_loop_poles(sc.stage.plant.ss.a, sc.stage.plant.ss.b, sc.stage.plant.ss.c, real))
    ref = np.sort_complex(np.linalg.eigvals(python_control_loop(sc.stage.plant, real).A))
    np.testing.assert_allclose(np.sort(np.abs(ours)), np.sort(np.abs(ref)), rtol=1e-6)


def test_verdict_agrees_with_eigenvalues_on_random_controllers(sc: Scenario, measured: FrequencyResponse) -> None:
    rng = np.random.default_rng(42)
    seen = {True: 0, False: 0}
    for _ in range(150):
        rho = [10 ** rng.uniform(6.0, 8.3), rng.uniform(20.0, 400.0), rng.uniform(1.0, 150.0)]
        p = sc.controller.with_feedback(rho)
        truth = _truth(sc, realise(p))
        v = nyquist_stability(p, measured)
        assert v.certain, v.reason
        assert v.stable == truth, (rho, v)
        seen[truth] += 1
    assert seen[True] >= 20 and seen[False] >= 20  # both kinds were exercised


def test_counts_the_plant_rigid_body_and_the_integrator(sc: Scenario, measured: FrequencyResponse) -> None:
    assert plant_integrators(measured) == 2
    v = nyquist_stability(sc.controller, measured)
    assert v.stable and v.integrators == 3 and v.open_loop_unstable == 0 and v.winding == 0
    assert 0.3 < v.modulus_margin < 1.0  # max|S| = 6 dB -> 1/|S| = 0.5


def test_controller_with_an_unstable_pole_is_accounted_for(sc: Scenario, measured: FrequencyResponse) -> None:
    """An unstable controller pole (P = 1) flips the criterion: stable iff W = 1, checked against eigenvalues."""
    base = realise(sc.controller)
    for pole in (1.0005, 1.02):
        unstable_section = biquad_from_z(np.array([1.0 - pole, 0.0]), np.array([1.0, -pole]))  # DC gain 1
        real = dataclasses.replace(base, sos=np.vstack([base.sos, unstable_section]))
        v = loop_stability(real, measured)
        assert v.open_loop_unstable == 1
        assert v.certain and v.stable == _truth(sc, real)


def test_uncertain_when_the_frf_does_not_cover_crossover(sc: Scenario, measured: FrequencyResponse) -> None:
    v = nyquist_stability(sc.controller, measured.band(6.0, 300.0))
    assert not v.certain and not v.stable and "upper edge" in v.reason


def test_the_response_the_nyquist_test_returns_is_the_controllers_exactly(
    sc: Scenario, measured: FrequencyResponse
) -> None:
    """The safety gate and a candidate's judgement take |S| from the response the Nyquist test computed: it must
    be the controller's own response at the FRF's frequencies, bit for bit, so that the gate and the tuner agree
    on g exactly (a candidate on the constraint's boundary must not be judged twice differently)."""
    from ift_ros.core.identify.stability import loop_stability_and_response
    from ift_ros.core.tune.ift import SensitivityBound, constraint_g
    from ift_ros.core.tune.safety import check_controller

    bound = SensitivityBound(6.0)
    rng = np.random.default_rng(3)
    p = sc.controller
    for _ in range(20):
        q = p.with_feedback(
            [p.kp * rng.uniform(0.5, 2.0), p.fd_hz * rng.uniform(0.7, 1.5), p.fi_hz * rng.uniform(0.5, 2)]
        )
        real = realise(q)
        verdict, c = loop_stability_and_response(real, measured)
        assert np.array_equal(c, real.response(measured.f_hz))
        assert verdict == loop_stability(real, measured)
        assert check_controller(q, measured, bound=bound).g_db == constraint_g(q, measured, bound)

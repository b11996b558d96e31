"""The linear-in-parameters Gauss-Newton update that feedforward and ripple tuning share, against least squares."""

from __future__ import annotations

import numpy as np
import pytest

from ift_ros.core.model.controllers import FEEDFORWARD_RHO_NAMES, ControllerParams
from ift_ros.core.scenario import load_scenario
from ift_ros.core.tune.linear_tuning import LinearModel, linear_update
from ift_ros.core.tune.tuning import StepOutcome
from ift_ros.errors import TuningError


def _model(psi: np.ndarray, params: ControllerParams) -> LinearModel:
    return LinearModel(
        names=FEEDFORWARD_RHO_NAMES,
        rho=params.rho_feedforward,
        psi=psi,
        apply=lambda rho: params.with_feedforward(rho.tolist()),
        read=lambda p: p.rho_feedforward,
        note="test",
    )


@pytest.fixture
def params() -> ControllerParams:
    return load_scenario("mass_damper").controller.with_feedforward([0.3, 0.1])


def test_a_full_step_on_an_exactly_linear_error_lands_on_the_least_squares_optimum(params: ControllerParams) -> None:
    rng = np.random.default_rng(3)
    n = 400
    psi = rng.standard_normal((2, n)) * [[1e-3], [2e-4]]
    mask = np.ones(n, dtype=bool)
    mask[:50] = False
    e = rng.standard_normal(n) * 1e-6
    step, new = linear_update(_model(psi, params), e, mask, gamma=1.0, experiment_id=7, iteration=2)
    # e(rho + d) = e - psi^T d: the d minimising sum e^2 over the window, by least squares
    d, *_ = np.linalg.lstsq(psi[:, mask].T, e[mask], rcond=None)
    np.testing.assert_allclose(step.rho_next - step.rho, d, rtol=1e-9)
    np.testing.assert_allclose(new.rho_feedforward, params.rho_feedforward + d, rtol=1e-9)
    residual = e[mask] - psi[:, mask].T @ d
    assert step.extra["predicted_cost"] == pytest.approx(float(residual @ residual), rel=1e-9)
    assert step.cost == pytest.approx(float(e[mask] @ e[mask]), rel=1e-12)
    np.testing.assert_allclose(step.gradient, -2.0 * psi[:, mask] @ e[mask], rtol=1e-12)  # eq. (2)
    assert step.extra["peak_abs_e_m"] == pytest.approx(float(np.max(np.abs(e[mask]))))
    assert step.experiment_ids == (7,) and step.iteration == 2 and step.outcome is StepOutcome.ACCEPTED


def test_gamma_scales_the_step_and_a_window_that_excites_nothing_is_refused(params: ControllerParams) -> None:
    rng = np.random.default_rng(4)
    psi = rng.standard_normal((2, 200)) * 1e-3
    e = rng.standard_normal(200) * 1e-6
    mask = np.ones(200, dtype=bool)
    full, _ = linear_update(_model(psi, params), e, mask, gamma=1.0, experiment_id=1)
    half, _ = linear_update(_model(psi, params), e, mask, gamma=0.5, experiment_id=1)
    np.testing.assert_allclose(half.rho_next - half.rho, 0.5 * (full.rho_next - full.rho), rtol=1e-9)
    flat = psi.copy()
    flat[1] = 0.0  # the second parameter is not excited: R is singular
    with pytest.raises(TuningError, match="singular"):
        linear_update(_model(flat, params), e, mask, gamma=1.0, experiment_id=1)

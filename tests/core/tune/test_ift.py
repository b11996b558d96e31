"""Paper 1's IFT mathematics, checked against independent computations."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ift_ros.core.emulate.testbed import SimulatedTestbed, StageModel
from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.model.controllers import (
    FEEDBACK_RHO_NAMES,
    LOWPASS_RHO_NAMES,
    NOTCH_RHO_FIELDS,
    PAPER1_LOWPASS,
    PAPER1_NOTCHES,
    ControllerParams,
)
from ift_ros.core.model.disturbances import DisturbanceModel
from ift_ros.core.model.plants import wafer_stage_eq27
from ift_ros.core.model.trajectories import point_to_point
from ift_ros.core.tune.ift import (
    FeedbackSettings,
    SensitivityBound,
    constraint_g,
    constraint_gradient,
    feedback_update,
    ift_gradient,
    sensitivity_db,
)
from ift_ros.core.tune.tuning import window_mask
from ift_ros.errors import InvalidParameterError, UnsafeControllerError

PLANT = wafer_stage_eq27(damping=0.009)
TRAJ = point_to_point(scan_velocity_m_s=0.25, a_max_m_s2=5.0, j_max_m_s3=1000.0, scan_time_s=0.1, lead_time_s=0.005)
WINDOW = ("acceleration", "scan")


def _params(rho: tuple[float, float, float]) -> ControllerParams:
    return ControllerParams(
        kp=rho[0], fd_hz=rho[1], fi_hz=rho[2], lowpass=PAPER1_LOWPASS, notches=PAPER1_NOTCHES[:1], ff_acc=18.0
    )


def _cost_e(rho: tuple[float, float, float]) -> float:
    tb = SimulatedTestbed(StageModel(PLANT, DisturbanceModel()), TRAJ, _params(rho))
    tr = tb.run(experiment_id=0)
    e = tr.e_m[window_mask(tr, TRAJ, WINDOW)]
    return float(e @ e) / (2 * len(e))


@pytest.mark.parametrize("rho", [(3e6, 50.0, 10.0), (8e6, 90.0, 20.0), (1.5e7, 130.0, 35.0)])
def test_ift_gradient_matches_finite_differences_noise_free(rho: tuple[float, float, float]) -> None:
    """eqs. (19)-(22) from experiments I, II, III equal a central difference of J_e by re-simulation (1%)."""
    tb = SimulatedTestbed(StageModel(PLANT, DisturbanceModel()), TRAJ, _params(rho))
    t1 = tb.run(experiment_id=1)
    t2 = tb.run(experiment_id=2, u_aux_m=t1.e_m)
    t3 = tb.run(experiment_id=3)
    gd = ift_gradient(_params(rho), t1, t2, t3, window_mask(t1, TRAJ, WINDOW))
    assert gd.cost_e == pytest.approx(_cost_e(rho), rel=1e-12)
    for j in range(3):
        h = 1e-4 * rho[j]
        up, dn = list(rho), list(rho)
        up[j] += h
        dn[j] -= h
        fd = (_cost_e(tuple(up)) - _cost_e(tuple(dn))) / (2 * h)  # type: ignore[arg-type]
        assert gd.gradient[j] == pytest.approx(fd, rel=1e-2, abs=0.0), f"component {j}"
    # H_e is the Gram matrix of de/drho: symmetric positive semi-definite
    assert np.allclose(gd.hessian, gd.hessian.T)
    assert np.all(np.linalg.eigvalsh(gd.hessian) >= -1e-12 * np.abs(gd.hessian).max())


ALL_NAMES = (*FEEDBACK_RHO_NAMES, *LOWPASS_RHO_NAMES, *(f"notch1.{f}" for f in NOTCH_RHO_FIELDS))


def _cost_e_of(p: ControllerParams) -> float:
    tr = SimulatedTestbed(StageModel(PLANT, DisturbanceModel()), TRAJ, p).run(experiment_id=0)
    e = tr.e_m[window_mask(tr, TRAJ, WINDOW)]
    return float(e @ e) / (2 * len(e))


@pytest.mark.parametrize(
    ("rho", "notch_gain"),
    [
        ((3e6, 50.0, 10.0, 1400.0, 0.8, 1100.0, 900.0, 0.12, 0.2), "literal"),
        ((8e6, 90.0, 20.0, 1200.0, 0.6, 1000.0, 950.0, 0.08, 0.3), "literal"),
        ((1.2e7, 110.0, 30.0, 1600.0, 0.9, 1150.0, 850.0, 0.15, 0.25), "squared"),
    ],
)
def test_ift_gradient_of_filter_parameters_matches_finite_differences(rho: tuple[float, ...], notch_gain: str) -> None:
    """The same check for the low-pass's and the notch's parameters (prewarped notch: fz enters twice), and
    kp, fd, fi beside them, under both readings of eq. (30).

    ``abs=0``: pytest.approx's default ``abs=1e-12`` dwarfs gradients of ``J_e`` (1e-21..1e-17 m^2 per unit),
    and a check with it passes whatever the gradient. With 1 %: dropping the prewarp's ``dK/dwz`` from the fz
    filter moves dJ_e/dfz by 3.6 % in the third case, which fails; in the two literal cases it moves it by 1e-5
    and 1e-4 only (the central difference agrees to 3e-4 at best), so there the C(z) check of the filters
    (tests/core/model/test_discretisation.py) is the one that catches it."""
    base = dataclasses.replace(_params((1.0, 1.0, 1.0)), notch_gain=notch_gain)
    p = base.with_feedback_vector(ALL_NAMES, rho)
    tb = SimulatedTestbed(StageModel(PLANT, DisturbanceModel()), TRAJ, p)
    t1 = tb.run(experiment_id=1)
    t2 = tb.run(experiment_id=2, u_aux_m=t1.e_m)
    t3 = tb.run(experiment_id=3)
    gd = ift_gradient(p, t1, t2, t3, window_mask(t1, TRAJ, WINDOW), ALL_NAMES)
    assert gd.cost_e == pytest.approx(_cost_e_of(p), rel=1e-12)
    for j, name in enumerate(ALL_NAMES):
        h = 1e-4 * rho[j]
        up, dn = list(rho), list(rho)
        up[j] += h
        dn[j] -= h
        fd = (
            _cost_e_of(base.with_feedback_vector(ALL_NAMES, up)) - _cost_e_of(base.with_feedback_vector(ALL_NAMES, dn))
        ) / (2 * h)
        assert gd.gradient[j] == pytest.approx(fd, rel=1e-2, abs=0.0), name


def _true_frf() -> FrequencyResponse:
    f = np.logspace(0, np.log10(4900), 800)
    return FrequencyResponse(f, PLANT.response(f), np.ones_like(f))


def test_sensitivity_on_frf_matches_direct_formula() -> None:
    frf = _true_frf()
    p = _params((5e6, 60.0, 12.0))
    from ift_ros.core.model.controllers import realise

    s_direct = 1 / (1 + realise(p).response(frf.f_hz) * PLANT.response(frf.f_hz))
    np.testing.assert_allclose(sensitivity_db(p, frf), 20 * np.log10(np.abs(s_direct)), rtol=1e-12)
    g = constraint_g(p, frf, SensitivityBound(9.5))
    assert g == pytest.approx(20 * np.log10(np.abs(s_direct).max()) - 9.5)


def test_frequency_dependent_bound() -> None:
    sb = SensitivityBound(((10.0, 3.0), (1000.0, 9.0)))
    np.testing.assert_allclose(sb.at(np.array([10.0, 100.0, 1000.0, 5000.0])), [3.0, 6.0, 9.0, 9.0])
    with pytest.raises(InvalidParameterError, match="sb_db"):
        SensitivityBound(-1.0)
    with pytest.raises(InvalidParameterError, match="sb_db"):
        SensitivityBound(((100.0, 3.0), (10.0, 9.0)))


def test_constraint_gradient_is_central_difference_with_h_one_percent() -> None:
    frf = _true_frf()
    p = _params((8e6, 80.0, 15.0))
    bound = SensitivityBound(9.5)
    dg = constraint_gradient(p, frf, bound, 0.01)
    for j in range(3):
        h = 0.01 * p.rho_feedback[j]
        up, dn = p.rho_feedback.copy(), p.rho_feedback.copy()
        up[j] += h
        dn[j] -= h
        expect = (constraint_g(p.with_feedback(up), frf, bound) - constraint_g(p.with_feedback(dn), frf, bound)) / (
            2 * h
        )
        assert dg[j] == pytest.approx(expect, rel=1e-12)
    assert dg[0] > 0  # more gain, higher sensitivity peak


def _triple(p: ControllerParams) -> tuple:  # type: ignore[type-arg]
    tb = SimulatedTestbed(StageModel(PLANT, DisturbanceModel()), TRAJ, p)
    t1 = tb.run(experiment_id=1)
    return t1, tb.run(experiment_id=2, u_aux_m=t1.e_m), tb.run(experiment_id=3)


def test_update_never_returns_a_candidate_violating_the_bound() -> None:
    """From a start close to the bound, a full Gauss-Newton step would violate it; the inner loop must not."""
    frf = _true_frf()
    p = _params((1.2e7, 100.0, 20.0))
    st = FeedbackSettings(bound=SensitivityBound(9.5), epsilon_db=0.5)
    assert constraint_g(p, frf, st.bound) <= st.epsilon_db
    step, new = feedback_update(p, _triple(p), frf, TRAJ, st)
    unconstrained, _ = feedback_update(p, _triple(p), frf, TRAJ, FeedbackSettings(constrained=False))
    assert constraint_g(new, frf, st.bound) <= st.epsilon_db
    assert step.g_next_db == pytest.approx(constraint_g(new, frf, st.bound))
    if unconstrained.g_next_db > st.epsilon_db:
        assert step.inner_iterations > 0 or "backed off" in step.note


@pytest.mark.parametrize("margin_db", [0.1, 0.3])
def test_a_margin_for_the_frf_keeps_candidates_that_far_inside_the_bound(margin_db: float) -> None:
    """From a start whose Gauss-Newton step overshoots the bound, plain constrained IFT lands just inside epsilon
    on the FRF; with ``frf_margin_db`` the accepted candidate lands at least the margin inside it."""
    frf = _true_frf()
    p = _params((1.35e7, 100.0, 20.0))
    plain = FeedbackSettings(bound=SensitivityBound(9.5), epsilon_db=0.5)
    free, _ = feedback_update(p, _triple(p), frf, TRAJ, plain)
    assert plain.epsilon_db - margin_db < free.g_next_db <= plain.epsilon_db  # without it: closer than the margin
    kept = dataclasses.replace(plain, frf_margin_db=margin_db)
    step, new = feedback_update(p, _triple(p), frf, TRAJ, kept)
    assert step.accepted and new != p
    assert constraint_g(new, frf, kept.bound) <= plain.epsilon_db - margin_db


def test_a_start_inside_epsilon_but_not_the_margin_is_not_refused() -> None:
    """The margin is where candidates must land; the start (and the controller's gate) is judged on epsilon."""
    frf = _true_frf()
    p = _params((1.35e7, 100.0, 20.0))
    g0 = constraint_g(p, frf, SensitivityBound(9.5))
    st = FeedbackSettings(bound=SensitivityBound(9.5), epsilon_db=0.5, frf_margin_db=0.5 - g0 + 0.2)
    _, new = feedback_update(p, _triple(p), frf, TRAJ, st)  # no UnsafeControllerError
    assert constraint_g(new, frf, st.bound) <= max(g0, st.epsilon_db - st.frf_margin_db)


def test_update_refuses_a_start_that_violates_the_bound() -> None:
    frf = _true_frf()
    p = _params((4e7, 200.0, 60.0))
    st = FeedbackSettings(bound=SensitivityBound(3.0))
    assert constraint_g(p, frf, st.bound) > st.epsilon_db
    with pytest.raises(UnsafeControllerError):
        feedback_update(p, _triple(p), frf, TRAJ, st)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("epsilon_db", -0.1),
        ("alpha_m2", 0.0),
        ("gamma0", 1.5),
        ("gamma0", float("nan")),
        ("h_rel", 0.0),
        ("frf_margin_db", -0.01),
        ("frf_margin_db", float("inf")),
    ],
)
def test_bad_settings_are_refused(field: str, value: float) -> None:
    with pytest.raises(InvalidParameterError, match=field):
        FeedbackSettings(**{field: value})  # type: ignore[arg-type]


def test_constraint_gradient_steps_one_sided_at_the_edge_of_the_valid_range() -> None:
    """A low-pass at 4960 Hz: +1 % would pass Nyquist, so dg/d lp_f_hz is the backward difference."""
    frf = _true_frf()
    names = ("kp", "lp_f_hz")
    p = dataclasses.replace(_params((8e6, 80.0, 15.0)), lowpass=dataclasses.replace(PAPER1_LOWPASS, f_hz=4960.0))
    bound = SensitivityBound(9.5)
    dg = constraint_gradient(p, frf, bound, 0.01, names)
    h = 0.01 * 4960.0
    dn = p.with_feedback_vector(names, [8e6, 4960.0 - h])
    assert dg[1] == pytest.approx((constraint_g(p, frf, bound) - constraint_g(dn, frf, bound)) / h, rel=1e-12)
    with pytest.raises(InvalidParameterError):
        p.with_feedback_vector(names, [8e6, 4960.0 + h])
    up, dn = p.with_feedback_vector(names, [8.08e6, 4960.0]), p.with_feedback_vector(names, [7.92e6, 4960.0])
    assert dg[0] == pytest.approx((constraint_g(up, frf, bound) - constraint_g(dn, frf, bound)) / 1.6e5, rel=1e-12)

"""Autotune's decisions one at a time, on hand-made data: the gate on the measured and the debiased FRF at its
thresholds, the notch rules of the step subproblem, the trust-region verdict at ``noise_sigmas``, and the refinement
loop against a scripted rig (no step is designed after the last experiment).

Every ``|S|`` the expected verdicts rest on is computed here with numpy from python-control's controller
(:func:`ift_ros.testing.judge.controller_tf`) and a rigid-body FRF built by hand; the bound is then set so that
``max |S|`` sits a chosen distance from ``S_b - margin`` or ``S_b + epsilon``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
import pytest

from ift_ros.core.emulate.trace import Trace
from ift_ros.core.identify.between_points import between_points
from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.identify.resonances import Resonance
from ift_ros.core.identify.rigid_body import RigidBody
from ift_ros.core.model.controllers import ControllerParams, LowPass, Notch
from ift_ros.core.model.lti import FloatArray
from ift_ros.core.model.trajectories import JerkProfile, Phase
from ift_ros.core.tune import autotune
from ift_ros.core.tune.autotune import (
    AutotuneResult,
    AutotuneSettings,
    StepProblem,
    StepSolution,
    gate_candidate,
    judge_candidate,
    refine_step,
    run_autotune,
)
from ift_ros.core.tune.campaign import CampaignSettings
from ift_ros.core.tune.ift import FeedbackSettings, IftGradient, SensitivityBound
from ift_ros.core.tune.placement import LoopDesign, Placement, PlacementSettings
from ift_ros.core.tune.tuning import CampaignOutcome, CampaignResult
from ift_ros.errors import FrfError, InvalidParameterError
from ift_ros.testing.judge import controller_tf

TS = 1e-4
PID = ControllerParams(kp=1e5, fd_hz=10.0, fi_hz=2.0, lowpass=LowPass(200.0, 0.7), notches=(), ts_s=TS)
EPS = 0.3
MARGIN = 0.8
"""epsilon and margin differ (and differ from their defaults), so a gate that swapped or dropped one is seen."""
MEASURED_REASON = "the measured FRF"
DEBIASED_REASON = "the FRF with its narrow resonances fitted"


def _rigid(mass_kg: float, step_hz: float, f_max_hz: float = 4000.0) -> FrequencyResponse:
    """``P = -1 / (m w^2)`` from 6 Hz up; a negative ``mass_kg`` gives the plant of the opposite sign."""
    f = np.arange(6.0, f_max_hz, step_hz)
    return FrequencyResponse(f, (-1.0 / (mass_kg * (2 * np.pi * f) ** 2)).astype(complex), np.ones_like(f))


HEAVY = _rigid(10.0, 4.0)
"""The PID's loop on 10 kg: max |S| 1.64 dB, Nyquist-certain and stable."""
LIGHT = _rigid(5.0, 1.0)
"""On 5 kg (a finer grid, as a debiased FRF has): max |S| 3.15 dB."""
REVERSED = _rigid(-10.0, 4.0)
"""The plant's sign reversed: with every PID gain positive the closed-loop polynomial is ``m s^3 - kp (s^2 / w_d +
s + w_i)`` (low-pass aside), whose coefficients change sign once: a positive real root (Descartes), unstable by
construction."""
SHORT = _rigid(10.0, 4.0, 60.0)
"""Ends at 58 Hz where ``|L|`` is 0.44 (the loop crosses over near 50 Hz): the band above is not covered."""


def _max_s_db(params: ControllerParams, frf: FrequencyResponse) -> float:
    """``max |S|`` in dB, with python-control's controller (not the project's)."""
    c = np.asarray(controller_tf(params)(np.exp(2j * np.pi * frf.f_hz * params.ts_s)))
    return float(np.max(-20.0 * np.log10(np.abs(1.0 + c * frf.response))))


M_HEAVY = _max_s_db(PID, HEAVY)
M_LIGHT = _max_s_db(PID, LIGHT)


def test_the_synthetic_loops_are_what_the_gate_tests_assume() -> None:
    """The hand-made FRFs: the two rigid bodies 1.5 dB apart in max |S|, far more than any case's 0.01 dB."""
    assert abs(M_HEAVY - 1.635) < 1e-3 and abs(M_LIGHT - 3.148) < 1e-3


def _gate(measured: FrequencyResponse, debiased: FrequencyResponse | None, sb_db: float) -> str:
    return gate_candidate(PID, measured, debiased, bound=SensitivityBound(sb_db), epsilon_db=EPS, margin_db=MARGIN)


@pytest.mark.parametrize(
    ("over_db", "reason"),
    [
        (-0.01, ""),
        (0.01, f"|S| exceeds S_b - margin on {MEASURED_REASON} by 0.010 dB"),
        (0.5e-9, ""),  # inside the 1e-9 dB tolerance
        (2e-9, f"|S| exceeds S_b - margin on {MEASURED_REASON} by 0.000 dB"),
    ],
)
def test_gate_keeps_the_margin_on_the_measured_frf(over_db: float, reason: str) -> None:
    """max |S| ``over_db`` above ``S_b - margin`` on the measured FRF, far below ``S_b + epsilon``: refused from
    1e-9 dB over, with the excess in the reason."""
    sb = M_HEAVY + MARGIN - over_db
    assert _gate(HEAVY, None, sb) == reason


@pytest.mark.parametrize(
    ("g_db", "reason"),
    [
        (EPS + 0.01, f"violates the sensitivity bound on the measured FRF: g = 0.310 dB > epsilon = {EPS} dB"),
        (EPS - 0.01, f"|S| exceeds S_b - margin on {MEASURED_REASON} by 1.090 dB"),
    ],
)
def test_gate_checks_epsilon_before_the_margin(g_db: float, reason: str) -> None:
    """``g = max |S| - S_b`` just over epsilon: the safety gate's reason; just under: the margin's
    (``g + margin`` = 1.09 dB)."""
    assert _gate(HEAVY, None, M_HEAVY - g_db) == reason


@pytest.mark.parametrize(
    ("measured", "debiased", "over_db", "reason"),
    [
        # fine on the measured FRF (1.5 dB lower), over on the debiased one
        (HEAVY, LIGHT, 0.01, f"|S| exceeds S_b - margin on {DEBIASED_REASON} by 0.010 dB"),
        (HEAVY, LIGHT, -0.01, ""),
        # fine on the debiased FRF, over on the measured one
        (LIGHT, HEAVY, 0.01, f"|S| exceeds S_b - margin on {MEASURED_REASON} by 0.010 dB"),
        (LIGHT, HEAVY, -0.01, ""),
    ],
)
def test_gate_keeps_the_margin_on_both_frfs(
    measured: FrequencyResponse, debiased: FrequencyResponse, over_db: float, reason: str
) -> None:
    """The higher of the two max |S| is ``over_db`` above ``S_b - margin``: refused on the FRF that carries it."""
    assert _gate(measured, debiased, M_LIGHT + MARGIN - over_db) == reason


def test_gate_checks_epsilon_on_the_debiased_frf() -> None:
    """``g`` over epsilon on the debiased FRF alone: the safety gate's refusal, naming the debiased FRF."""
    got = _gate(HEAVY, LIGHT, M_LIGHT - EPS - 0.01)
    want = f"violates the sensitivity bound on the measured FRF: g = 0.310 dB > epsilon = {EPS} dB"
    assert got == f"{want} (on {DEBIASED_REASON})"


@pytest.mark.parametrize(
    ("measured", "debiased", "start", "end"),
    [
        (REVERSED, None, "unstable on the measured FRF: ", "(W = -1, P = 0)"),
        (SHORT, None, "stability cannot be certified on the measured FRF: ", "the band above is not covered"),
        (HEAVY, REVERSED, "unstable on the measured FRF: ", f"(W = -1, P = 0) (on {DEBIASED_REASON})"),
        (
            HEAVY,
            SHORT,
            "stability cannot be certified on the measured FRF: ",
            f"the band above is not covered (on {DEBIASED_REASON})",
        ),
        # the measured FRF is judged first: its refusal is the one reported
        (REVERSED, HEAVY, "unstable on the measured FRF: ", "(W = -1, P = 0)"),
    ],
)
def test_gate_refuses_an_unstable_or_uncertain_loop_with_its_reason(
    measured: FrequencyResponse, debiased: FrequencyResponse | None, start: str, end: str
) -> None:
    """Stability is certified on each FRF before ``|S|`` is read (the bound here is far above every ``|S|``)."""
    got = _gate(measured, debiased, 30.0)
    assert got.startswith(start) and got.endswith(end)


def test_gate_reports_the_measured_frf_first() -> None:
    """Over the margin on the measured FRF and unstable on the debiased one: the measured FRF's reason."""
    got = _gate(HEAVY, REVERSED, M_HEAVY + MARGIN - 0.01)
    assert got == f"|S| exceeds S_b - margin on {MEASURED_REASON} by 0.010 dB"


def test_gate_on_the_measured_frf_twice_is_the_measured_gate() -> None:
    """A debiased FRF that is the measured one is not judged again (no second name in the reason)."""
    assert _gate(HEAVY, HEAVY, M_HEAVY + MARGIN - 0.01) == _gate(HEAVY, None, M_HEAVY + MARGIN - 0.01)


# --- the step subproblem: a notch stays a notch, near its placed frequency ---

C_SCALE = 3e-16
COARSE = _rigid(10.0, 20.0)
"""10 kg on a 20 Hz grid: the step tests' |S| limit never binds, and fewer points keep SLSQP fast."""


def _notch_problem(notch: Notch, pulled: str, sign: float, *, placed_fz_hz: float, ratio: float) -> StepProblem:
    """A Gauss-Newton model whose unconstrained step moves ``pulled`` (``"fz_hz"`` or ``"fp_hz"``) by ``sign`` 10 %
    and nothing else; the FRF is 10 kg with ``|S|`` 48 dB below its limit, the trust region 0.3, the travel 0.08."""
    p = ControllerParams(kp=1e5, fd_hz=10.0, fi_hz=2.0, lowpass=LowPass(200.0, 0.7), notches=(notch,), ts_s=TS)
    names = ("notch1.fz_hz", "notch1.fp_hz")  # kp, fd, fi left out: a smaller subproblem, the same notch rules
    rho = p.feedback_vector(names)
    grad = np.zeros(len(rho))
    j = names.index(f"notch1.{pulled}")
    grad[j] = -sign * 0.1 * C_SCALE / rho[j]
    return StepProblem(
        p, names, grad, C_SCALE * np.diag(1.0 / rho**2), COARSE, np.full(len(COARSE.f_hz), 50.0), 0.3,
        (placed_fz_hz,), ratio, 0.08,
    )  # fmt: skip


@pytest.mark.parametrize(("pulled", "sign"), [("fp_hz", 1.0), ("fz_hz", 1.0), ("fp_hz", -1.0), ("fz_hz", -1.0)])
def test_step_keeps_the_notch_ratio_on_both_sides(pulled: str, sign: float) -> None:
    """A 10 % pull on one of a notch's frequencies (fz = fp = 1000 Hz) ends where ``fp / fz`` reaches ``r = 1.05``
    (a pull that widens ``fp`` over ``fz``) or ``1 / r`` (the other way), the other frequency following.

    In relative coordinates ``x = (x_z, x_p)`` the model is ``|x - x0|^2 / 2`` plus a constant, ``x0`` the pull, so
    the answer is ``x0`` projected onto the active side's line ``a . x = b``: ``r x_z - x_p = 1 - r`` when
    ``fp / fz <= r`` binds, ``r x_p - x_z = 1 - r`` when ``fz / fp <= r`` does (inside the 8 % travel)."""
    r = 1.05
    pr = _notch_problem(Notch(1000.0, 0.02, 1000.0, 0.2), pulled, sign, placed_fz_hz=1000.0, ratio=r)
    sol = refine_step(pr, bound_check=lambda q: "")
    x0 = np.array([0.1 * sign, 0.0]) if pulled == "fz_hz" else np.array([0.0, 0.1 * sign])
    fp_over_fz = (pulled == "fp_hz") == (sign > 0)
    a = np.array([r, -1.0]) if fp_over_fz else np.array([-1.0, r])
    x = x0 + a * ((1.0 - r) - a @ x0) / (a @ a)
    assert np.all(np.abs(x) < 0.08)
    assert sol.params is not None
    n = sol.params.notches[0]
    assert n.fz_hz == pytest.approx(1000.0 * (1 + x[0]), rel=1e-6)
    assert n.fp_hz == pytest.approx(1000.0 * (1 + x[1]), rel=1e-6)
    assert (n.fp_hz / n.fz_hz if fp_over_fz else n.fz_hz / n.fp_hz) == pytest.approx(r, rel=1e-9)


@pytest.mark.parametrize(
    ("fz_now_hz", "sign", "fz_hz"),
    [
        (1050.0, 1.0, 1080.0),  # travel binds: 1000 (1 + 0.08), not 1050 (1 + 0.08)
        (950.0, -1.0, 920.0),  # travel binds: 1000 (1 - 0.08), not 950 (1 - 0.08)
        (1050.0, -1.0, 945.0),  # the full 10 %: above 1000 (1 - 0.08), below 1050 (1 - 0.08)
        (950.0, 1.0, 1045.0),  # the full 10 %: below 1000 (1 + 0.08), above 950 (1 + 0.08)
    ],
)
def test_step_measures_the_notch_travel_from_its_placed_frequency(fz_now_hz: float, sign: float, fz_hz: float) -> None:
    """A notch placed at 1000 Hz that has moved to ``fz_now_hz``: a 10 % pull on ``fz`` ends at the placed
    frequency +/- 8 % when that binds, else at the full step (``fp`` stays, the ratio bound 2 is not reached)."""
    notch = Notch(fz_now_hz, 0.02, fz_now_hz, 0.2)
    pr = _notch_problem(notch, "fz_hz", sign, placed_fz_hz=1000.0, ratio=2.0)
    sol = refine_step(pr, bound_check=lambda q: "")
    assert sol.params is not None
    n = sol.params.notches[0]
    assert n.fz_hz == pytest.approx(fz_hz, rel=1e-6) and n.fp_hz == pytest.approx(fz_now_hz, rel=1e-6)


@pytest.mark.parametrize(("fz_now_hz", "sign"), [(900.0, -1.0), (1100.0, 1.0)])
def test_step_leaves_a_notch_outside_its_travel_where_it_is(fz_now_hz: float, sign: float) -> None:
    """A notch placed at 1000 Hz that sits outside its 8 % travel, ``fz`` and ``fp`` both pulled 10 % further out:
    not moving ``fz`` is allowed (the travel never forces a step), so it stays where it is rather than jumping to
    the travel's edge, and ``fp`` takes its full step (the ratio bound 2 is far)."""
    pr = _notch_problem(Notch(fz_now_hz, 0.02, fz_now_hz, 0.2), "fz_hz", sign, placed_fz_hz=1000.0, ratio=2.0)
    grad = pr.gradient.copy()
    grad[1] = grad[0]  # fz = fp: the same pull on fp
    sol = refine_step(StepProblem(**{**pr.__dict__, "gradient": grad}), bound_check=lambda q: "")
    assert sol.params is not None
    n = sol.params.notches[0]
    assert n.fz_hz == pytest.approx(fz_now_hz, rel=1e-9) and n.fp_hz == pytest.approx(fz_now_hz * (1 + 0.1 * sign))


def _pid_problem(hessian_rel: FloatArray, x_newton: FloatArray, radius: float, fd_hz: float = 10.0) -> StepProblem:
    """The PID's ``kp, fd_hz, fi_hz`` on COARSE (``|S|`` far below its limit), a model ``c (x^T H x / 2 - x^T H
    x_newton)`` in relative coordinates ``x = d_rho / rho``: its unconstrained minimum is ``x_newton``."""
    p = ControllerParams(kp=1e5, fd_hz=fd_hz, fi_hz=2.0, lowpass=LowPass(200.0, 0.7), notches=(), ts_s=TS)
    names = ("kp", "fd_hz", "fi_hz")
    rho = p.feedback_vector(names)
    grad = -C_SCALE * (hessian_rel @ x_newton) / rho
    return StepProblem(
        p, names, grad, C_SCALE * hessian_rel / np.outer(rho, rho), COARSE, np.full(len(COARSE.f_hz), 50.0),
        radius, (), 1.05, 0.08,
    )  # fmt: skip


def _relative_step(pr: StepProblem, sol: StepSolution) -> FloatArray:
    return np.asarray(sol.rho / pr.params.feedback_vector(pr.names) - 1.0)


def test_step_of_a_coupled_model_is_its_minimum_in_the_box_not_the_clipped_newton_step() -> None:
    """``H = [[1, .5, 0], [.5, 1, 0], [0, 0, 1]]``, a pull on ``kp`` alone (Newton step (2/15, -1/15, 0)) in a
    region of 0.05: ``x_kp`` sits on the edge and ``x_fd`` minimises the rest, ``-0.5 x_kp = -0.025`` (clipping the
    Newton step would give -0.05); the model falls by ``0.1 x_kp - (x_kp^2 + x_kp x_fd + x_fd^2) / 2 =
    0.0040625`` (in units of c)."""
    h = np.array([[1.0, 0.5, 0.0], [0.5, 1.0, 0.0], [0.0, 0.0, 1.0]])
    pr = _pid_problem(h, np.linalg.solve(h, [0.1, 0.0, 0.0]), 0.05)
    sol = refine_step(pr, bound_check=lambda q: "")
    assert sol.params is not None and sol.on_edge
    np.testing.assert_allclose(_relative_step(pr, sol), [0.05, -0.025, 0.0], rtol=0.0, atol=1e-10)
    assert sol.predicted_decrease == pytest.approx(0.0040625 * C_SCALE, rel=1e-9, abs=0.0)


def test_step_of_an_ill_conditioned_model_is_its_newton_step() -> None:
    """A Hessian with eigenvalues 1, 1e-2, 1e-4 (rotated off the axes) and its Newton step (0.1, 0.05, -0.05)
    inside the region: the step reaches it to 1e-6 (the model changes by only ~1e-6 along the weak direction, so
    a solver stopping at a looser tolerance falls short)."""
    th, ph = 0.7, 0.4
    rz = np.array([[np.cos(th), -np.sin(th), 0.0], [np.sin(th), np.cos(th), 0.0], [0.0, 0.0, 1.0]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(ph), -np.sin(ph)], [0.0, np.sin(ph), np.cos(ph)]])
    q = rz @ rx
    h = q @ np.diag([1.0, 1e-2, 1e-4]) @ q.T
    x_newton = np.array([0.1, 0.05, -0.05])
    pr = _pid_problem(h, x_newton, 0.3)
    sol = refine_step(pr, bound_check=lambda q: "")
    assert sol.params is not None and not sol.on_edge
    np.testing.assert_allclose(_relative_step(pr, sol), x_newton, rtol=0.0, atol=1e-6)


def test_step_is_the_exact_newton_step_of_a_separable_model() -> None:
    """``H = I``, Newton step 10 % on each parameter, inside the region: reached to 1e-10 (the model's own
    gradient, not a finite-difference one)."""
    pr = _pid_problem(np.eye(3), np.full(3, 0.1), 0.3)
    sol = refine_step(pr, bound_check=lambda q: "")
    np.testing.assert_allclose(_relative_step(pr, sol), 0.1, rtol=0.0, atol=1e-10)


def test_a_model_with_no_slope_gives_no_step() -> None:
    """A zero gradient: no step decreases the model (``x = 0`` is its minimum, the model 0 there), so none is
    offered: no candidate, the centre's rho, no predicted decrease, not on the edge, and why."""
    pr = _pid_problem(np.eye(3), np.zeros(3), 0.3)
    sol = refine_step(pr, bound_check=lambda q: "")
    assert (sol.params, sol.predicted_decrease, sol.on_edge) == (None, 0.0, False)
    assert sol.note == "the model predicts no decrease inside the constraints"
    np.testing.assert_array_equal(sol.rho, pr.params.feedback_vector(pr.names))


def test_step_past_the_nyquist_frequency_is_shortened_into_the_valid_range() -> None:
    """``fd = 3000 Hz`` pulled to twice itself in a region of 1.0: past 5 kHz no controller exists; the step is
    still designed and comes back shortened to a valid ``fd`` between 3 and 5 kHz, its reason given."""
    pr = _pid_problem(np.eye(3), np.array([0.0, 1.0, 0.0]), 1.0, fd_hz=3000.0)
    sol = refine_step(pr, bound_check=lambda q: "")
    assert sol.params is not None and 3000.0 < sol.params.fd_hz < 5000.0
    assert sol.note.startswith("shortened to ") and "the step leaves the controller's valid range" in sol.note


@pytest.mark.parametrize(
    ("r0", "r_min", "r_max", "ok"),
    [(0.01, 0.01, 0.4, True), (0.4, 0.01, 0.4, True), (0.0099, 0.01, 0.4, False), (0.41, 0.01, 0.4, False)],
)
def test_settings_keep_the_initial_radius_between_its_floor_and_ceiling(
    r0: float, r_min: float, r_max: float, ok: bool
) -> None:
    """``trust_radius0`` may equal its floor or its ceiling; outside them it is refused, the range named."""
    if ok:
        assert AutotuneSettings(trust_radius0=r0, trust_radius_min=r_min, trust_radius_max=r_max).trust_radius0 == r0
        return
    with pytest.raises(InvalidParameterError) as exc:
        AutotuneSettings(trust_radius0=r0, trust_radius_min=r_min, trust_radius_max=r_max)
    assert (exc.value.name, exc.value.value) == ("trust_radius0", r0)
    assert exc.value.allowed == "must lie in [trust_radius_min, trust_radius_max] = [0.01, 0.4]"


def test_refined_names_are_the_pid_then_each_notch_pair() -> None:
    """Two notches: ``kp, fd_hz, fi_hz`` then ``fz_hz, fp_hz`` of notch 1 and of notch 2; without the notches'
    refinement the PID alone; the low-pass after the PID, each notch's dampings after its frequencies."""
    assert autotune.refined_names(2) == (
        "kp", "fd_hz", "fi_hz", "notch1.fz_hz", "notch1.fp_hz", "notch2.fz_hz", "notch2.fp_hz",
    )  # fmt: skip
    assert autotune.refined_names(2, tune_notches=False) == ("kp", "fd_hz", "fi_hz")
    assert autotune.refined_names(1, tune_dampings=True, tune_lowpass=True) == (
        "kp", "fd_hz", "fi_hz", "lp_f_hz", "lp_zeta", "notch1.fz_hz", "notch1.fp_hz", "notch1.zeta_z",
        "notch1.zeta_p",
    )  # fmt: skip
    assert autotune.refined_names(1, tune_notches=False, tune_dampings=True) == ("kp", "fd_hz", "fi_hz")


def test_refinement_box_is_the_placements_lowpass_and_pole_damping() -> None:
    """At 10 kHz (Nyquist 5 kHz): ``lp_f_hz`` in [20, 2250] Hz, ``lp_zeta`` in [0.1, 2], ``zeta_p`` in
    [0.005, 2], ``zeta_z`` in [0.003 * 0.005, 2]; the rest unbounded."""
    names = ("kp", "lp_f_hz", "lp_zeta", "notch1.fz_hz", "notch1.zeta_z", "notch1.zeta_p")
    lo, hi = autotune.refinement_box(names, 5000.0)
    inf = math.inf
    assert lo.tolist() == [-inf, 20.0, 0.1, -inf, 1.5e-5, 0.005]
    assert hi.tolist() == [inf, 2250.0, 2.0, inf, 2.0, 2.0]


def _damping_problem(notch: Notch, grad_rel: tuple[float, float], lowpass: LowPass) -> StepProblem:
    """A separable model ``|x - x0|^2 / 2`` in relative coordinates of ``lp_zeta, zeta_z, zeta_p``, ``x0`` = 0.3
    for ``lp_zeta`` and ``grad_rel`` for the notch's dampings; COARSE (``|S|`` far below its limit), radius 0.4."""
    p = ControllerParams(kp=1e5, fd_hz=10.0, fi_hz=2.0, lowpass=lowpass, notches=(notch,), ts_s=TS)
    names = ("lp_zeta", "notch1.zeta_z", "notch1.zeta_p")
    rho = p.feedback_vector(names)
    grad = -C_SCALE * np.array([0.3, *grad_rel]) / rho
    return StepProblem(
        p, names, grad, C_SCALE * np.diag(1.0 / rho**2), COARSE, np.full(len(COARSE.f_hz), 50.0), 0.4, (),
        1.1, 0.08,
    )  # fmt: skip


def test_step_keeps_the_dampings_a_notchs_and_the_lowpass_in_its_box() -> None:
    """``lp_zeta`` 1.8 pulled up 30 % stops at the box's 2.0; a notch with ``zeta_z`` 0.1, ``zeta_p`` 0.11
    whose zero damping is pulled up 30 % and pole damping down 30 %: the model's minimum ``(0.13, 0.077)``
    breaks ``zeta_z <= zeta_p``, so the step ends on that line, at the projection of ``x0 = (0.3, -0.3)`` onto
    ``-0.1 x_z + 0.11 x_p = -0.01`` (worked by hand: ``x = x0 + a (b - a.x0) / |a|^2``)."""
    pr = _damping_problem(Notch(1000.0, 0.1, 1000.0, 0.11), (0.3, -0.3), LowPass(200.0, 1.8))
    sol = refine_step(pr, bound_check=lambda q: "")
    assert sol.params is not None and sol.params.lowpass is not None
    assert sol.params.lowpass.zeta == pytest.approx(2.0, rel=1e-9)
    a, b, x0 = np.array([-0.1, 0.11]), -0.01, np.array([0.3, -0.3])
    x = x0 + a * (b - a @ x0) / (a @ a)
    n = sol.params.notches[0]
    assert n.zeta_z == pytest.approx(0.1 * (1 + x[0]), rel=1e-6)
    assert n.zeta_p == pytest.approx(0.11 * (1 + x[1]), rel=1e-6)
    assert n.zeta_z == pytest.approx(n.zeta_p, rel=1e-9)


def test_step_keeps_a_notchs_depth_it_was_placed_beyond() -> None:
    """A notch placed deeper than ``DEPTH_LO`` (``zeta_z / zeta_p`` = 0.001 < 0.003) with its zero damping pulled
    down 30 %: the step may not deepen it further, so it ends on the line of its own depth, ``x_z = x_p``, at the
    projection of ``x0 = (-0.3, 0)`` onto it: both dampings 15 % lower, the depth still 0.001."""
    pr = _damping_problem(Notch(1000.0, 0.0002, 1000.0, 0.2), (-0.3, 0.0), LowPass(200.0, 0.7))
    sol = refine_step(pr, bound_check=lambda q: "")
    assert sol.params is not None
    n = sol.params.notches[0]
    assert n.zeta_z == pytest.approx(0.0002 * 0.85, rel=1e-6) and n.zeta_p == pytest.approx(0.2 * 0.85, rel=1e-6)


# --- the trust-region verdict on a measured candidate ---

SIGMA_REL = 0.1
J_BEST = 1e-18


def _j_after(z: float, sigma_rel: float = SIGMA_REL) -> float:
    """The candidate's ``J_e`` that differs from ``J_BEST`` by ``z`` standard deviations ``sigma_rel (J_b + J_c)
    / 2`` (``z > 0`` a rise, ``z < 0`` a fall): ``J_c - J_b = z s (J_b + J_c) / 2`` solved for ``J_c``."""
    h = 0.5 * z * sigma_rel
    return J_BEST * (1.0 + h) / (1.0 - h)


@pytest.mark.parametrize(
    ("z", "on_edge", "radius", "keep", "radius_next", "note"),
    [
        (2.01, False, 0.1, False, 0.05, "J_e rose 2.0 sd: back to the best set, trust radius halved"),
        (2.01, True, 0.1, False, 0.05, "J_e rose 2.0 sd: back to the best set, trust radius halved"),
        (1.99, True, 0.1, True, 0.1, "J_e rose 2.0 sd: kept"),
        (-2.01, True, 0.1, True, 0.2, "J_e fell 2.0 sd: kept, trust radius 0.2"),
        (-2.01, True, 0.15, True, 0.3, "J_e fell 2.0 sd: kept, trust radius 0.3"),
        (-2.01, True, 0.3, True, 0.4, "J_e fell 2.0 sd: kept, trust radius 0.4"),  # the ceiling
        (-2.01, False, 0.1, True, 0.1, "J_e fell 2.0 sd: kept"),
        (-1.99, True, 0.1, True, 0.1, "J_e fell 2.0 sd: kept"),
        (0.0, True, 0.1, True, 0.1, "J_e rose 0.0 sd: kept"),  # no change is not a fall
    ],
)
def test_candidate_verdict_at_the_noise_threshold(
    z: float, on_edge: bool, radius: float, keep: bool, radius_next: float, note: str
) -> None:
    """``noise_sigmas = 2``: a rise past 2 sd of the mean ``J_e`` goes back and halves the radius; a fall past it
    from the region's edge doubles it up to ``trust_radius_max = 0.4``; within 2 sd, kept as it is."""
    settings = AutotuneSettings(noise_sigmas=2.0, trust_radius_max=0.4)
    v = judge_candidate(J_BEST, _j_after(z), SIGMA_REL, radius, on_edge, settings)
    assert (v.keep, v.note) == (keep, note)
    assert v.radius == pytest.approx(radius_next, rel=1e-12)


@pytest.mark.parametrize(("z", "keep"), [(2.9, True), (3.01, False)])
def test_candidate_verdict_follows_noise_sigmas(z: float, keep: bool) -> None:
    """``noise_sigmas = 3``: a rise of 2.9 sd is noise, 3.01 sd is not."""
    v = judge_candidate(J_BEST, _j_after(z), SIGMA_REL, 0.1, False, AutotuneSettings(noise_sigmas=3.0))
    assert v.keep is keep and v.radius == pytest.approx(0.1 if keep else 0.05, rel=1e-12)


@pytest.mark.parametrize(
    ("j_cand", "on_edge", "keep", "radius_next"),
    [(J_BEST * (1 + 1e-9), False, False, 0.05), (J_BEST * (1 - 1e-9), True, True, 0.2), (J_BEST, True, True, 0.1)],
)
def test_candidate_verdict_without_noise(j_cand: float, on_edge: bool, keep: bool, radius_next: float) -> None:
    """With no measured noise every rise counts and every fall from the edge grows the region; an equal ``J_e``
    is kept with the radius as it is."""
    v = judge_candidate(J_BEST, j_cand, 0.0, 0.1, on_edge, AutotuneSettings(noise_sigmas=2.0))
    assert v.keep is keep and v.radius == pytest.approx(radius_next, rel=1e-12)


# --- the refinement loop against a scripted rig ---

E_M = 1e-9
J_E = 0.5 * E_M**2
"""Every trace's error is ``E_M`` throughout: ``J_e = e^T e / 2N`` is this for every experiment, so each candidate
is within the (zero) noise of the best set and is kept with the radius as it is."""
J_0 = 0.5 * E_M**2
"""``J_e`` of an error ``E_M`` throughout; an error ``a E_M`` gives ``a^2 J_0``."""


SCAN = Phase("scan", 4 * TS, 8 * TS)
"""The scripted trajectory's one phase: the last four of a trace's eight samples."""


def _trace(experiment_id: int, kind: str, e_m: float | FloatArray = E_M) -> Trace:
    n = 8
    z = np.zeros(n)
    t, e = TS * np.arange(n, dtype=np.float64), np.broadcast_to(np.asarray(e_m, dtype=float), (n,)).copy()
    return Trace(t, z, z, e, z, z, z, z, z, z, TS, experiment_id=experiment_id, kind=kind)


@dataclass
class ScriptedRig:
    """An :class:`~ift_ros.core.emulate.rig.ExperimentRig` that returns ``frf`` and scripted traces and records
    every call: an experiment's error is ``errors[kind]`` (``E_M`` when not given), the k-th triple's is
    ``triple_errors[k]`` (that of I and II, that of III; ``E_M`` for all three when not given)."""

    frf: FrequencyResponse
    controller: ControllerParams = PID
    errors: dict[str, float | FloatArray] = field(default_factory=dict)
    triple_errors: list[tuple[float, float | FloatArray]] = field(default_factory=list)
    calls: list[tuple[str, int]] = field(default_factory=list)
    applied: list[ControllerParams] = field(default_factory=list)

    @property
    def trajectory(self) -> JerkProfile:
        return JerkProfile((0.1,), (0.0,), phases=(SCAN,))

    def current_controller(self) -> ControllerParams:
        return self.controller

    def apply_controller(self, params: ControllerParams) -> None:
        self.controller = params
        self.applied.append(params)

    def run_experiment(self, *, experiment_id: int, kind: str, u_aux_m: FloatArray | None = None) -> Trace:
        self.calls.append((kind, experiment_id))
        return _trace(experiment_id, kind, self.errors.get(kind, E_M))

    def run_ift_triple(self, *, first_experiment_id: int) -> tuple[Trace, Trace, Trace]:
        k = sum(1 for c in self.calls if c[0] == "triple")
        e_12, e_3 = self.triple_errors[k] if k < len(self.triple_errors) else (E_M, E_M)
        self.calls.append(("triple", first_experiment_id))
        return (
            _trace(first_experiment_id, "ift_i", e_12),
            _trace(first_experiment_id + 1, "ift_ii", e_12),
            _trace(first_experiment_id + 2, "ift_iii", e_3),
        )

    def identify_frf(self, *, experiment_id: int) -> FrequencyResponse:
        self.calls.append(("frf", experiment_id))
        return self.frf


def _grad_of(m: int) -> FloatArray:
    """The scripted IFT gradient: ``1, 2, ..., m`` (m^2 per unit), told apart from its Hessian ``2 I``."""
    return np.arange(1.0, m + 1.0)


@dataclass
class Scripted:
    """What the campaign is given in place of the placement, the IFT gradient and the step design, and what it
    asked of the step design."""

    placed: ControllerParams
    debiased: FrequencyResponse | None
    steps_succeed: bool = True
    on_edge: bool = False
    problems: list[StepProblem] = field(default_factory=list)
    gradient_args: list[tuple[object, ...]] = field(default_factory=list)
    gates: list[Callable[[ControllerParams], str]] = field(default_factory=list)

    def place(self, frf: FrequencyResponse, *args: object, **kwargs: object) -> Placement:
        design = LoopDesign(self.placed, 0.0, 0.0, 50.0)
        return Placement(RigidBody(10.0, 6.0, 60.0, 0.0), (), (), design, (), self.debiased)

    def gradient(self, params: ControllerParams, *args: object) -> IftGradient:
        """``J_e`` of experiment I over every sample (the scripted triples' errors are constant in time)."""
        self.gradient_args.append((params, *args))
        tr_i, names = args[0], args[-1]
        assert isinstance(tr_i, Trace) and isinstance(names, tuple)
        m = len(names)
        return IftGradient(0.5 * float(np.mean(tr_i.e_m**2)), _grad_of(m), 2.0 * np.eye(m), np.zeros((m, 8)))

    def step(self, problem: StepProblem, *, bound_check: Callable[[ControllerParams], str]) -> StepSolution:
        self.problems.append(problem)
        self.gates.append(bound_check)
        if not self.steps_succeed:
            return StepSolution(None, problem.params.feedback_vector(problem.names), 0.0, False, "no step")
        q = problem.params.with_feedback_vector(("kp",), [problem.params.kp * 1.01])
        return StepSolution(q, q.feedback_vector(problem.names), 1e-20, self.on_edge, "step")


def _campaign(
    iterations: int,
    sb_db: float = 9.5,
    autotune_settings: AutotuneSettings | None = None,
    window: tuple[str, ...] = (),
    *,
    feedforward: bool = False,
) -> CampaignSettings:
    """An autotune campaign; without ``feedforward`` its feedforward parts are left out (the feedback alone)."""
    at = autotune_settings or AutotuneSettings()
    if not feedforward:
        at = replace(at, feedforward_before=0, feedforward_after=0)
    return CampaignSettings(
        mode="autotune",
        iterations=iterations,
        feedback=FeedbackSettings(bound=SensitivityBound(sb_db), epsilon_db=EPS, window=window),
        placement=PlacementSettings(margin_db=MARGIN),
        autotune=at,
    )


@pytest.fixture
def scripted(monkeypatch: pytest.MonkeyPatch) -> Scripted:
    s = Scripted(PID, LIGHT)
    monkeypatch.setattr(autotune, "place_controller", s.place)
    monkeypatch.setattr(autotune, "ift_gradient", s.gradient)
    monkeypatch.setattr(autotune, "refine_step", s.step)
    return s


@pytest.mark.parametrize("iterations", [1, 3])
def test_no_step_is_designed_after_the_last_experiment(scripted: Scripted, iterations: int) -> None:
    """``iterations`` triples, a step designed and applied after each but the last; the last step applied is the
    final set, measured once more."""
    rig = ScriptedRig(HEAVY)
    res = run_autotune(rig, _campaign(iterations))
    assert res.outcome is CampaignOutcome.COMPLETED and res.stopped == "completed"
    assert len(scripted.problems) == iterations - 1
    kps = [1e5 * 1.01**k for k in range(iterations)]
    assert [p.kp for p in rig.applied] == pytest.approx(kps, rel=1e-12)
    assert res.applied == tuple(rig.applied) and res.final == rig.applied[-1]
    ids = [("frf", 1), ("autotune_start", 2), *(("triple", 3 + 3 * k) for k in range(iterations))]
    assert rig.calls == [*ids, ("final", 3 + 3 * iterations)]
    assert [s.accepted for s in res.steps] == [True] * (iterations - 1) + [False]


def _assert_with_between_points(judged: FrequencyResponse, frf: FrequencyResponse) -> None:
    """``judged`` is ``frf``'s points with ``between_points(frf)`` among them, in order."""
    fm, pm = between_points(frf)
    np.testing.assert_array_equal(judged.f_hz, np.sort(np.concatenate([frf.f_hz, fm])))
    np.testing.assert_array_equal(judged.response[np.searchsorted(judged.f_hz, frf.f_hz)], frf.response)
    np.testing.assert_array_equal(judged.response[np.searchsorted(judged.f_hz, fm)], pm)


def test_the_step_is_designed_on_the_debiased_frf_and_gated_on_both(scripted: Scripted) -> None:
    """The step subproblem holds the debiased FRF with ``S_b - margin`` at its points and between them, the
    settings' notch rules, and a gate that refuses max |S| 0.01 dB over ``S_b - margin`` on either FRF."""
    at = AutotuneSettings(notch_ratio_max=1.3, notch_travel=0.2, trust_radius0=0.25)
    sb = M_LIGHT + MARGIN + 0.01  # the placed PID passes on both with 0.01 dB to spare
    run_autotune(ScriptedRig(HEAVY), _campaign(2, sb, at))
    (pr,) = scripted.problems
    _assert_with_between_points(pr.frf, LIGHT)
    assert pr.radius == 0.25 and (pr.notch_ratio_max, pr.notch_travel) == (1.3, 0.2)
    np.testing.assert_allclose(pr.limit_db, sb - MARGIN, rtol=0.0, atol=1e-12)
    gate = scripted.gates[0]
    assert gate(PID) == ""
    # a stiffer PID: within the limit on the measured FRF, above it on the debiased one
    stiff = PID.with_feedback_vector(("kp",), [1.05e5])
    assert _max_s_db(stiff, HEAVY) < sb - MARGIN < _max_s_db(stiff, LIGHT)
    assert gate(stiff).startswith(f"|S| exceeds S_b - margin on {DEBIASED_REASON} by ")


@pytest.mark.parametrize(
    ("measured", "debiased", "where"),
    [(HEAVY, LIGHT, DEBIASED_REASON), (LIGHT, HEAVY, MEASURED_REASON), (LIGHT, None, MEASURED_REASON)],
)
def test_a_placed_set_over_the_margin_on_either_frf_is_never_applied(
    monkeypatch: pytest.MonkeyPatch,
    measured: FrequencyResponse,
    debiased: FrequencyResponse | None,
    where: str,
) -> None:
    """The placed set 0.01 dB over ``S_b - margin`` on one FRF (within it on the other): refused, nothing applied,
    the start measured once more."""
    s = Scripted(PID, debiased)
    monkeypatch.setattr(autotune, "place_controller", s.place)
    rig = ScriptedRig(measured, errors={"final": np.array([1.0, 1.0, 1.0, 1.0, 2.0, 2.0, 2.0, 2.0]) * E_M})
    res = run_autotune(rig, _campaign(3, M_LIGHT + MARGIN - 0.01, window=("scan",)))
    assert res.cost_e_final / J_0 == pytest.approx(4.0, rel=1e-12)  # the final experiment on the window
    assert math.isnan(res.cost_e_placed) and res.placed == res.final == PID
    assert res.outcome is CampaignOutcome.REFUSED and not res.applied and not rig.applied
    assert res.stopped == f"stopped: the placed controller is refused (|S| exceeds S_b - margin on {where} by 0.010 dB)"
    assert rig.calls == [("frf", 1), ("autotune_start", 2), ("final", 3)]


def test_refused_steps_halve_the_radius_until_it_falls_below_its_floor(scripted: Scripted) -> None:
    """Every design refused: 0.04, 0.02, then 0.01 (not below the floor 0.01: one more design), then 0.005 stops
    the campaign before a fourth design."""
    scripted.steps_succeed = False
    at = AutotuneSettings(trust_radius0=0.04, trust_radius_min=0.01)
    rig = ScriptedRig(HEAVY)
    res = run_autotune(rig, _campaign(10, autotune_settings=at))
    assert [p.radius for p in scripted.problems] == pytest.approx([0.04, 0.02, 0.01], rel=1e-12)
    assert [s.gamma for s in res.steps] == pytest.approx([0.02, 0.01, 0.005, 0.005], rel=1e-12)
    assert res.stopped == "stopped at iteration 3: trust radius 0.005 < 0.01 (the data cannot support a smaller step)"
    assert rig.applied == [PID] and res.final == PID and res.outcome is CampaignOutcome.COMPLETED


# --- the result: its one-line summary and its form as a campaign result ---

NOTCHED = ControllerParams(
    kp=1e5, fd_hz=10.0, fi_hz=2.0, lowpass=LowPass(200.0, 0.7), notches=(Notch(417.3, 0.02, 417.3, 0.2),), ts_s=TS
)


def _result(
    placement: Placement | None, s_max_db: dict[str, float], costs: tuple[float, float, float]
) -> AutotuneResult:
    return AutotuneResult(
        HEAVY, placement, PID, NOTCHED, NOTCHED, *costs, s_max_db, (), (NOTCHED,), "completed",
        CampaignOutcome.COMPLETED,
    )  # fmt: skip


def test_summary_names_the_placement_and_the_finite_stages() -> None:
    """Two resonances, one trusted, one notch at 417.3 Hz and the 200 Hz low-pass; the placed set's ``J_e`` not
    measured (NaN) is left out; every ``max |S|`` to two decimals."""
    found = tuple(Resonance(f, 0.01, 20.0, 9.0, 0.99, 4, trusted) for f, trusted in ((417.3, True), (950.0, False)))
    pl = Placement(RigidBody(10.0, 6.0, 60.0, 0.0), found, (0,), LoopDesign(NOTCHED, 0.0, 0.0, 50.0))
    res = _result(pl, {"start": 1.234, "placed": 2.5, "final": 3.0}, (2e-12, float("nan"), 1.5e-13))
    assert res.summary() == (
        "FRF: rigid body 10 kg, 2 resonances (1 trusted); placed notches at 417.3 Hz, low-pass 200.0 Hz; "
        "J_e start 2e-12, final 1.5e-13 m^2; max|S| on the FRF start 1.23, placed 2.50, final 3.00 dB"
    )


def test_summary_without_a_placement_gives_the_costs_alone() -> None:
    """No placement and no ``max |S|`` recorded: the ``J_e`` part alone."""
    assert _result(None, {}, (2e-12, 3e-13, 1.5e-13)).summary() == "J_e start 2e-12, placed 3e-13, final 1.5e-13 m^2"


def test_campaign_result_carries_the_start_the_final_set_and_how_it_ended() -> None:
    """Mode ``"autotune"``, the steps, the start as ``initial``, the final set, the reason, the final ``J_e`` and
    the outcome, each passed on as it is."""
    res = AutotuneResult(
        HEAVY, None, PID, NOTCHED, NOTCHED, 2e-12, 3e-13, 1.5e-13, {}, (), (NOTCHED,), "stopped: refused",
        CampaignOutcome.REFUSED,
    )  # fmt: skip
    assert res.campaign_result() == CampaignResult(
        "autotune", (), PID, NOTCHED, "stopped: refused", 1.5e-13, CampaignOutcome.REFUSED
    )


# --- the loop's records: costs, noise, verdicts and what each step holds ---

KP_STEP = PID.with_feedback_vector(("kp",), [1.01e5])


def test_a_rise_beyond_the_noise_goes_back_to_the_best_set(scripted: Scripted) -> None:
    """Triple 1: I at ``E_M``, III at ``1.1 E_M`` in the cost window (the last four samples; ``5 E_M`` before it),
    so ``J_e`` 1 and 1.21 ``J_0``, mean 1.105, relative difference ``r = -0.21 / 1.105``; triple 2 at the step,
    ``2 E_M`` throughout (``J_e`` 4 ``J_0``, ``r = 0``). The noise of one experiment is ``sqrt(mean(r^2) / 2)``; the
    rise ``2.895 J_0`` against ``sigma (1.105 + 4) / 2 J_0`` is far beyond 2 sd: back to the placed set, the radius
    halved. The start and the final experiment are judged on the cost window alone; the IFT gradient is given the
    set measured, the triple, the window's mask and the names, and the step its gradient and Hessian."""
    front, back = np.array([3.0, 3.0, 3.0, 3.0, 1.0, 1.0, 1.0, 1.0]), np.array([1.0, 1.0, 1.0, 1.0, 3.0, 3.0, 3.0, 3.0])
    rig = ScriptedRig(
        HEAVY,
        errors={"autotune_start": front * E_M, "final": back * E_M},
        triple_errors=[(E_M, np.array([5.0, 5.0, 5.0, 5.0, 1.1, 1.1, 1.1, 1.1]) * E_M), (2.0 * E_M, 2.0 * E_M)],
    )
    seen: list[object] = []
    res = run_autotune(rig, _campaign(2, window=("scan",)), on_step=seen.append)
    assert seen == list(res.steps)
    in_scan = np.array([False] * 4 + [True] * 4)
    for k, (params, tr_i, tr_ii, tr_iii, mask, names) in enumerate(scripted.gradient_args):
        assert params == [PID, KP_STEP][k] and names == ("kp", "fd_hz", "fi_hz", "lp_f_hz", "lp_zeta")
        assert isinstance(tr_i, Trace) and isinstance(tr_ii, Trace) and isinstance(tr_iii, Trace)
        assert (tr_i.kind, tr_ii.kind, tr_iii.kind) == ("ift_i", "ift_ii", "ift_iii")
        assert tr_i.experiment_id == 3 + 3 * k and np.array_equal(np.asarray(mask), in_scan)
    (pr,) = scripted.problems
    assert pr.params == PID and np.array_equal(pr.gradient, _grad_of(5)) and np.array_equal(pr.hessian, 2 * np.eye(5))
    for st in res.steps:
        assert np.array_equal(st.gradient, _grad_of(5)) and np.array_equal(st.hessian, 2 * np.eye(5))
    r0 = -0.21 / 1.105
    sigma = [abs(r0) / np.sqrt(2.0), abs(r0) / 2.0]
    z = 2.895 / (sigma[1] * 0.5 * (1.105 + 4.0))
    assert (res.cost_e_start / J_0, res.cost_e_final / J_0) == pytest.approx((1.0, 9.0), rel=1e-12)
    assert res.cost_e_placed / J_0 == pytest.approx(1.105, rel=1e-12)
    s0, s1 = res.steps
    assert (
        [s.cost / J_0 for s in res.steps]
        == [s.cost_e / J_0 for s in res.steps]
        == pytest.approx([1.105, 4.0], rel=1e-12)
    )
    assert s0.extra == pytest.approx({"cost_e_iii": 1.21 * J_0, "noise_rel": sigma[0]}, rel=1e-12, abs=0.0)
    assert s1.extra == pytest.approx({"cost_e_iii": 4 * J_0, "noise_rel": sigma[1]}, rel=1e-12, abs=0.0)
    assert (s0.iteration, s0.experiment_ids, s1.iteration, s1.experiment_ids) == (0, (3, 4, 5), 1, (6, 7, 8))
    assert (s0.accepted, s0.note, s1.accepted) == (True, "placed set measured; step", False)
    assert [s0.gamma, s1.gamma] == pytest.approx([0.15, 0.075], rel=1e-12)
    assert s1.note == f"J_e rose {z:.1f} sd: back to the best set, trust radius halved"
    kp = [s0.rho[0], s0.rho_next[0], s1.rho[0], s1.rho_next[0]]
    assert kp == pytest.approx([1e5, 1.01e5, 1.01e5, 1e5], rel=1e-12)
    assert s0.parameter_names == s1.parameter_names == ("kp", "fd_hz", "fi_hz", "lp_f_hz", "lp_zeta")
    assert s0.g_db == pytest.approx(_max_s_db(KP_STEP, HEAVY) - 9.5, abs=1e-9)  # the step applied
    assert s1.g_db == pytest.approx(M_HEAVY - 9.5, abs=1e-9)  # back at the placed set
    assert rig.applied == [PID, KP_STEP, PID] and res.final == PID and res.applied == (PID, KP_STEP, PID)
    assert res.start == res.placed == PID and res.frf is HEAVY and res.placement is not None
    assert res.placement.frf is LIGHT and res.outcome is CampaignOutcome.COMPLETED and res.stopped == "completed"
    assert res.s_max_db == pytest.approx({"start": M_HEAVY, "placed": M_HEAVY, "final": M_HEAVY}, abs=1e-9)


@pytest.mark.parametrize(("on_edge", "radius"), [(True, 0.3), (False, 0.15)])
def test_a_fall_beyond_the_noise_from_the_edge_grows_the_region(
    scripted: Scripted, on_edge: bool, radius: float
) -> None:
    """Without noise, ``J_e`` falling from 4 ``J_0`` to ``J_0`` at the step: kept; the next step's region doubled
    (0.15 to 0.3) when the step reached the edge of its region, unchanged when it did not. The final set is the
    second step, measured on the FRF."""
    scripted.on_edge = on_edge
    rig = ScriptedRig(HEAVY, triple_errors=[(2.0 * E_M, 2.0 * E_M), (E_M, E_M)])
    res = run_autotune(rig, _campaign(3))
    assert [p.radius for p in scripted.problems] == pytest.approx([0.15, radius], rel=1e-12)
    final = PID.with_feedback_vector(("kp",), [1e5 * 1.01**2])
    assert res.final == final and rig.applied == [PID, KP_STEP, final]
    assert res.s_max_db["start"] == res.s_max_db["placed"] == pytest.approx(M_HEAVY, abs=1e-9)
    assert res.s_max_db["final"] == pytest.approx(_max_s_db(final, HEAVY), abs=1e-9)


@pytest.mark.parametrize("tune_notches", [True, False])
def test_the_step_refines_the_placed_notches_or_the_pid_alone(scripted: Scripted, tune_notches: bool) -> None:
    """A placed set with one notch (417.3 Hz): the step problem refines its ``fz, fp`` beside ``kp, fd, fi`` and
    holds its placed ``fz``, or (``tune_notches=False``) the PID alone and no notch. With no debiased FRF, the
    step is designed on the measured one."""
    scripted.placed, scripted.debiased = NOTCHED, None
    run_autotune(ScriptedRig(HEAVY), _campaign(2, autotune_settings=AutotuneSettings(tune_notches=tune_notches)))
    (pr,) = scripted.problems
    pid = ("kp", "fd_hz", "fi_hz")
    notch = ("notch1.fz_hz", "notch1.fp_hz", "notch1.zeta_z", "notch1.zeta_p")
    assert pr.names == ((*pid, "lp_f_hz", "lp_zeta", *notch) if tune_notches else (*pid, "lp_f_hz", "lp_zeta"))
    assert pr.placed_fz_hz == ((417.3,) if tune_notches else ())
    _assert_with_between_points(pr.frf, HEAVY)


def test_no_placement_from_the_frf_applies_nothing(monkeypatch: pytest.MonkeyPatch) -> None:
    """A placement that fails on the FRF: refused with its reason, nothing applied, the start measured once more."""

    def fail(*args: object, **kwargs: object) -> Placement:
        raise FrfError("no rigid-body line")

    monkeypatch.setattr(autotune, "place_controller", fail)
    rig = ScriptedRig(HEAVY, errors={"final": np.array([1.0, 1.0, 1.0, 1.0, 2.0, 2.0, 2.0, 2.0]) * E_M})
    res = run_autotune(rig, _campaign(3, window=("scan",)))
    assert res.outcome is CampaignOutcome.REFUSED and res.placement is None and res.placed == res.final == PID
    assert res.stopped == "stopped: no placement from the FRF (no rigid-body line)"
    assert not res.applied and not rig.applied and not res.steps
    assert rig.calls == [("frf", 1), ("autotune_start", 2), ("final", 3)]
    assert res.cost_e_final / J_0 == pytest.approx(4.0, rel=1e-12) and set(res.s_max_db) == {"start"}


@pytest.mark.parametrize(
    ("asks", "calls", "applied"),
    [
        (1, [], 0),  # before the FRF
        (2, [("frf", 1)], 0),  # before the start's experiment
        (3, [("frf", 1), ("autotune_start", 2)], 1),  # before the first triple: the placed set is applied
        (4, [("frf", 1), ("autotune_start", 2), ("triple", 3)], 2),  # before the second: the step is applied
    ],
)
def test_a_cancel_before_any_experiment_stops_there(
    scripted: Scripted, asks: int, calls: list[tuple[str, int]], applied: int
) -> None:
    """``should_stop`` says yes at its ``asks``-th question: no experiment after it, no final experiment, the
    stage left at the last set applied, ``J_e`` of what was not measured NaN."""
    asked: list[int] = []

    def should_stop() -> bool:
        asked.append(1)
        return len(asked) >= asks

    rig = ScriptedRig(HEAVY)
    res = run_autotune(rig, _campaign(3), should_stop=should_stop)
    assert res.outcome is CampaignOutcome.CANCELLED and rig.calls == calls and len(res.applied) == applied
    assert res.stopped == f"cancelled after {max(asks - 3, 0)} iterations" and len(res.steps) == max(asks - 3, 0)
    assert res.final == rig.controller and math.isnan(res.cost_e_final) and math.isnan(res.cost_e_placed) == (asks < 4)
    assert (res.frf is None) == (asks == 1) and (res.placement is None) == (asks < 3)
    assert math.isnan(res.cost_e_start) == (asks < 3)


# --- the step's fallbacks: shortened until the gate accepts, and the |S| limit on the FRF ---

FRACTIONS = (1.0, 0.5, 0.25, 0.125, 0.0625)
"""The step's lengths the gate is asked about, in order, before none is offered."""


def _asked(pr: StepProblem, refuse: int) -> tuple[StepSolution, list[float]]:
    """``refine_step`` on the separable 10 % problem with a gate that refuses its first ``refuse`` candidates
    (reason ``refused k``); returns the solution and the relative kp step of each candidate asked about."""
    asked: list[ControllerParams] = []

    def gate(q: ControllerParams) -> str:
        asked.append(q)
        return f"refused {len(asked)}" if len(asked) <= refuse else ""

    sol = refine_step(pr, bound_check=gate)
    return sol, [q.kp / pr.params.kp - 1.0 for q in asked]


def test_a_step_no_length_of_which_the_gate_accepts_is_not_offered() -> None:
    pr = _pid_problem(np.eye(3), np.full(3, 0.1), 0.3)
    sol, steps = _asked(pr, refuse=len(FRACTIONS))
    np.testing.assert_allclose(steps, [0.1 * f for f in FRACTIONS], rtol=0.0, atol=1e-10)
    assert sol.params is None and sol.predicted_decrease == 0.0 and sol.on_edge is False
    assert sol.note == f"no step the gate accepts: refused {len(FRACTIONS)}"
    np.testing.assert_array_equal(sol.rho, pr.params.feedback_vector(pr.names))


def test_a_refused_step_is_shortened_to_the_first_length_the_gate_accepts() -> None:
    """Refused at 1 and 1/2, accepted at 1/4: x = 0.025 on each of kp, fd, fi; the model ``c (|x|^2 / 2 - 0.1 *
    sum x)`` falls by ``c * 3 * (0.0025 - 0.0003125) = 0.0065625 c``."""
    pr = _pid_problem(np.eye(3), np.full(3, 0.1), 0.3)
    sol, steps = _asked(pr, refuse=2)
    np.testing.assert_allclose(steps, [0.1, 0.05, 0.025], rtol=0.0, atol=1e-10)
    assert sol.params is not None and sol.on_edge is False
    assert sol.note == "shortened to 0.25 of the step (refused 2)"
    np.testing.assert_allclose(_relative_step(pr, sol), 0.025, rtol=0.0, atol=1e-10)
    assert sol.predicted_decrease / C_SCALE == pytest.approx(0.0065625, rel=1e-9, abs=0.0)


def test_the_step_keeps_the_sensitivity_limit_on_the_frf_and_reaches_it() -> None:
    """A pull of +60 % on kp whose Newton step raises max |S| on the FRF past a limit 0.2 dB above the centre's:
    the step stops on the limit (max |S|, by python-control's controller, within 0.02 dB below it) instead of going
    to the Newton step or staying far inside."""
    p = ControllerParams(kp=1e5, fd_hz=10.0, fi_hz=2.0, lowpass=LowPass(200.0, 0.7), notches=(), ts_s=TS)
    names = ("kp",)
    rho = p.feedback_vector(names)
    limit = _max_s_db(p, COARSE) + 0.2
    newton = p.with_feedback_vector(names, rho * 1.6)
    assert _max_s_db(newton, COARSE) > limit + 0.5  # the limit binds
    pr = StepProblem(
        p, names, -C_SCALE * 0.6 / rho, C_SCALE * np.diag(1.0 / rho**2), COARSE, np.full(len(COARSE.f_hz), limit),
        1.0, (), 1.05, 0.08,
    )  # fmt: skip
    sol = refine_step(pr, bound_check=lambda q: "")
    assert sol.params is not None and sol.note == "step"
    reached = _max_s_db(sol.params, COARSE)
    assert limit - 0.02 <= reached <= limit + 1e-6
    assert 0.0 < sol.params.kp / p.kp - 1.0 < 0.6


def test_the_placement_is_asked_for_on_the_measured_frf_from_the_start_with_the_campaigns_bound(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """run_autotune hands the placement the FRF it measured, the start, the campaign's bound, its placement
    settings and epsilon (here 0.3 dB, not the placement's default 0.5 dB), the refinement's fp / fz rule and its
    gate; a loop shaped for the disturbance only when the feedforward is tuned before the refinement."""
    seen: list[tuple[tuple[object, ...], dict[str, object]]] = []

    def record(*args: object, **kwargs: object) -> Placement:
        seen.append((args, kwargs))
        raise FrfError("recorded")

    monkeypatch.setattr(autotune, "place_controller", record)
    for feedforward in (False, True):
        seen.clear()
        settings = _campaign(2, feedforward=feedforward)
        run_autotune(ScriptedRig(HEAVY), settings)
        ((args, kwargs),) = seen
        assert args[0] is HEAVY and args[1] == PID and args[2] == SensitivityBound(9.5)
        admit = kwargs.pop("admit")
        assert settings.placement.for_disturbance and kwargs == {
            "epsilon_db": EPS,
            "filter_ratio_max": settings.autotune.notch_ratio_max,
        }
        assert args[3] == replace(settings.placement, for_disturbance=feedforward)
        # the shaping filters are admitted by autotune's own gate: the start passes it, a loop 100x stiffer does not
        assert callable(admit) and admit(PID, HEAVY) and not admit(replace(PID, kp=100.0 * PID.kp), HEAVY)


# --- the refinement's box and damping rows on problems their rules must bind ---


def _box_problem(
    notches: tuple[Notch, ...], lowpass: LowPass, names: tuple[str, ...], pull: dict[str, float]
) -> StepProblem:
    """A separable model ``|x - x0|^2 / 2`` in relative coordinates of ``names``, ``x0`` the relative ``pull`` of
    each (0 where not given); COARSE (``|S|`` far below its limit), radius 0.4, 10 kHz."""
    p = ControllerParams(kp=1e5, fd_hz=10.0, fi_hz=2.0, lowpass=lowpass, notches=notches, ts_s=TS)
    rho = p.feedback_vector(names)
    grad = -C_SCALE * np.array([pull.get(n, 0.0) for n in names]) / rho
    return StepProblem(
        p, names, grad, C_SCALE * np.diag(1.0 / rho**2), COARSE, np.full(len(COARSE.f_hz), 50.0), 0.4, (),
        1.1, 0.08,
    )  # fmt: skip


def test_step_keeps_the_lowpass_between_its_box_edges() -> None:
    """``lp_f_hz`` 2000 Hz pulled up 30 % stops at 0.45 Nyquist = 2250 Hz (10 kHz); ``lp_zeta`` 0.12 pulled down
    30 % stops at 0.1."""
    pr = _box_problem((), LowPass(2000.0, 0.12), ("lp_f_hz", "lp_zeta"), {"lp_f_hz": 0.3, "lp_zeta": -0.3})
    sol = refine_step(pr, bound_check=lambda q: "")
    assert sol.params is not None and sol.params.lowpass is not None
    assert sol.params.lowpass.f_hz == pytest.approx(2250.0, rel=1e-9)
    assert sol.params.lowpass.zeta == pytest.approx(0.1, rel=1e-9)


def test_step_holds_the_damping_rule_of_the_notch_whose_dampings_are_refined() -> None:
    """Two notches, the second's dampings refined alone (``zeta_z`` 0.1, ``zeta_p`` 0.11, pulled up and down 30 %):
    its step ends on ``zeta_z = zeta_p`` as in the one-notch case, the first notch untouched."""
    first, second = Notch(300.0, 0.02, 300.0, 0.2), Notch(1000.0, 0.1, 1000.0, 0.11)
    names = ("notch2.zeta_z", "notch2.zeta_p")
    pr = _box_problem((first, second), LowPass(2000.0, 0.7), names, {names[0]: 0.3, names[1]: -0.3})
    sol = refine_step(pr, bound_check=lambda q: "")
    assert sol.params is not None
    a, b, x0 = np.array([-0.1, 0.11]), -0.01, np.array([0.3, -0.3])
    x = x0 + a * (b - a @ x0) / (a @ a)
    n1, n2 = sol.params.notches
    assert n1 == first
    assert n2.zeta_z == pytest.approx(0.1 * (1 + x[0]), rel=1e-6) and n2.zeta_z == pytest.approx(n2.zeta_p, rel=1e-9)


def test_a_zero_damping_refined_without_its_pole_damping_has_no_damping_rule() -> None:
    """``zeta_z`` alone (0.1, ``zeta_p`` 0.11 kept) pulled up 30 %: the rule needs both, so none binds and the step is
    the full 30 %."""
    pr = _box_problem(
        (Notch(1000.0, 0.1, 1000.0, 0.11),), LowPass(2000.0, 0.7), ("notch1.zeta_z",), {"notch1.zeta_z": 0.3}
    )
    sol = refine_step(pr, bound_check=lambda q: "")
    assert sol.params is not None
    assert sol.params.notches[0].zeta_z == pytest.approx(0.13, rel=1e-6)


def test_step_keeps_the_height_of_a_filter_placed_above_one() -> None:
    """A filter placed with ``zeta_z / zeta_p`` = 1.5 (0.3 over 0.2) whose zero damping is pulled up 30 %: its own
    ratio is the ceiling, ``x_z <= x_p``, so the step is the projection of ``x0 = (0.3, 0)`` onto ``x_z = x_p``:
    both 15 % up."""
    names = ("notch1.zeta_z", "notch1.zeta_p")
    pr = _box_problem((Notch(1000.0, 0.3, 1000.0, 0.2),), LowPass(2000.0, 0.7), names, {names[0]: 0.3})
    sol = refine_step(pr, bound_check=lambda q: "")
    assert sol.params is not None
    n = sol.params.notches[0]
    assert n.zeta_z == pytest.approx(0.3 * 1.15, rel=1e-6) and n.zeta_p == pytest.approx(0.2 * 1.15, rel=1e-6)


# --- the placement autotune asks for ---


@pytest.mark.parametrize(("before", "for_disturbance"), [(0, False), (1, True), (4, True)])
def test_the_placement_is_shaped_for_the_disturbance_when_feedforward_comes_first(
    before: int, for_disturbance: bool
) -> None:
    """One feedforward iteration before the refinement is enough for the loop to be shaped for the disturbance
    (the scenario's setting kept); none, and it is shaped for bandwidth."""
    c = _campaign(2, autotune_settings=AutotuneSettings(feedforward_before=before), feedforward=True)
    assert c.placement.for_disturbance
    assert autotune.placement_settings(c).for_disturbance is for_disturbance


@pytest.mark.parametrize(
    ("measured", "debiased", "admitted"),
    [(HEAVY, LIGHT, False), (LIGHT, HEAVY, False), (HEAVY, HEAVY, True)],
)
def test_the_placement_admits_a_design_only_where_both_frfs_keep_the_margin(
    monkeypatch: pytest.MonkeyPatch, measured: FrequencyResponse, debiased: FrequencyResponse, admitted: bool
) -> None:
    """The placement's ``admit`` is the gate on the measured FRF and the design's debiased one: ``S_b`` 0.01 dB
    too low for the light body's max |S| (and 1.5 dB above the heavy one's), a design is refused wherever the light
    body is one of the two."""
    seen: dict[str, object] = {}
    placed = Placement(RigidBody(10.0, 6.0, 60.0, 0.0), (), (), LoopDesign(PID, 0.0, 0.0, 50.0))

    def place(*args: object, **kwargs: object) -> Placement:
        seen.update(kwargs)
        return placed

    monkeypatch.setattr(autotune, "place_controller", place)
    campaign = _campaign(2, sb_db=M_LIGHT + MARGIN - 0.01)
    assert autotune.autotune_placement(measured, PID, campaign) is placed
    admit = seen["admit"]
    assert callable(admit)
    assert admit(PID, debiased) is admitted


def test_summary_names_the_shaping_filters_apart_from_the_notches() -> None:
    """One notch on a mode (417.3 Hz) and one shaping filter (120 Hz, the last notch): each named in its place."""
    shaped = replace(NOTCHED, notches=(*NOTCHED.notches, Notch(120.0, 0.05, 130.0, 0.5)))
    found = (Resonance(417.3, 0.01, 20.0, 9.0, 0.99, 4, True),)
    pl = Placement(RigidBody(10.0, 6.0, 60.0, 0.0), found, (0,), LoopDesign(shaped, 0.0, 0.0, 50.0, 1))
    res = replace(_result(pl, {}, (2e-12, 3e-13, 1.5e-13)), placed=shaped)
    assert res.summary().startswith(
        "FRF: rigid body 10 kg, 1 resonances (1 trusted); placed notches at 417.3 Hz, shaping filters at 120.0 Hz, "
        "low-pass 200.0 Hz; "
    )


def test_the_step_leaves_the_lowpass_and_the_dampings_where_told(scripted: Scripted) -> None:
    """``tune_lowpass`` and ``tune_dampings`` off: the step problem refines ``kp, fd, fi`` and the notch's
    frequencies, not the low-pass nor the dampings."""
    scripted.placed, scripted.debiased = NOTCHED, None
    settings = AutotuneSettings(tune_lowpass=False, tune_dampings=False)
    run_autotune(ScriptedRig(HEAVY), _campaign(2, autotune_settings=settings))
    (pr,) = scripted.problems
    assert pr.names == ("kp", "fd_hz", "fi_hz", "notch1.fz_hz", "notch1.fp_hz")


def test_summary_of_a_placement_without_a_notch_on_a_mode_says_so() -> None:
    """Two shaping filters and no notch on a mode: "placed no notch", then the filters."""
    shaped = replace(PID, notches=(Notch(70.0, 0.05, 77.0, 0.5), Notch(390.0, 0.1, 360.0, 0.1)))
    pl = Placement(RigidBody(10.0, 6.0, 60.0, 0.0), (), (), LoopDesign(shaped, 0.0, 0.0, 50.0, 2))
    res = replace(_result(pl, {}, (2e-12, 3e-13, 1.5e-13)), placed=shaped)
    assert res.summary().startswith(
        "FRF: rigid body 10 kg, 0 resonances (0 trusted); placed no notch, shaping filters at 70.0, 390.0 Hz, "
        "low-pass 200.0 Hz; "
    )

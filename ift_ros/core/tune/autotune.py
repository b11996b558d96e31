"""Autotune: from a safe, low-bandwidth start on an unknown stage to a tuned controller, feedback and feedforward.

One campaign against an :class:`~ift_ros.core.emulate.rig.ExperimentRig` (the tuner never reads the plant):

1. the plant FRF, measured under the controller in force, and one experiment for the start's ``J_e``;
2. the placement (:func:`~ift_ros.core.tune.placement.place_controller`): rigid-body line, resonances with their
   confidence, a notch per resonance that limits the loop, the low-pass and ``kp, fd, fi`` shaped on the FRF; the
   acceleration feedforward starts at the FRF's rigid-body mass when the start has no feedforward;
3. the feedforward (``feedforward_before`` iterations of paper 2, :func:`~ift_ros.core.tune.ff_tuning.
   feedforward_update`) of :func:`feedforward_gains`: ``ff_acc, ff_vel, ff_jerk`` and, on a fourth-order
   reference, ``ff_snap``;
4. the refinement: constrained IFT (paper 1) of ``kp, fd_hz, fi_hz``, the low-pass's ``lp_f_hz`` and ``lp_zeta``,
   and each placed filter's ``fz_hz``, ``fp_hz``, ``zeta_z`` and ``zeta_p``, as a trust-region method
   (:func:`refine_step`);
5. the feedforward again (``feedforward_after`` iterations), for the refined loop.

Why the feedforward comes before the refinement: on a stage with modes and delay the error the reference causes
dwarfs the disturbance's (on ``modal_stage_low_mode`` 99 % of the placed loop's ``J_e``: the delay's ``m T j_r``
and the modes' compliance times ``s_r``, which only ``ff_jerk`` and ``ff_snap`` remove). A refinement on that error
would shape the loop for a reference error the feedforward is about to remove; after the feedforward it shapes the
loop for the disturbance. The error is linear in the feedforward (paper 2), so a few Gauss-Newton steps converge;
the ones after the refinement follow the loop's change. Every set a feedforward step proposes passes the same gate
as the refinement's before it is applied (it leaves the loop as it is, so the gate's verdict is the loop's).

Every controller applied passes the gate on the measured FRF (:func:`~ift_ros.core.tune.safety.check_controller`)
and keeps ``|S|_dB <= S_b - margin`` on it, and on the FRF with its narrow resonances fitted through the Welch
kernel (:func:`~ift_ros.core.identify.resonances.debiased_frf`), which the refinement's constraints use; a step the
data cannot support is refused with its reason and the campaign ends at the last safe controller.

The refinement's step rule
--------------------------
Paper 1 takes Gauss-Newton steps ``gamma H^-1 dJ/drho`` (eq. 9) with a step size refined on violation (remark 3).
With noisy data a rule that halves ``gamma`` whenever the measured ``J_e`` rises freezes the parameters early:
half the rises are noise. Here the step is the minimiser of the Gauss-Newton model ``dJ^T d + d^T H d / 2``
(eqs. 10-11) inside a trust region ``|d_j / rho_j| <= Delta`` and under the constraints, and it is judged against
the noise of ``J_e`` itself: experiments I and III of each triple run the same controller with independent
disturbances, so ``J_I - J_III`` measures that noise at no extra cost. The ``J_e`` of a candidate (the mean of
its I and III) is compared with the best so far; a rise larger than ``noise_sigmas`` standard deviations of the
difference sends the stage back to the best set and halves ``Delta``; a fall that large from a step that reached
the region's edge doubles it; anything within the noise is kept (its ``J_e`` is as good as the data can tell).
The campaign stops when ``Delta`` falls below ``trust_radius_min``.

The constraints of the step subproblem (SLSQP on the model):

* ``|S|_dB <= S_b - margin`` at every measured FRF point (paper 1 eq. 3 on the FRF, as a hard constraint
  instead of the penalty ``alpha J_g`` of eq. 7);
* each notch stays a notch: ``1 / r <= fp / fz <= r`` (``notch_ratio_max``) and ``DEPTH_LO zeta_p <= zeta_z <=
  zeta_p`` (:data:`~ift_ros.core.tune.shaping.DEPTH_LO`), both linear in the step;
* the low-pass and the filters' dampings stay in the placement's box (:func:`refinement_box`): the structure the
  placement chose is refined, not left;
* each notch stays on its resonance: ``|fz / fz_placed - 1| <= notch_travel`` (the placement found it within
  the FRF's resolution; a gradient step from noisy data must not walk it away).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np

from ift_ros.core.declare import check_declared, setting
from ift_ros.core.emulate.rig import ExperimentRig
from ift_ros.core.emulate.trace import Trace
from ift_ros.core.identify.between_points import between_points, with_between_points
from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.model.controllers import FEEDFORWARD_NAMES, ControllerParams, realise
from ift_ros.core.model.loop_response import FeedbackResponse
from ift_ros.core.model.lti import FloatArray
from ift_ros.core.model.trajectories import JerkProfile
from ift_ros.core.tune.ff_tuning import REGRESSORS, FeedforwardSettings, check_feedforward_reference, feedforward_update
from ift_ros.core.tune.ift import FeedbackSettings, SensitivityBound, ift_gradient
from ift_ros.core.tune.modes import CampaignMode
from ift_ros.core.tune.placement import Placement, PlacementSettings, lowpass_box, place_controller
from ift_ros.core.tune.safety import check_controller
from ift_ros.core.tune.screened_margin import ScreenedMargin
from ift_ros.core.tune.shaping import DEPTH_LO, ZETA_P
from ift_ros.core.tune.tuning import CampaignOutcome, CampaignResult, TuningStep, window_mask
from ift_ros.errors import CampaignCancelledError, FrfError, IftRosError, InvalidParameterError, TuningError


class AutotuneCampaign(Protocol):
    """What :func:`run_autotune` reads of a campaign's settings (:class:`~ift_ros.core.tune.campaign.CampaignSettings`
    has them; they hold :class:`AutotuneSettings`, so this module does not import theirs)."""

    @property
    def iterations(self) -> int: ...
    @property
    def first_experiment_id(self) -> int: ...
    @property
    def feedback(self) -> FeedbackSettings: ...
    @property
    def feedforward(self) -> FeedforwardSettings: ...
    @property
    def placement(self) -> PlacementSettings: ...
    @property
    def autotune(self) -> AutotuneSettings: ...


AUTOTUNE_MODE = CampaignMode.AUTOTUNE.value


@dataclass(frozen=True)
class AutotuneSettings:
    """How autotune refines (a campaign's ``autotune`` settings, :class:`~ift_ros.core.tune.campaign.CampaignSettings`;
    the bound, epsilon and cost window are its ``feedback`` settings, the placement its ``placement`` settings, the
    number of refinement iterations its ``iterations``).

    Attributes
    ----------
    trust_radius0 : float
        Initial trust region, a relative step ``|d_j / rho_j|``.
    trust_radius_max, trust_radius_min : float
        Its ceiling, and the floor below which the campaign stops.
    noise_sigmas : float
        A ``J_e`` difference counts when it exceeds this many standard deviations of its noise.
    notch_ratio_max : float
        ``fp / fz`` of a notch stays within ``[1 / r, r]``.
    notch_travel : float
        ``fz`` of a notch stays within this fraction of its placed frequency.
    tune_notches : bool
        Refine the notches' frequencies beside ``kp, fd_hz, fi_hz`` (``False``: no notch parameter).
    tune_dampings : bool
        With ``tune_notches``, refine each notch's ``zeta_z`` and ``zeta_p`` too.
    tune_lowpass : bool
        Refine the low-pass's ``lp_f_hz`` and ``lp_zeta``.
    feedforward_before, feedforward_after : int
        Feedforward iterations (one experiment each) between the placement and the refinement, and after it; both
        0 keeps the start's feedforward.
    feedforward_regressor : {"exact", "paper"}
        The feedforward parts' ``psi`` (:class:`~ift_ros.core.tune.ff_tuning.FeedforwardSettings`): exact with the
        feedforward applied by default, which a loop shaped for the disturbance needs (its ``|F/C|`` is large).
    """

    trust_radius0: float = setting(0.15, lo=1e-4, hi=1.0, description="initial trust region, a relative step")
    trust_radius_max: float = setting(0.4, lo=1e-4, hi=1.0, description="the trust region's ceiling (>= the start)")
    trust_radius_min: float = setting(
        0.01, lo=1e-6, hi=1.0, description="the trust region's floor, below which the campaign stops (<= the start)"
    )
    noise_sigmas: float = setting(
        2.0, lo=0.0, hi=10.0, description="standard deviations of its noise a J_e difference must exceed"
    )
    notch_ratio_max: float = setting(1.1, lo=1.0, hi=2.0, description="fp / fz of a notch stays within [1/r, r]")
    notch_travel: float = setting(
        0.08, lo=0.0, hi=0.5, description="fz of a notch stays within this fraction of its placed frequency"
    )
    tune_notches: bool = setting(True, description="refine the notches' frequencies beside kp, fd_hz, fi_hz")
    tune_dampings: bool = setting(True, description="with tune_notches, refine each notch's zeta_z and zeta_p too")
    tune_lowpass: bool = setting(True, description="refine the low-pass's lp_f_hz and lp_zeta")
    feedforward_before: int = setting(
        4, lo=0, hi=50, description="feedforward iterations between the placement and the feedback refinement"
    )
    feedforward_after: int = setting(2, lo=0, hi=50, description="feedforward iterations after the refinement")
    feedforward_regressor: str = setting(
        "exact", choices=REGRESSORS, description="the feedforward parts' psi: exact with F applied, or paper 2's"
    )

    def __post_init__(self) -> None:
        check_declared(self)
        if not self.trust_radius_min <= self.trust_radius0 <= self.trust_radius_max:
            raise InvalidParameterError(
                "trust_radius0",
                self.trust_radius0,
                f"must lie in [trust_radius_min, trust_radius_max] = [{self.trust_radius_min:g}, "
                f"{self.trust_radius_max:g}]",
            )


def feedforward_gains(trajectory: JerkProfile) -> tuple[str, ...]:
    """The feedforward gains autotune tunes on ``trajectory``: ``ff_acc, ff_vel, ff_jerk``, and ``ff_snap`` when the
    reference is fourth order (a third-order one has no snap to excite it,
    :func:`~ift_ros.core.tune.ff_tuning.check_feedforward_reference`)."""
    names = ("ff_acc", "ff_vel", "ff_jerk")
    with_snap = (*names, "ff_snap")
    try:
        return check_feedforward_reference(with_snap, trajectory)
    except InvalidParameterError:
        return names


def rho_named(params: ControllerParams, names: tuple[str, ...]) -> FloatArray:
    """The values of ``names`` in ``params``, feedforward gains and feedback parameters alike, shape (len(names),)."""
    ff = set(FEEDFORWARD_NAMES)
    fb = tuple(n for n in names if n not in ff)
    values = dict(zip(fb, params.feedback_vector(fb), strict=True)) if fb else {}
    values.update((n, float(getattr(params, n))) for n in names if n in ff)
    return np.array([values[n] for n in names], dtype=float)


def refined_names(
    n_notches: int, *, tune_notches: bool = True, tune_dampings: bool = False, tune_lowpass: bool = False
) -> tuple[str, ...]:
    """The refined rho: ``kp, fd_hz, fi_hz``, (``tune_lowpass``) ``lp_f_hz, lp_zeta``, and (``tune_notches``) each
    notch's ``fz_hz``, ``fp_hz`` and (``tune_dampings``) ``zeta_z``, ``zeta_p``."""
    per = ("fz_hz", "fp_hz", *(("zeta_z", "zeta_p") if tune_dampings else ())) if tune_notches else ()
    lp = ("lp_f_hz", "lp_zeta") if tune_lowpass else ()
    return ("kp", "fd_hz", "fi_hz", *lp, *(f"notch{i + 1}.{k}" for i in range(n_notches) for k in per))


def refinement_box(names: tuple[str, ...], nyq_hz: float) -> tuple[FloatArray, FloatArray]:
    """The bounds the refinement keeps each of ``names`` within, shape (m,) each: the placement's low-pass
    (:func:`~ift_ros.core.tune.placement.lowpass_box`) and filters' pole damping
    (:data:`~ift_ros.core.tune.shaping.ZETA_P`), ``zeta_z`` from ``DEPTH_LO`` times the lowest ``zeta_p`` to the
    highest; ``kp``, ``fd_hz``, ``fi_hz`` and the filters' frequencies are unbounded here (the trust region, the
    ratio and the travel hold them)."""
    (lp_lo, z_lo), (lp_hi, z_hi) = lowpass_box(nyq_hz)
    box = {
        "lp_f_hz": (lp_lo, lp_hi),
        "lp_zeta": (z_lo, z_hi),
        "zeta_p": ZETA_P,
        "zeta_z": (DEPTH_LO * ZETA_P[0], ZETA_P[1]),
    }
    pairs = [box.get(n.rsplit(".", 1)[-1], (-math.inf, math.inf)) for n in names]
    return np.array([p[0] for p in pairs], dtype=float), np.array([p[1] for p in pairs], dtype=float)


@dataclass(frozen=True)
class StepProblem:
    """The trust-region subproblem of one refinement step (see the module docstring).

    Attributes
    ----------
    params : ControllerParams
        The centre (the best set so far).
    names : tuple of str
    gradient : ndarray, shape (m,)
        ``dJ_e / drho`` at the centre, m^2 per unit.
    hessian : ndarray, shape (m, m)
        Gauss-Newton ``H_e`` there.
    frf : FrequencyResponse
    limit_db : ndarray, shape (M,)
        ``S_b - margin`` at the FRF's points (dB).
    radius : float
        ``Delta``.
    placed_fz_hz : tuple of float
        The notches' placed zero frequencies.
    """

    params: ControllerParams
    names: tuple[str, ...]
    gradient: FloatArray
    hessian: FloatArray
    frf: FrequencyResponse
    limit_db: FloatArray
    radius: float
    placed_fz_hz: tuple[float, ...]
    notch_ratio_max: float
    notch_travel: float


@dataclass(frozen=True)
class StepSolution:
    """The subproblem's answer: the candidate (or None), its predicted decrease (m^2), and whether it reached the
    trust region's edge."""

    params: ControllerParams | None
    rho: FloatArray
    predicted_decrease: float
    on_edge: bool
    note: str


def _s_db(params: ControllerParams, frf: FrequencyResponse) -> FloatArray:
    return np.asarray(-20.0 * np.log10(np.abs(1.0 + realise(params).response(frf.f_hz) * frf.response)))


def _at_most(m: int, j_num: int, num: float, c: float, j_den: int, den: float) -> FloatArray:
    """``num (1 + x[j_num]) <= c den (1 + x[j_den])`` as the row ``(a, b)`` of ``a . x + b >= 0``, shape (m + 1,)."""
    row = np.zeros(m + 1)
    row[j_den], row[j_num], row[m] = c * den, -num, c * den - num
    return row


def refine_step(problem: StepProblem, *, bound_check: Callable[[ControllerParams], str]) -> StepSolution:
    """Solve the trust-region subproblem (the module docstring) and return a candidate the gate accepts.

    ``bound_check(params)`` returns ``""`` when the gate accepts ``params``, else the reason. A solution the gate
    refuses is shortened (halves, four times) before the step is given up.
    """
    import scipy.optimize as opt

    pr = problem
    rho = pr.params.feedback_vector(pr.names)
    d = np.abs(rho)
    # in relative coordinates x = d_rho / rho, scaled to order 1 (SLSQP's tolerances are absolute)
    scale = float(np.max(np.abs(pr.gradient * d))) or 1.0
    g = pr.gradient * d / scale
    h = pr.hessian * np.outer(d, d) / scale
    m = len(rho)
    lo = np.full(m, -pr.radius)
    hi = np.full(m, pr.radius)
    lin_a: list[FloatArray] = []
    for i, fz0 in enumerate(pr.placed_fz_hz):
        jz, jp = pr.names.index(f"notch{i + 1}.fz_hz"), pr.names.index(f"notch{i + 1}.fp_hz")
        fz, fp = rho[jz], rho[jp]
        # |fz (1 + x_z) / fz0 - 1| <= travel: bounds on x_z
        lo[jz] = max(lo[jz], (fz0 * (1.0 - pr.notch_travel)) / fz - 1.0)
        hi[jz] = min(hi[jz], (fz0 * (1.0 + pr.notch_travel)) / fz - 1.0)
        # fp (1 + x_p) <= r fz (1 + x_z) and fz (1 + x_z) <= r fp (1 + x_p)
        r = pr.notch_ratio_max
        lin_a += [_at_most(m, jp, fp, r, jz, fz), _at_most(m, jz, fz, r, jp, fp)]
    for i in range(len(pr.params.notches)):
        key = f"notch{i + 1}."
        if key + "zeta_z" not in pr.names or key + "zeta_p" not in pr.names:
            continue
        jz, jp = pr.names.index(key + "zeta_z"), pr.names.index(key + "zeta_p")
        zz, zp = rho[jz], rho[jp]
        # d_lo zp (1 + x_p) <= zz (1 + x_z) <= d_hi zp (1 + x_p), [d_lo, d_hi] the depth range [DEPTH_LO, 1]
        # widened to the notch's own depth where the placement left it outside (no further out)
        d_lo, d_hi = min(DEPTH_LO, zz / zp), max(1.0, zz / zp)
        lin_a += [_at_most(m, jz, zz, d_hi, jp, zp), _at_most(m, jp, d_lo * zp, 1.0, jz, zz)]
    box_lo, box_hi = refinement_box(pr.names, 0.5 / pr.params.ts_s)
    lo = np.maximum(lo, box_lo / rho - 1.0)
    hi = np.minimum(hi, box_hi / rho - 1.0)
    lo = np.minimum(lo, 0.0)
    hi = np.maximum(hi, 0.0)

    def at(x: FloatArray) -> ControllerParams | None:
        try:
            return pr.params.with_feedback_vector(pr.names, rho * (1.0 + x))
        except IftRosError:
            return None

    def model(x: FloatArray) -> float:
        return float(g @ x + 0.5 * x @ h @ x)

    def model_grad(x: FloatArray) -> FloatArray:
        return np.asarray(g + h @ x)

    # |S| and its gradient in closed form on the FRF; only the candidates tried below are validated
    loop = FeedbackResponse(pr.params, pr.names, pr.frf.f_hz)
    memo: list[tuple[bytes, tuple[FloatArray, FloatArray] | None]] = []

    def sens(x: FloatArray) -> tuple[FloatArray, FloatArray] | None:
        key = np.asarray(x, dtype=float).tobytes()
        if not memo or memo[0][0] != key:
            r = rho * (1.0 + x)
            out = None
            if loop.admissible(r):
                sd, ds = loop.sensitivity_db(r, pr.frf.response)
                out = (sd, ds * rho[:, None])
            memo[:] = [(key, out)]
        return memo[0][1]

    def s_margin(x: FloatArray) -> FloatArray:
        q = sens(x)
        return np.full(len(pr.frf.f_hz), -1e3) if q is None else np.asarray(pr.limit_db - q[0])

    def s_margin_jac(x: FloatArray) -> FloatArray:
        q = sens(x)
        return np.zeros((len(pr.frf.f_hz), m)) if q is None else np.asarray(-q[1].T)

    screen = ScreenedMargin(lambda x: (s_margin(x), s_margin_jac(x)), np.zeros(m), lb=0.0)
    while True:  # solved again when a point left out of the |S| constraint is violated at the answer
        cons: list[opt.NonlinearConstraint | opt.LinearConstraint] = [screen.constraint()]
        if lin_a:
            a = np.array(lin_a)
            cons.append(opt.LinearConstraint(a[:, :m], -a[:, m], np.inf))
        res = opt.minimize(
            model,
            np.zeros(m),
            jac=model_grad,
            method="SLSQP",
            bounds=opt.Bounds(lo, hi),
            constraints=cons,
            options={"maxiter": 100, "ftol": 1e-12},
        )
        if not screen.widen(np.asarray(res.x, dtype=float)):
            break
    x = np.clip(np.asarray(res.x, dtype=float), lo, hi)
    if model(x) >= 0.0:
        return StepSolution(None, rho, 0.0, False, "the model predicts no decrease inside the constraints")
    last = ""
    for frac in (1.0, 0.5, 0.25, 0.125, 0.0625):
        xs = frac * x
        q = at(xs)
        if q is None:
            last = "the step leaves the controller's valid range"
            continue
        reason = bound_check(q)
        if not reason:
            edge = bool(np.any(np.abs(xs) >= 0.98 * pr.radius))
            note = "step" if frac == 1.0 else f"shortened to {frac:g} of the step ({last})"
            return StepSolution(q, rho * (1.0 + xs), -model(xs) * scale, edge, note)
        last = reason
    return StepSolution(None, rho, 0.0, False, f"no step the gate accepts: {last}")


def gate_candidate(
    params: ControllerParams,
    measured: FrequencyResponse,
    debiased: FrequencyResponse | None = None,
    *,
    bound: SensitivityBound,
    epsilon_db: float,
    margin_db: float,
) -> str:
    """The gate every controller autotune applies passes: ``""`` when it accepts ``params``, else the reason.

    On the measured FRF and then on the debiased one (:func:`~ift_ros.core.identify.resonances.debiased_frf`; skipped
    when None or the measured one itself), in that order, the first refusal wins: the safety gate
    (:func:`~ift_ros.core.tune.safety.check_controller`: certainly stable, ``g <= epsilon_db``), then
    ``|S|_dB <= S_b - margin_db`` at every point (to 1e-9 dB), then ``|S|_dB <= S_b + epsilon_db`` between its points
    (:func:`between_points`): a loop whose ``|S|`` peaks sharply between two of the FRF's frequencies (a lightly
    damped closed-loop pole, which the points alone cannot see) is refused there by the safety promise itself, the
    interpolated plant being less sure than a measured point. A refusal on the debiased FRF names it.
    """
    judged = [(measured, "the measured FRF")]
    if debiased is not None and debiased is not measured:
        judged.append((debiased, "the FRF with its narrow resonances fitted"))
    for data, name in judged:
        verdict = check_controller(params, data, bound=bound, epsilon_db=epsilon_db)
        if not verdict.safe:
            return verdict.reason if data is measured else f"{verdict.reason} (on {name})"
        over = float(np.max(_s_db(params, data) - (bound.at(data.f_hz) - margin_db)))
        if over > 1e-9:
            return f"|S| exceeds S_b - margin on {name} by {over:.3f} dB"
        fm, pm = between_points(data)
        s_mid = -20.0 * np.log10(np.abs(1.0 + realise(params).response(fm) * pm))
        g_mid = s_mid - bound.at(fm)
        k = int(np.argmax(g_mid))
        if g_mid[k] > epsilon_db:
            over_eps = float(g_mid[k] - epsilon_db)
            return f"|S| exceeds S_b + epsilon between the points of {name} by {over_eps:.3f} dB (at {fm[k]:.1f} Hz)"
    return ""


@dataclass(frozen=True)
class CandidateVerdict:
    """Whether a measured candidate replaces the best set, the next trust radius, and why."""

    keep: bool
    radius: float
    note: str


def judge_candidate(
    j_best: float, j_cand: float, sigma_rel: float, radius: float, on_edge: bool, settings: AutotuneSettings
) -> CandidateVerdict:
    """The step rule of the module docstring, on the measured ``J_e`` of the best set and of the candidate (m^2,
    each the mean of two experiments) and the relative noise ``sigma_rel`` of one experiment's ``J_e``.

    The difference of two such means has the standard deviation ``sigma_rel * J`` (each mean has the variance
    ``(sigma_rel J)^2 / 2``). A rise beyond ``noise_sigmas`` of it: back to the best set, radius halved; a fall
    beyond it from a step on the region's edge: kept, radius doubled (up to ``trust_radius_max``); anything
    within the noise: kept, radius unchanged.
    """
    sd = sigma_rel * 0.5 * (j_best + j_cand)
    change = j_best - j_cand
    k = settings.noise_sigmas
    z = abs(change) / sd if sd > 0 else math.inf
    if change < -k * sd:
        return CandidateVerdict(False, 0.5 * radius, f"J_e rose {z:.1f} sd: back to the best set, trust radius halved")
    if change > k * sd and on_edge:
        grown = min(2.0 * radius, settings.trust_radius_max)
        return CandidateVerdict(True, grown, f"J_e fell {z:.1f} sd: kept, trust radius {grown:.3g}")
    return CandidateVerdict(True, radius, f"J_e {'fell' if change > 0 else 'rose'} {z:.1f} sd: kept")


def _cost(trace: Trace, trajectory: JerkProfile, window: tuple[str, ...]) -> float:
    """``J_e = e^T e / 2N`` over ``window`` (paper 1 eq. 1), m^2."""
    e = trace.e_m[window_mask(trace, trajectory, window)]
    return float(e @ e) / (2.0 * len(e))


@dataclass(frozen=True)
class AutotuneResult:
    """A finished (or stopped) autotune campaign.

    Attributes
    ----------
    frf : FrequencyResponse or None
        Measured under the start.
    placement : Placement or None
        What was read off the FRF and designed (None when the placement failed).
    start, placed, final : ControllerParams
        The controller at each stage (``placed`` is ``start`` when the placement failed or was refused).
    cost_e_start, cost_e_placed, cost_e_final : float
        ``J_e`` (m^2) of each: one experiment for the start, the first feedforward experiment for the placed set
        (the mean of experiments I and III of the first triple when no feedforward is tuned before the
        refinement), the final experiment for the final one.
    s_max_db : dict of str to float
        ``max |S|`` on the measured FRF at each stage (``"start"``, ``"placed"``, ``"final"``), dB.
    steps : tuple of TuningStep
        The feedforward and refinement iterations in order (a refinement step's ``gamma`` holds the trust radius;
        a feedforward step's ``cost_e`` is its experiment's ``J_e`` on the campaign's window).
    applied : tuple of ControllerParams
        Every controller applied, in order.
    stopped : str
    outcome : CampaignOutcome
        ``REFUSED`` when the FRF gave no placement or the gate refused the placed set (nothing applied),
        ``CANCELLED`` on a cancel, else ``COMPLETED`` (every iteration ran, or the trust region reached its floor).
    """

    frf: FrequencyResponse | None
    placement: Placement | None
    start: ControllerParams
    placed: ControllerParams
    final: ControllerParams
    cost_e_start: float
    cost_e_placed: float
    cost_e_final: float
    s_max_db: dict[str, float]
    steps: tuple[TuningStep, ...]
    applied: tuple[ControllerParams, ...]
    stopped: str
    outcome: CampaignOutcome = CampaignOutcome.COMPLETED

    def summary(self) -> str:
        """The placement and the three stages in one line, for an answer or a log."""
        parts = []
        if self.placement is not None:
            pl, found = self.placement, self.placement.resonances
            trusted = sum(1 for r in found if r.trusted)
            n_shaping = len(pl.shaping_filters)
            on_modes = self.placed.notches[: len(self.placed.notches) - n_shaping]
            notches = ", ".join(f"{n.fz_hz:.1f}" for n in on_modes)
            shaping = ", ".join(f"{n.fz_hz:.1f}" for n in self.placed.notches[len(on_modes) :])
            lp = self.placed.lowpass
            parts.append(
                f"FRF: rigid body {pl.rigid.mass_kg:.4g} kg, {len(found)} resonances ({trusted} trusted); placed "
                + (f"notches at {notches} Hz" if notches else "no notch")
                + (f", shaping filters at {shaping} Hz" if shaping else "")
                + (f", low-pass {lp.f_hz:.1f} Hz" if lp is not None else "")
            )
        stages = [("start", self.cost_e_start), ("placed", self.cost_e_placed), ("final", self.cost_e_final)]
        parts.append("J_e " + ", ".join(f"{k} {v:.4g}" for k, v in stages if math.isfinite(v)) + " m^2")
        if self.s_max_db:
            parts.append("max|S| on the FRF " + ", ".join(f"{k} {v:.2f}" for k, v in self.s_max_db.items()) + " dB")
        return "; ".join(parts)

    def campaign_result(self) -> CampaignResult:
        """As a :class:`~ift_ros.core.tune.tuning.CampaignResult` of mode ``"autotune"`` (its ``initial`` is the
        start)."""
        return CampaignResult(
            AUTOTUNE_MODE, self.steps, self.start, self.final, self.stopped, self.cost_e_final, self.outcome
        )


@dataclass
class _State:
    next_id: int
    applied: list[ControllerParams] = field(default_factory=list)
    steps: list[TuningStep] = field(default_factory=list)


def placement_settings(campaign: AutotuneCampaign) -> PlacementSettings:
    """The placement autotune runs: ``campaign.placement``, shaped for the disturbance only when the feedforward
    is tuned before the refinement (shaped for the disturbance, a loop is soft below its crossover and leaves the
    reference's error to the feedforward)."""
    placing = campaign.placement
    return placing if campaign.autotune.feedforward_before > 0 else replace(placing, for_disturbance=False)


def autotune_placement(frf: FrequencyResponse, start: ControllerParams, campaign: AutotuneCampaign) -> Placement:
    """:func:`~ift_ros.core.tune.placement.place_controller` as autotune runs it on ``frf`` (measured with
    ``start`` in force): :func:`placement_settings`, and every shaped design admitted by :func:`gate_candidate`.

    Raises
    ------
    FrfError
        As :func:`~ift_ros.core.tune.placement.place_controller`.
    """
    placing, feedback = placement_settings(campaign), campaign.feedback
    bound, eps = feedback.bound, feedback.epsilon_db

    def admit(params: ControllerParams, debiased: FrequencyResponse) -> bool:
        return not gate_candidate(params, frf, debiased, bound=bound, epsilon_db=eps, margin_db=placing.margin_db)

    ratio = campaign.autotune.notch_ratio_max
    return place_controller(frf, start, bound, placing, epsilon_db=eps, filter_ratio_max=ratio, admit=admit)


def run_autotune(
    rig: ExperimentRig,
    campaign: AutotuneCampaign,
    *,
    on_step: Callable[[TuningStep], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> AutotuneResult:
    """Run an autotune campaign (the module docstring) and return what it did.

    ``campaign`` gives ``iterations`` (of the refinement), ``first_experiment_id``, the bound ``S_b``, ``epsilon``
    and the cost window (``feedback``), the placement (``placement``; the margin every applied controller keeps
    under ``S_b`` on the FRF is its ``margin_db``) and the refinement's rule (``autotune``). Cancelling works as in
    :func:`~ift_ros.core.tune.campaign.run_campaign`: ``should_stop()`` is asked before each experiment call, the
    rig may raise :class:`~ift_ros.errors.CampaignCancelledError`; the stage keeps the last applied set and
    the result says ``"cancelled ..."`` with ``cost_e_final`` NaN.
    """
    settings, placing, feedback = campaign.autotune, campaign.placement, campaign.feedback
    iterations = campaign.iterations
    st = _State(campaign.first_experiment_id)
    start = rig.current_controller()
    bound, eps, window = feedback.bound, feedback.epsilon_db, feedback.window
    traj = rig.trajectory
    nan = float("nan")
    frf: FrequencyResponse | None = None
    placement: Placement | None = None
    placed = current = start
    s_max: dict[str, float] = {}
    cost_start = cost_placed = nan

    def done(
        stopped: str, final: ControllerParams, cost_final: float, outcome: CampaignOutcome = CampaignOutcome.COMPLETED
    ) -> AutotuneResult:
        return AutotuneResult(
            frf, placement, start, placed, final, cost_start, cost_placed, cost_final, s_max,
            tuple(st.steps), tuple(st.applied), stopped, outcome,
        )  # fmt: skip

    def check_stop(where: str) -> None:
        if should_stop is not None and should_stop():
            raise CampaignCancelledError(f"cancelled {where}")

    def apply(params: ControllerParams) -> None:
        rig.apply_controller(params)
        st.applied.append(params)

    try:
        check_stop("before the FRF")
        frf = rig.identify_frf(experiment_id=st.next_id)
        st.next_id += 1
        s_max["start"] = float(np.max(_s_db(start, frf)))
        check_stop("before the start's experiment")
        cost_start = _cost(rig.run_experiment(experiment_id=st.next_id, kind="autotune_start"), traj, window)
        st.next_id += 1

        placing = placement_settings(campaign)
        try:
            placement = autotune_placement(frf, start, campaign)
        except FrfError as exc:
            why = f"stopped: no placement from the FRF ({exc})"
            return _final(rig, st, traj, window, done, why, start, outcome=CampaignOutcome.REFUSED)
        work = placement.frf if placement.frf is not None else frf
        # the refinement holds |S| between the FRF's points too, as the placement does (a step that moves a sharp
        # filter can raise a peak between two of them)
        work_steps = with_between_points(work)
        work_limit = bound.at(work_steps.f_hz) - placing.margin_db

        def gate(params: ControllerParams) -> str:
            return gate_candidate(params, frf, work, bound=bound, epsilon_db=eps, margin_db=placing.margin_db)

        candidate = placement.params
        tunes_feedforward = settings.feedforward_before + settings.feedforward_after > 0
        if tunes_feedforward and not start.feedforward_vector(FEEDFORWARD_NAMES).any():
            candidate = replace(candidate, ff_acc=placement.rigid.mass_kg)  # the FRF's mass, not zero
        reason = gate(candidate)
        if reason:
            why = f"stopped: the placed controller is refused ({reason})"
            return _final(rig, st, traj, window, done, why, start, outcome=CampaignOutcome.REFUSED)
        placed = current = candidate
        apply(placed)
        s_max["placed"] = float(np.max(_s_db(placed, frf)))
        ff_settings = replace(
            campaign.feedforward, parameters=feedforward_gains(traj), regressor=settings.feedforward_regressor
        )

        def feedforward_part(count: int, where: str) -> None:
            """``count`` feedforward iterations from ``current``, each step gated; stops at the first refusal."""
            nonlocal current, cost_placed
            for _ in range(count):
                check_stop(f"before feedforward iteration {len(st.steps)}")
                trace = rig.run_experiment(experiment_id=st.next_id, kind="feedforward")
                st.next_id += 1
                j_e = _cost(trace, traj, window)
                if math.isnan(cost_placed):
                    cost_placed = j_e
                try:
                    step, new = feedforward_update(current, trace, traj, ff_settings, iteration=len(st.steps))
                    reason = gate(new) if new != current else ""
                    why = f"refused: {reason}" if reason else ""
                except (TuningError, InvalidParameterError) as exc:
                    step, new, why = None, current, f"no feedforward step ({exc})"
                if why or step is None:
                    names_ff = ff_settings.parameters
                    rho = current.feedforward_vector(names_ff)
                    step = TuningStep(
                        iteration=len(st.steps), parameter_names=names_ff, rho=rho, rho_next=rho.copy(), cost=j_e,
                        cost_e=j_e, gradient=np.zeros(len(names_ff)), hessian=np.zeros((len(names_ff),) * 2),
                        accepted=False, note=f"{where}: {why}; the feedforward part ends",
                        experiment_ids=(trace.experiment_id,),
                    )  # fmt: skip
                else:
                    step = replace(step, cost_e=j_e, note=f"{where}: {step.note}")
                    if step.accepted and new != current:
                        current = new
                        apply(current)
                st.steps.append(step)
                if on_step is not None:
                    on_step(step)
                if not step.accepted:
                    break

        feedforward_part(settings.feedforward_before, "feedforward")
        names = refined_names(
            len(placed.notches),
            tune_notches=settings.tune_notches,
            tune_dampings=settings.tune_dampings,
            tune_lowpass=settings.tune_lowpass and placed.lowpass is not None,
        )
        placed_fz = tuple(n.fz_hz for n in placed.notches) if settings.tune_notches else ()
        radius = settings.trust_radius0
        best: tuple[ControllerParams, float, FloatArray, FloatArray] | None = None
        rel_noise: list[float] = []
        last_solution: StepSolution | None = None
        stopped = "completed"
        first = len(st.steps)
        for it in range(first, first + iterations):
            check_stop(f"before iteration {it}")
            tr_i, tr_ii, tr_iii = rig.run_ift_triple(first_experiment_id=st.next_id)
            ids = (st.next_id, st.next_id + 1, st.next_id + 2)
            st.next_id += 3
            mask = window_mask(tr_i, traj, window)
            grad = ift_gradient(current, tr_i, tr_ii, tr_iii, mask, names)
            j1, j3 = grad.cost_e, _cost(tr_iii, traj, window)
            j_cur = 0.5 * (j1 + j3)
            rel_noise.append((j1 - j3) / j_cur)
            sigma_rel = math.sqrt(float(np.mean(np.square(rel_noise))) / 2.0)  # of one experiment's J_e
            rho_cur = current.feedback_vector(names)
            if best is None:
                cost_placed = j_cur if math.isnan(cost_placed) else cost_placed
                best = (current, j_cur, grad.gradient, grad.hessian)
                note = "placed set measured"
            else:
                on_edge = last_solution is not None and last_solution.on_edge
                verdict = judge_candidate(best[1], j_cur, sigma_rel, radius, on_edge, settings)
                radius, note = verdict.radius, verdict.note
                if verdict.keep:
                    best = (current, j_cur, grad.gradient, grad.hessian)
                else:
                    current = best[0]
                    apply(current)
            assert best is not None
            rho_next = best[0].feedback_vector(names)
            accepted = False
            if radius < settings.trust_radius_min:
                stopped = (
                    f"stopped at iteration {it}: trust radius {radius:.3g} < {settings.trust_radius_min:g} "
                    "(the data cannot support a smaller step)"
                )
            elif it < first + iterations - 1:
                problem = StepProblem(
                    best[0], names, best[2], best[3], work_steps, work_limit, radius, placed_fz,
                    settings.notch_ratio_max, settings.notch_travel,
                )  # fmt: skip
                last_solution = refine_step(problem, bound_check=gate)
                note += f"; {last_solution.note}"
                if last_solution.params is None:
                    radius *= 0.5
                elif last_solution.params != current:
                    rho_next = last_solution.rho
                    current = last_solution.params
                    apply(current)
                    accepted = True
            step = TuningStep(
                iteration=it,
                parameter_names=names,
                rho=rho_cur,
                rho_next=np.asarray(rho_next, dtype=float).copy(),
                cost=j_cur,
                cost_e=j_cur,
                gradient=grad.gradient,
                hessian=grad.hessian,
                g_db=float(np.max(_s_db(current, frf) - bound.at(frf.f_hz))),  # current is the best set or the step
                gamma=radius,
                accepted=accepted,
                note=note,
                experiment_ids=ids,
                extra={"cost_e_iii": j3, "noise_rel": sigma_rel},
            )
            st.steps.append(step)
            if on_step is not None:
                on_step(step)
            if stopped != "completed":
                break
        # every candidate applied was measured and judged (none is designed after the last triple): current is
        # the best set
        feedforward_part(settings.feedforward_after, "feedforward after the refinement")
        return _final(rig, st, traj, window, done, stopped, current, s_max=s_max, frf=frf)
    except CampaignCancelledError:
        return done(
            f"cancelled after {len(st.steps)} iterations", rig.current_controller(), nan, CampaignOutcome.CANCELLED
        )


def _final(
    rig: ExperimentRig,
    st: _State,
    traj: JerkProfile,
    window: tuple[str, ...],
    done: Callable[[str, ControllerParams, float, CampaignOutcome], AutotuneResult],
    stopped: str,
    final: ControllerParams,
    *,
    s_max: dict[str, float] | None = None,
    frf: FrequencyResponse | None = None,
    outcome: CampaignOutcome = CampaignOutcome.COMPLETED,
) -> AutotuneResult:
    """The final experiment at ``final`` and the result."""
    if s_max is not None and frf is not None:
        s_max["final"] = float(np.max(_s_db(final, frf)))
    trace = rig.run_experiment(experiment_id=st.next_id, kind="final")
    return done(stopped, final, _cost(trace, traj, window), outcome)

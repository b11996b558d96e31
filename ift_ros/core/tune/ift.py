"""Constrained Iterative Feedback Tuning of ``C_fb`` (paper 1, sections 2.2-2.4).

``rho = [kp, fd_hz, fi_hz]`` (paper 1) by default; ``FeedbackSettings.parameters`` may add the low-pass's and the
notches' parameters (:func:`~ift_ros.core.model.controllers.feedback_names`).

One iteration uses three experiments at ``rho_i``: I (``u_aux = 0``),
II (``u_aux = e_I``) and III (``u_aux = 0``), and the plant FRF measured once per campaign. The update is pure:
it sees only traces, the (known) controller and the *measured* FRF — never the plant.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ift_ros.core.declare import BOUND, check_declared, setting
from ift_ros.core.emulate.trace import Trace
from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.identify.stability import loop_stability_and_response
from ift_ros.core.model.controllers import (
    FEEDBACK_RHO_NAMES,
    ControllerParams,
    feedback_gradient_filters,
    feedback_names,
    filter_bank,
    realise,
)
from ift_ros.core.model.lti import BoolArray, ComplexArray, FloatArray
from ift_ros.core.model.trajectories import JerkProfile
from ift_ros.core.tune.tuning import StepOutcome, TuningStep, window_mask
from ift_ros.errors import IftRosError, InvalidParameterError, UnsafeControllerError


@dataclass(frozen=True)
class SensitivityBound:
    """``S_b(f)`` in dB: a constant, or piecewise linear in log frequency through ``(f_hz, sb_db)`` points.

    A curve is kept a curve everywhere it travels (scenario, request, controller gate, bag): :meth:`plain` and
    :meth:`parse` are its one written form, :meth:`curve_arrays` its form as two arrays in messages and parameters.
    """

    sb_db: float | tuple[tuple[float, float], ...] = 9.5

    def __post_init__(self) -> None:
        if isinstance(self.sb_db, list | tuple):
            pts = tuple(tuple(p) if isinstance(p, list | tuple) else p for p in self.sb_db)
            if len(pts) < 2 or any(not isinstance(p, tuple) or len(p) != 2 for p in pts):
                raise InvalidParameterError("sb_db", self.sb_db, "a curve needs >= 2 (f_hz, sb_db) points")
            try:
                pts = tuple((float(f), float(v)) for f, v in pts)
            except (TypeError, ValueError):
                raise InvalidParameterError("sb_db", self.sb_db, "curve points must be numbers") from None
            f = [p[0] for p in pts]
            if any(not math.isfinite(x) or x <= 0 for x in f) or any(b <= a for a, b in itertools.pairwise(f)):
                raise InvalidParameterError("sb_db", pts, "curve frequencies must be > 0 and increasing")
            if any(not math.isfinite(p[1]) or p[1] <= 0 for p in pts):
                raise InvalidParameterError("sb_db", pts, "curve values must be finite and > 0 dB")
            object.__setattr__(self, "sb_db", pts)
        elif isinstance(self.sb_db, bool) or not isinstance(self.sb_db, int | float):
            raise InvalidParameterError("sb_db", self.sb_db, "must be a number of dB or a list of (f_hz, sb_db) points")
        elif not math.isfinite(self.sb_db) or self.sb_db <= 0.0:
            raise InvalidParameterError("sb_db", self.sb_db, "must be finite and > 0 dB")
        else:
            object.__setattr__(self, "sb_db", float(self.sb_db))

    @property
    def is_curve(self) -> bool:
        return isinstance(self.sb_db, tuple)

    @property
    def constant_db(self) -> float:
        """The bound as one number, dB, for what needs a constant one.

        Raises
        ------
        InvalidParameterError
            If it is a curve.
        """
        if isinstance(self.sb_db, tuple):
            raise InvalidParameterError("sb_db", self.plain(), "a constant bound is needed here, not a curve")
        return float(self.sb_db)

    def at(self, f_hz: FloatArray) -> FloatArray:
        """``S_b`` in dB at ``f_hz``, shape like ``f_hz``."""
        if isinstance(self.sb_db, tuple):
            f = np.log10([p[0] for p in self.sb_db])
            v = [p[1] for p in self.sb_db]
            return np.asarray(np.interp(np.log10(f_hz), f, v))
        return np.full(np.shape(f_hz), float(self.sb_db))

    def plain(self) -> float | list[list[float]]:
        """Plain data: the constant, or ``[[f_hz, sb_db], ...]``."""
        return [list(p) for p in self.sb_db] if isinstance(self.sb_db, tuple) else float(self.sb_db)

    @classmethod
    def parse(cls, value: object, where: str = "sb_db") -> SensitivityBound:
        """A bound from plain data (:meth:`plain`), naming ``where`` in the error.

        Raises
        ------
        InvalidParameterError
        """
        try:
            return cls(value)  # type: ignore[arg-type]
        except InvalidParameterError as exc:
            raise InvalidParameterError(where, exc.value, exc.allowed) from None

    def curve_arrays(self) -> tuple[float, list[float], list[float]]:
        """``(constant, f_hz, sb_db)``: the constant (NaN for a curve) and the curve's points (empty for a
        constant); the form messages and parameters carry."""
        if isinstance(self.sb_db, tuple):
            return math.nan, [p[0] for p in self.sb_db], [p[1] for p in self.sb_db]
        return float(self.sb_db), [], []

    @classmethod
    def from_arrays(
        cls,
        sb_db: float,
        f_hz: Sequence[float],
        curve_db: Sequence[float],
        names: tuple[str, str, str] = ("sb_db", "sb_curve_f_hz", "sb_curve_db"),
    ) -> SensitivityBound:
        """The inverse of :meth:`curve_arrays`: a curve when ``f_hz`` is not empty (then ``sb_db`` must be NaN),
        else the constant. ``names`` are the three fields' names, for the errors.

        Raises
        ------
        InvalidParameterError
            Naming the field: both a constant and a curve, arrays of different lengths, a bad point.
        """
        f, v = list(f_hz), list(curve_db)
        if len(f) != len(v):
            raise InvalidParameterError(names[2], v, f"must have one value per frequency of {names[1]} ({len(f)})")
        if f:
            if not math.isnan(sb_db):
                raise InvalidParameterError(
                    names[0], sb_db, f"give either a constant or a curve ({names[1]}), not both"
                )
            return cls.parse(tuple(zip(f, v, strict=True)), names[1])
        return cls.parse(sb_db, names[0])

    def text(self) -> str:
        """``"9.5 dB"`` or ``"curve 10 Hz: 6 dB .. 1000 Hz: 9 dB"``."""
        if isinstance(self.sb_db, tuple):
            return "curve " + ", ".join(f"{f:g} Hz: {v:g} dB" for f, v in self.sb_db)
        return f"{self.sb_db:g} dB"


def bound_excess_db(
    inner: SensitivityBound, inner_epsilon_db: float, outer: SensitivityBound, outer_epsilon_db: float
) -> tuple[float, float]:
    """How far ``inner + inner_epsilon`` rises above ``outer + outer_epsilon`` at worst: ``(excess_db, f_hz)``.

    Both bounds are piecewise linear in log frequency, so the worst point is one of their breakpoints (a constant
    has none: any frequency does). ``excess_db <= 0`` means that every controller the inner bound accepts, the outer
    one accepts too.
    """
    pts = [p[0] for b in (inner, outer) if isinstance(b.sb_db, tuple) for p in b.sb_db] or [1.0]
    f = np.array(sorted(set(pts)), dtype=float)
    diff = (inner.at(f) + inner_epsilon_db) - (outer.at(f) + outer_epsilon_db)
    i = int(np.argmax(diff))
    return float(diff[i]), float(f[i])


@dataclass(frozen=True)
class FeedbackSettings:
    """Settings of constrained IFT (paper 1's symbols); validates itself against its declarations.

    Attributes
    ----------
    bound : SensitivityBound
        ``S_b`` (eq. 3), default 9.5 dB.
    epsilon_db : float
        Accepted violation ``epsilon`` (remark 1), dB.
    alpha_m2 : float
        Penalty weight ``alpha`` (eq. 7), m^2 (remark 2: 10 nm^2 = 1e-17 m^2).
    gamma0 : float
        Initial step size (remark 3).
    constrained : bool
        ``False`` runs plain IFT (no FRF check), to show what the constraint prevents.
    window : tuple of str
        Trajectory phases that form the cost window of ``J_e`` (eq. 1).
    h_rel : float
        Central-difference step ``h = h_rel rho`` (eq. 24: 0.01).
    max_inner : int
        Inner constraint iterations (eqs. 23-26) before backtracking along the step.
    f_band_hz : tuple of float
        FRF band over which ``g`` is evaluated.
    parameters : tuple of str
        The feedback rho, by name (:func:`~ift_ros.core.model.controllers.feedback_names`): default paper 1's
        ``kp, fd_hz, fi_hz``; ``lp_f_hz``, ``lp_zeta`` and ``notch<i>.fz_hz`` etc. may be added.
    frf_margin_db : float
        Room left for the FRF's estimation error, dB: a candidate is accepted once ``g <= epsilon -
        frf_margin_db`` on the measured FRF (the start, and the controller's gate, still accept up to
        ``epsilon``). Default 0, paper 1's rule: the tuner then converges onto ``g = epsilon`` on the FRF, and the
        true ``|S|`` lands within the FRF's error of ``S_b + epsilon``, on either side.
    notch_frequencies : bool
        Allow a notch's ``fz_hz`` / ``fp_hz`` in :attr:`parameters`. Off by default: on the linear route a tuned
        notch's zero and pole part and it becomes a lead filter (a stage whose resonance sits above N1 ended 1.27x
        worse than with kp, fd, fi alone); ``autotune`` places a notch on a measured resonance and keeps it a notch.
    """

    bound: SensitivityBound = setting(
        SensitivityBound(),
        kind=BOUND,
        key="sb_db",
        request="sb_db",
        unit="dB",
        description="sensitivity bound S_b (eq. 3): a constant, or a curve of (f_hz, sb_db) points",
    )
    epsilon_db: float = setting(
        0.5, request=True, unit="dB", lo=0.0, hi=20.0, description="accepted violation epsilon (remark 1)"
    )
    alpha_m2: float = setting(
        1e-17, request=True, unit="m^2", lo=0.0, hi=1.0, lo_open=True, description="penalty weight alpha (eq. 7)"
    )
    gamma0: float = setting(
        1.0, request=True, lo=0.0, hi=1.0, lo_open=True, description="initial step size gamma0 (remark 3)"
    )
    constrained: bool = setting(
        True, request=True, description="constrained IFT (false: plain IFT, the bound not enforced)"
    )
    window: tuple[str, ...] = setting(
        ("acceleration", "scan"), description="trajectory phases that form the cost window of J_e (eq. 1)"
    )
    h_rel: float = setting(
        0.01, lo=0.0, hi=0.5, lo_open=True, description="relative central-difference step of eq. (24)"
    )
    max_inner: int = setting(
        30, lo=0, hi=1000, description="inner constraint iterations (eqs. 23-26) before backtracking"
    )
    f_band_hz: tuple[float, float] = setting(
        (1.0, 5000.0), unit="Hz", lo=0.0, lo_open=True, description="FRF band (low, high) over which g is evaluated"
    )
    parameters: tuple[str, ...] = setting(
        FEEDBACK_RHO_NAMES,
        request="feedback_parameters",
        description="feedback rho by name (kp, fd_hz, fi_hz, lp_f_hz, lp_zeta, notch<i>.fz_hz|fp_hz|zeta_z|zeta_p)",
    )
    frf_margin_db: float = setting(
        0.0,
        request=True,
        unit="dB",
        lo=0.0,
        hi=20.0,
        description="room left for the FRF's error: a candidate must reach g <= epsilon - margin on the FRF",
    )
    notch_frequencies: bool = setting(
        False, description="allow notch<i>.fz_hz / fp_hz in the feedback rho (autotune keeps a notch on its mode)"
    )

    def __post_init__(self) -> None:
        if isinstance(self.parameters, str) or not isinstance(self.parameters, tuple | list):
            raise InvalidParameterError("feedback_parameters", self.parameters, "must be a list of names")
        object.__setattr__(self, "parameters", feedback_names(tuple(self.parameters)))
        frequencies = [n for n in self.parameters if n.endswith((".fz_hz", ".fp_hz"))]
        if frequencies and self.notch_frequencies is not True:
            raise InvalidParameterError(
                "feedback_parameters",
                list(self.parameters),
                f"{', '.join(frequencies)}: a notch's frequencies are autotune's to place and refine (mode autotune "
                "keeps each notch on a measured resonance); tuned here, a notch can turn into a lead filter and end "
                "worse than not tuning it. Set tuning.feedback.notch_frequencies: true to tune them anyway",
            )
        if not isinstance(self.bound, SensitivityBound):
            raise InvalidParameterError("sb_db", self.bound, "must be a SensitivityBound")
        check_declared(self)
        if len(self.f_band_hz) != 2 or not self.f_band_hz[0] < self.f_band_hz[1]:
            raise InvalidParameterError("f_band_hz", list(self.f_band_hz), "must be (low, high) with low < high")
        if not all(self.window) or not isinstance(self.window, tuple):
            raise InvalidParameterError("window", self.window, "must be a list of trajectory phase names")


@dataclass(frozen=True)
class IftGradient:
    """The data part of one IFT iteration at ``rho``.

    Attributes
    ----------
    cost_e : float
        ``J_e = e^T e / 2N`` (eq. 1), m^2.
    gradient : ndarray, shape (m,)
        ``dJ_e/drho = (1/N) de^T/drho e`` (eq. 10, first term), m^2 per unit of rho.
    hessian : ndarray, shape (m, m)
        ``H_e = (1/N) de^T/drho de/drho`` (eq. 11).
    de_drho : ndarray, shape (m, N)
        ``-C_m (y_III - y_II)`` over the window (eq. 21).
    """

    cost_e: float
    gradient: FloatArray
    hessian: FloatArray
    de_drho: FloatArray


def ift_gradient(
    params: ControllerParams,
    trace_i: Trace,
    trace_ii: Trace,
    trace_iii: Trace,
    mask: BoolArray,
    names: tuple[str, ...] = FEEDBACK_RHO_NAMES,
) -> IftGradient:
    """Unbiased IFT gradient of ``J_e`` from experiments I, II, III (eqs. 17-22) for the feedback rho ``names``.

    The filters ``C_m`` run over the whole experiment from rest (the Toeplitz matrices of eq. 21); only the
    windowed samples enter the cost.
    """
    n = len(trace_i)
    if not (len(trace_ii) == n == len(trace_iii)) or mask.shape != (n,):
        raise InvalidParameterError("traces", (len(trace_i), len(trace_ii), len(trace_iii)), "must be equally long")
    for tr in (trace_i, trace_ii, trace_iii):
        if not (np.all(np.isfinite(tr.e_m)) and np.all(np.isfinite(tr.y_m))):
            raise InvalidParameterError(f"trace {tr.experiment_id}", "non-finite", "traces must be finite")
    dy = trace_iii.y_m - trace_ii.y_m  # est{S_c (r - y_I)}, eq. (18)
    filters = feedback_gradient_filters(params, names)
    de = np.vstack([-filter_bank(f, dy) for f in filters])[:, mask]  # eq. (20)-(21)
    e = trace_i.e_m[mask]
    nw = e.shape[0]
    return IftGradient(float(e @ e) / (2.0 * nw), de @ e / nw, de @ de.T / nw, de)


def sensitivity_db(params: ControllerParams, frf: FrequencyResponse, c: ComplexArray | None = None) -> FloatArray:
    """``|S| = |1/(1 + C_fb P)|`` in dB on the measured FRF's frequencies (eq. 4), shape (M,). ``c``: the
    controller's response there, when already computed
    (:func:`~ift_ros.core.identify.stability.loop_stability_and_response`)."""
    c = realise(params).response(frf.f_hz) if c is None else c
    return np.asarray(20.0 * np.log10(np.abs(1.0 / (1.0 + c * frf.response))))


def constraint_g(
    params: ControllerParams, frf: FrequencyResponse, bound: SensitivityBound, c: ComplexArray | None = None
) -> float:
    """``g(rho) = max_w (|S|_dB - S_b,dB)`` on the measured FRF (eq. 3), dB (``c`` as for :func:`sensitivity_db`)."""
    return float(np.max(sensitivity_db(params, frf, c) - bound.at(frf.f_hz)))


def _judged_g(params: ControllerParams, frf: FrequencyResponse, bound: SensitivityBound) -> float:
    """``g`` of a candidate on the measured FRF, or ``inf`` when the Nyquist test on it does not certify the loop
    stable: a small ``|S|`` on the unit circle does not prove stability (a notch moved across a resonance can
    leave ``g <= epsilon`` with the loop unstable), and the campaign would refuse such a set."""
    verdict, c = loop_stability_and_response(realise(params), frf)
    return constraint_g(params, frf, bound, c) if verdict.certain and verdict.stable else math.inf


def _params_or_none(
    params: ControllerParams, rho: FloatArray, names: tuple[str, ...] = FEEDBACK_RHO_NAMES
) -> ControllerParams | None:
    try:
        return params.with_feedback_vector(names, rho)
    except IftRosError:
        return None


def constraint_gradient(
    params: ControllerParams,
    frf: FrequencyResponse,
    bound: SensitivityBound,
    h_rel: float,
    names: tuple[str, ...] = FEEDBACK_RHO_NAMES,
) -> FloatArray:
    """``dg/drho`` by central differences with ``h_j = h_rel rho_j`` (eqs. 23-24), dB per unit of rho.

    A step that would leave the valid range (e.g. a damping near 0) is taken one-sided, so the difference is
    still defined; the constraint only needs its direction.
    """
    rho = params.feedback_vector(names)
    out = np.zeros(len(rho))
    g0: float | None = None
    for j in range(len(rho)):
        h = h_rel * rho[j]
        up, dn = rho.copy(), rho.copy()
        up[j] += h
        dn[j] -= h
        p_up, p_dn = _params_or_none(params, up, names), _params_or_none(params, dn, names)
        if p_up is not None and p_dn is not None:
            out[j] = (constraint_g(p_up, frf, bound) - constraint_g(p_dn, frf, bound)) / (2.0 * h)
            continue
        g0 = constraint_g(params, frf, bound) if g0 is None else g0
        if p_up is not None:
            out[j] = (constraint_g(p_up, frf, bound) - g0) / h
        elif p_dn is not None:
            out[j] = (g0 - constraint_g(p_dn, frf, bound)) / h
    return out


def _newton_step(rho: FloatArray, grad: FloatArray, hess: FloatArray) -> FloatArray:
    """``H^-1 grad``, solved in coordinates scaled by ``rho`` (the problem spans 1e6 N/m and 10 Hz)."""
    d = np.abs(rho)
    try:
        x = np.linalg.solve(hess * np.outer(d, d), grad * d)
    except np.linalg.LinAlgError:
        x = np.linalg.lstsq(hess * np.outer(d, d), grad * d, rcond=None)[0]
    return np.asarray(x * d)


@dataclass(frozen=True)
class _Problem:
    """What every stage of one feedback iteration reads: the controller the experiments ran with, its rho, the
    data part of the gradient and the measured FRF."""

    params: ControllerParams
    names: tuple[str, ...]
    rho: FloatArray
    data: IftGradient
    frf: FrequencyResponse | None
    settings: FeedbackSettings

    @property
    def accept_db(self) -> float:
        """What a candidate must reach on the measured FRF, dB: ``epsilon - frf_margin_db``."""
        return self.settings.epsilon_db - self.settings.frf_margin_db

    def at(self, rho: FloatArray) -> ControllerParams | None:
        """The controller with feedback ``rho``, or ``None`` when that leaves the valid range."""
        return _params_or_none(self.params, rho, self.names)

    def penalised(
        self, cand: FloatArray, cand_params: ControllerParams, g: float
    ) -> tuple[FloatArray, FloatArray, float]:
        """Predicted gradient and Hessian of ``J`` at a candidate, and ``J_g`` (eqs. 10-11 with 23-26)."""
        h_e = self.data.hessian
        grad_e = self.data.gradient + h_e @ (cand - self.rho)  # eq. (25)
        if g <= 0.0 or self.frf is None:  # phi(g) = 0, eq. (6)
            return grad_e, h_e, 0.0
        s = self.settings
        dg = constraint_gradient(cand_params, self.frf, s.bound, s.h_rel, self.names)
        return grad_e + s.alpha_m2 * g * dg, h_e + s.alpha_m2 * np.outer(dg, dg), 0.5 * g * g


@dataclass(frozen=True)
class _Candidate:
    """A candidate ``rho`` with its controller, its ``g`` on the FRF (dB), the step size that reached it and the
    inner iterations spent."""

    rho: FloatArray
    params: ControllerParams | None
    g_db: float
    gamma: float
    inner: int = 0


def feedback_update(
    params: ControllerParams,
    traces: tuple[Trace, Trace, Trace],
    frf: FrequencyResponse | None,
    trajectory: JerkProfile,
    settings: FeedbackSettings,
    *,
    iteration: int = 0,
    gamma: float | None = None,
) -> tuple[TuningStep, ControllerParams]:
    """One constrained IFT iteration (paper 1, Fig. 2), with step size ``gamma`` (default ``gamma0``).

    It reads as the figure does:

    1. **Gradient** (:func:`_gradient`): ``J_e``, its gradient and ``H_e`` from experiments I-III (eqs. 10-11,
       19-22), penalised by ``g`` at ``rho_i`` (eqs. 6-8).
    2. **Candidate** (:func:`_candidate`): the Gauss-Newton step (eq. 9), shortened while it leaves the valid
       range.
    3. **Step-size refinement** (:func:`_refine`): if the measured FRF says ``g(candidate) > epsilon``,
       re-compute the candidate from the penalised cost with the Taylor-predicted gradient and frozen ``H_e``
       (eqs. 25-26) and the finite-difference ``dg/drho`` (eqs. 23-24), halving ``gamma`` whenever the violation
       does not shrink (remark 3), until ``g <= epsilon``.
    4. **Acceptance** (:func:`_accept`): if that did not converge in ``max_inner`` iterations, back off along the
       step to the largest fraction with ``g <= epsilon``; if none, keep ``rho_i``.

    Returns the step (its ``outcome`` says which way it ended) and the parameters to apply next. Every returned
    parameter set satisfies ``g <= epsilon`` on the measured FRF when ``settings.constrained``.

    Raises
    ------
    UnsafeControllerError
        When constrained and ``rho_i`` itself violates ``g <= epsilon`` (it should never have been applied).
    """
    tr_i, tr_ii, tr_iii = traces
    if settings.constrained and frf is None:
        raise InvalidParameterError("frf", None, "constrained IFT needs a measured FRF")
    ids = tuple(t.experiment_id for t in traces)
    names = feedback_names(settings.parameters, len(params.notches))
    mask = window_mask(tr_i, trajectory, settings.window)
    pb = _Problem(
        params,
        names,
        params.feedback_vector(names),
        ift_gradient(params, tr_i, tr_ii, tr_iii, mask, names),
        frf,
        settings,
    )
    g_i, grad0, hess0, cost = _gradient(pb)
    direction = _newton_step(pb.rho, grad0, hess0)
    cand = _candidate(pb, direction, settings.gamma0 if gamma is None else float(gamma))

    def record(rho_next: FloatArray, g_next: float, c: _Candidate, outcome: StepOutcome, note: str) -> TuningStep:
        return TuningStep(
            iteration=iteration,
            parameter_names=names,
            rho=pb.rho.copy(),
            rho_next=np.asarray(rho_next, dtype=float).copy(),
            cost=float(cost),
            cost_e=pb.data.cost_e,
            gradient=np.asarray(grad0),
            hessian=np.asarray(hess0),
            g_db=float(g_i),
            g_next_db=float(g_next),
            gamma=float(c.gamma),
            inner_iterations=c.inner,
            accepted=outcome in APPLIED,
            note=note,
            experiment_ids=ids,
            outcome=outcome,
        )

    if cand.params is None:
        return record(pb.rho, g_i, cand, StepOutcome.NO_VALID_STEP, "no valid step"), params
    if settings.constrained and frf is not None:
        cand = _refine(pb, cand, direction)
    outcome, note, kept = _accept(pb, cand)
    if kept is None:
        return record(pb.rho, g_i, cand, outcome, note), params
    assert kept.params is not None  # _candidate and _refine leave a controller or stop before
    return record(kept.rho, kept.g_db, kept, outcome, note), kept.params


APPLIED = frozenset({StepOutcome.ACCEPTED, StepOutcome.CONSTRAINED, StepOutcome.BACKED_OFF})
"""The outcomes of a step whose parameters are applied."""


def _gradient(pb: _Problem) -> tuple[float, FloatArray, FloatArray, float]:
    """Fig. 2's gradient: ``g`` at ``rho_i`` on the FRF (dB), the penalised gradient and Hessian there, and ``J``.

    Raises
    ------
    UnsafeControllerError
        When constrained and ``rho_i`` violates ``g <= epsilon``.
    """
    s = pb.settings
    g_i = constraint_g(pb.params, pb.frf, s.bound) if pb.frf is not None else float("nan")
    if s.constrained and g_i > s.epsilon_db:
        raise UnsafeControllerError(
            f"rho_i={pb.rho.tolist()} violates the constraint: g={g_i:.3f} dB > {s.epsilon_db} dB"
        )
    grad0, hess0, jg0 = pb.penalised(pb.rho, pb.params, g_i if s.constrained else 0.0)
    return g_i, grad0, hess0, pb.data.cost_e + s.alpha_m2 * jg0


def _candidate(pb: _Problem, direction: FloatArray, gamma: float) -> _Candidate:
    """Fig. 2's candidate: ``rho_i - gamma H^-1 grad`` (eq. 9), halving ``gamma`` while the step leaves the valid
    range (e.g. ``fd <= 0``); ``params`` is ``None`` when no length down to 1e-6 is valid."""
    cand = pb.rho - gamma * direction
    cand_params = pb.at(cand)
    while cand_params is None and gamma > 1e-6:
        gamma *= 0.5
        cand = pb.rho - gamma * direction
        cand_params = pb.at(cand)
    if cand_params is None or pb.frf is None:
        return _Candidate(cand, cand_params, float("nan"), gamma)
    return _Candidate(cand, cand_params, constraint_g(cand_params, pb.frf, pb.settings.bound), gamma)


def _refine(pb: _Problem, c: _Candidate, direction: FloatArray) -> _Candidate:
    """Fig. 2's step-size refinement on the measured FRF (constrained IFT only).

    A candidate the Nyquist test does not certify stable has no penalty gradient: the step is shortened until it
    is. Then, while ``g > epsilon``, the inner iterations re-compute the candidate from the penalised cost
    (eqs. 23-26), halving ``gamma`` whenever the violation does not shrink (remark 3).
    """
    frf, s = pb.frf, pb.settings
    assert frf is not None and c.params is not None
    cand, cand_params, gamma, inner = c.rho, c.params, c.gamma, 0
    g_c = _judged_g(cand_params, frf, s.bound)
    while math.isinf(g_c) and gamma >= 1e-4:  # not certified stable: no penalty gradient there; shorten
        gamma *= 0.5
        trial = pb.rho - gamma * direction
        if (tp := pb.at(trial)) is not None:
            cand, cand_params, g_c = trial, tp, _judged_g(tp, frf, s.bound)
    while g_c > pb.accept_db and not math.isinf(g_c) and inner < s.max_inner:
        inner += 1
        grad_c, hess_c, _ = pb.penalised(cand, cand_params, g_c)
        new = cand - gamma * _newton_step(cand, grad_c, hess_c)  # eq. (9) at the candidate
        new_params = pb.at(new)
        g_new = _judged_g(new_params, frf, s.bound) if new_params is not None else math.inf
        if new_params is None or g_new >= g_c:
            gamma *= 0.5  # remark 3: refine the step when the violation does not shrink
            if gamma < 1e-4:
                break
            continue
        cand, cand_params, g_c = new, new_params, g_new
    return _Candidate(cand, cand_params, g_c, gamma, inner)


def _accept(pb: _Problem, c: _Candidate) -> tuple[StepOutcome, str, _Candidate | None]:
    """Fig. 2's acceptance: the outcome, its note, and the candidate to apply (``None``: keep ``rho_i``).

    Constrained, a candidate still over ``epsilon - frf_margin_db`` on the FRF is backed off along
    ``rho_i -> candidate`` to the largest fraction ``0.5^k`` the FRF calls safe.
    """
    if not (pb.settings.constrained and pb.frf is not None):
        return StepOutcome.ACCEPTED, "accepted", c
    if c.g_db > pb.accept_db:  # back off along rho_i -> cand until the FRF says it is safe
        for frac in 0.5 ** np.arange(1, 30):
            trial = pb.rho + frac * (c.rho - pb.rho)
            tp = pb.at(trial)
            if tp is not None and (gt := _judged_g(tp, pb.frf, pb.settings.bound)) <= pb.accept_db:
                backed = _Candidate(trial, tp, gt, c.gamma, c.inner)
                return StepOutcome.BACKED_OFF, f"backed off to {frac:.3g} of the step", backed
        return StepOutcome.NO_SAFE_STEP, "no safe step found; kept rho_i", None
    if c.inner:
        return StepOutcome.CONSTRAINED, f"constraint met after {c.inner} inner iterations", c
    return StepOutcome.ACCEPTED, "accepted", c


def next_gamma(previous: TuningStep | None, step: TuningStep, settings: FeedbackSettings) -> float:
    """Step size for the next iteration (remark 3: start at ``gamma0``, refine on violation).

    The step is halved when the iteration's Gauss-Newton candidate violated the constraint (inner iterations
    were needed, the step was backed off, or nothing safe was found) or when the measured ``J_e`` rose against
    the previous iteration (the step overshot, or the gradient noise now dominates the descent). That is what
    lets the noisy iteration settle, as in stochastic approximation; the floor is ``gamma0 / 1024``.
    """
    gamma = step.gamma
    violated = step.inner_iterations > 0 or not step.accepted or step.outcome is StepOutcome.BACKED_OFF
    rose = previous is not None and step.cost_e > previous.cost_e
    if violated or rose:
        gamma *= 0.5
    return max(gamma, settings.gamma0 / 1024.0)

"""A controller designed from a measured FRF alone: rigid-body line, resonances, notches, low-pass and PID gains.

This is the first half of autotune (:mod:`ift_ros.core.tune.autotune`): what a motion engineer reads off a measured
plant FRF before any closed-loop tuning. It never sees the plant model.

1. The readings (:mod:`ift_ros.core.identify.rigid_body`, :mod:`ift_ros.core.identify.resonances`): the mass line
   fitted to the low-frequency magnitude; the resonances above it, each with a confidence from the coherence and
   the number of Welch averages, refused when they may be noise (no notch is placed on noise); the narrow trusted
   ones fitted through the Welch estimator's kernel. The design judges ``|S|`` on the *debiased* FRF
   (:func:`~ift_ros.core.identify.resonances.debiased_frf`: the measured points, with each fitted band replaced by
   the fitted mode) and on the measured FRF, and the gate checks both.
2. :func:`place_notch`: zero on the resonance (``fz = f_r``, ``zeta_z`` = its damping), pole at the same frequency
   (the filter's structure: ``fz == fp``, ``zeta_z < zeta_p``), ``zeta_p`` from the peak's height so the notch's
   depth ``zeta_z / zeta_p`` cancels it.
3. :func:`design_loop`: ``kp, fd, fi`` and the low-pass frequency by a small optimisation (SLSQP in log
   coordinates): minimise the log-frequency mean of ``|S|`` in dB below ``f_design_hz`` (the disturbance-rejection
   band; the lower it is pushed, the higher the bandwidth) subject to ``|S|_dB <= S_b - margin`` at every measured
   point, started from the highest crossover of a PID family that passes; every result is checked by the safety
   gate (Nyquist on the measured FRF). :func:`place_controller` chooses the notches greedily: a resonance gets one
   only when it lets the loop reach a lower objective.
4. With the loop shaped for the measured disturbance, shaping filters (:mod:`ift_ros.core.tune.shaping`): filters
   on no mode, designed with the loop, up to ``shaped_filters`` second-order filters in all; the notches that
   helped most are kept first, and the others dropped where the filters do better.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ift_ros.core.declare import check_declared, setting
from ift_ros.core.identify.between_points import between_points
from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.identify.resonances import (
    Resonance,
    debiased_frf,
    find_resonances,
    refine_resonances,
)
from ift_ros.core.identify.rigid_body import RigidBody, fit_rigid_body
from ift_ros.core.model.controllers import ControllerParams, LowPass, Notch, realise
from ift_ros.core.model.loop_response import FeedbackResponse
from ift_ros.core.model.lti import ComplexArray, FloatArray
from ift_ros.core.tune.disturbance_weights import DisturbanceWeights, disturbance_weights
from ift_ros.core.tune.grouped_margin import GroupedMargin
from ift_ros.core.tune.ift import SensitivityBound
from ift_ros.core.tune.safety import check_controller
from ift_ros.core.tune.shaping import Densify, JudgedPoints, add_shaping_filters, exchange, passes_at
from ift_ros.core.tune.slsqp_design import OUTSIDE, Evaluation, lowest_of_starts, slsqp_design
from ift_ros.errors import FrfError, IftRosError, InvalidParameterError


@dataclass(frozen=True)
class PlacementSettings:
    """How :func:`place_controller` reads the FRF and shapes the loop.

    Attributes
    ----------
    n_averages : int
        Welch averages behind the FRF (for the confidence of a peak).
    min_peak_db : float
        Smallest peak above the rigid-body line that counts as a resonance (dB).
    min_confidence : float
        Smallest ``peak_db / std_db`` for a notch to be placed.
    min_coherence : float
        Smallest coherence at a peak for a notch to be placed.
    min_width_bins : int
        Fewest FRF points in a peak's half-power band (a one-bin spike is noise).
    max_notches : int
        Most notches placed.
    margin_db : float
        The design keeps ``|S|_dB <= S_b - margin_db`` on the measured FRF.
    lowpass_zeta : float
        Damping of the placed low-pass.
    welch_fit : bool
        Fit each trusted resonance narrower than :data:`~ift_ros.core.identify.resonances.FIT_BELOW_BINS` bins
        through the Welch estimator's kernel (:func:`~ift_ros.core.identify.resonances.refine_resonances`) and judge
        ``|S|`` on the debiased FRF; ``False`` for an FRF that is not a Hann-window Welch estimate (an exact
        response).
    f_design_hz : float or None
        Upper edge of the band whose mean ``|S|`` the design lowers (Hz); ``None``: the lowest trusted resonance,
        or 1 kHz.
    for_disturbance : bool
        When the FRF carries its experiment's output noise, shape the loop for that disturbance
        (:mod:`ift_ros.core.tune.disturbance_weights`): the design minimises the predicted error power instead of
        the mean ``|S|`` below ``f_design_hz``.
    shaped_filters : int
        With ``for_disturbance``: the loop may add shaping filters (:mod:`ift_ros.core.tune.shaping`) up to this
        many second-order filters in all, keeping the notches that helped most and dropping the others where the
        filters do better (:func:`place_controller`); 0: none added.
    """

    n_averages: int = setting(78, lo=1, hi=1_000_000, description="Welch averages behind the FRF")
    min_peak_db: float = setting(
        6.0, unit="dB", lo=0.5, hi=60.0, description="smallest peak above the rigid-body line that is a resonance"
    )
    min_confidence: float = setting(5.0, lo=0.0, hi=1e3, description="smallest peak_db / std_db for a notch")
    min_coherence: float = setting(0.5, lo=0.0, hi=1.0, description="smallest coherence at a peak for a notch")
    min_width_bins: int = setting(3, lo=1, hi=1000, description="fewest FRF points in a peak's half-power band")
    max_notches: int = setting(4, lo=0, hi=8, description="most notches placed")
    margin_db: float = setting(
        0.5, unit="dB", lo=0.0, hi=20.0, description="the design keeps |S| <= S_b - margin on the measured FRF"
    )
    lowpass_zeta: float = setting(0.7, lo=0.05, hi=2.0, description="damping of the placed low-pass")
    welch_fit: bool = setting(
        True, description="fit each narrow trusted resonance through the Welch estimate's window and judge |S| on it"
    )
    f_design_hz: float | None = None
    for_disturbance: bool = setting(
        True,
        description="shape the loop for the disturbance the FRF experiment measured (its output noise)",
    )
    shaped_filters: int = setting(
        2,
        lo=0,
        hi=2,
        description="second-order filters (notches included) a loop shaped for the disturbance may reach by adding "
        "shaping filters; 0: none added",
    )

    def __post_init__(self) -> None:
        check_declared(self)
        if self.f_design_hz is not None and not (math.isfinite(self.f_design_hz) and self.f_design_hz > 0):
            raise InvalidParameterError("f_design_hz", self.f_design_hz, "must be finite and > 0 Hz, or None")


def place_notch(res: Resonance, *, nyquist_hz: float) -> Notch:
    """The notch for ``res``: ``fz = fp = f_r``, ``zeta_z`` its damping, depth ``zeta_z / zeta_p`` its height.

    ``zeta_p`` is at least ``3 zeta_z`` (a notch, not a flat filter) and at most 0.7 (its phase lag below the
    resonance grows with ``zeta_p``).
    """
    zz = float(np.clip(res.damping, 0.005, 0.2))
    depth = 10.0 ** (res.peak_db / 20.0)
    zp = float(np.clip(zz * depth, 3.0 * zz, 0.7))
    f = min(res.f_hz, 0.95 * nyquist_hz)
    return Notch(f, zz, f, zp)


@dataclass(frozen=True)
class LoopDesign:
    """One shaped loop on the measured FRF.

    Attributes
    ----------
    params : ControllerParams
    objective_db : float
        Log-frequency mean of ``|S|`` (dB) over the design band; lower is better.
    g_db : float
        ``max(|S|_dB - S_b)`` on the measured FRF (dB).
    crossover_hz : float
        Where ``|C P|`` first falls below 1 on the measured FRF (Hz).
    shaping : int
        How many of ``params``' notches, the last ones, are shaping filters (:mod:`ift_ros.core.tune.shaping`).
    """

    params: ControllerParams
    objective_db: float
    g_db: float
    crossover_hz: float
    shaping: int = 0


def pid_family(
    fc_hz: float, mass_kg: float, base: ControllerParams, notches: tuple[Notch, ...], zeta_lp: float
) -> ControllerParams:
    """A PID at crossover ``fc_hz`` on the rigid body: ``fd = fc/3``, ``fi = fc/8``, low-pass ``5 fc``."""
    kp, fd, fi, f_lp = _family_rho(fc_hz, mass_kg, 0.5 / base.ts_s)
    return replace(base, kp=kp, fd_hz=fd, fi_hz=fi, lowpass=LowPass(f_lp, zeta_lp), notches=notches)


def _family_rho(fc_hz: float, mass_kg: float, nyq_hz: float) -> tuple[float, float, float, float]:
    """``kp, fd_hz, fi_hz`` and the low-pass frequency of :func:`pid_family`'s member at ``fc_hz``."""
    kp = mass_kg * (2.0 * np.pi * fc_hz) ** 2 / math.sqrt(10.0)
    return kp, fc_hz / 3.0, fc_hz / 8.0, min(5.0 * fc_hz, 0.45 * nyq_hz)


def _crossover_scan(
    grid: Sequence[float],
    member: Callable[[float], ControllerParams | None],
    passes: Callable[[ControllerParams], bool],
    hint: Callable[[ControllerParams], Sequence[bool | None]],
) -> ControllerParams | None:
    """The last member of ``grid`` (crossovers in Hz, ascending) that ``passes``, scanning up and stopping at the
    first refused member past 1.5 times the last passing crossover; a member that cannot be built (None) is passed
    over.

    ``hint(first)`` says cheaply, from the first member built, whether each member may pass (False: it does not;
    None: it cannot be built). The scan runs on the hints and then gates only the members that decide its answer
    if they are right: that answer, the member it stops at, and below it one member in every 1.5x of crossover (a
    stop needs a refused stretch wider than that). When one of them disagrees the scan runs member by member.
    """
    built: dict[int, ControllerParams | None] = {}
    judged: dict[int, bool] = {}

    def get(k: int) -> ControllerParams | None:
        if k not in built:
            built[k] = member(grid[k])
        return built[k]

    def ok(k: int) -> bool:
        if k not in judged:
            c = get(k)
            judged[k] = c is not None and passes(c)
        return judged[k]

    def run(verdict: Callable[[int], bool | None], fd_hz: Callable[[int], float]) -> tuple[int | None, int | None]:
        """The last passing index and the index the scan stops at (None: it runs to the end)."""
        best = None
        for k, fc in enumerate(grid):
            v = verdict(k)
            if v is None:
                continue
            if v:
                best = k
            elif best is not None and fc > 1.5 * fd_hz(best) * 3.0:
                return best, k  # well past the last passing crossover
        return best, None

    def fd_of(k: int) -> float:
        c = get(k)
        assert c is not None
        return c.fd_hz

    first = next((c for k in range(len(grid)) if (c := get(k)) is not None), None)
    if first is None:
        return None
    hints = hint(first)
    top, stop = run(lambda k: hints[k], lambda k: grid[k] / 3.0)
    if top is None:
        return None  # a member the hints refuse does not pass
    passing = [k for k in range(top + 1) if hints[k]]
    checks = [passing[0]]
    while checks[-1] != top:
        later = [k for k in passing if k > checks[-1]]
        within = [k for k in later if grid[k] <= 1.5 * (grid[checks[-1]] / 3.0) * 3.0]
        checks.append(within[-1] if within else later[0])
    if all(ok(k) for k in checks) and (stop is None or get(stop) is not None):
        return get(top)
    best, _ = run(lambda k: None if get(k) is None else ok(k), fd_of)
    return None if best is None else get(best)


def _with_x(base: ControllerParams, x: FloatArray) -> ControllerParams:
    """``base`` with ``kp, fd_hz, fi_hz, lp_f_hz`` (and ``lp_zeta`` when ``x`` has five values) at ``exp(x)``."""
    v = np.exp(x)
    zeta = float(v[4]) if len(v) > 4 else base.lowpass.zeta
    return replace(base, kp=float(v[0]), fd_hz=float(v[1]), fi_hz=float(v[2]), lowpass=LowPass(float(v[3]), zeta))


def _x_of(params: ControllerParams, n: int) -> FloatArray:
    """The log-coordinates of :func:`_with_x` (``n`` = 4 or 5)."""
    v = [params.kp, params.fd_hz, params.fi_hz, params.lowpass.f_hz, params.lowpass.zeta]
    return np.log(v[:n])


def design_loop(
    frf: FrequencyResponse,
    rigid: RigidBody,
    base: ControllerParams,
    notches: tuple[Notch, ...],
    bound: SensitivityBound,
    settings: PlacementSettings,
    *,
    f_design_hz: float,
    epsilon_db: float = 0.5,
    also: FrequencyResponse | None = None,
    weights: DisturbanceWeights | None = None,
    shaping: int = 0,
    filter_ratio_max: float = 1.1,
    admit: Callable[[ControllerParams, FrequencyResponse], bool] | None = None,
    unshaped: LoopDesign | None = None,
    on_modes: tuple[Notch, ...] = (),
) -> LoopDesign | None:
    """The best loop of ``kp, fd_hz, fi_hz`` and low-pass frequency with ``notches`` (see the module docstring).

    ``also``: a second FRF every design must pass on as well (the measured one, when ``frf`` is debiased).
    ``weights``: shape the loop for the measured disturbance instead (the module docstring): minimise the
    predicted error power :meth:`DisturbanceWeights.predicted_db` over ``kp, fd_hz, fi_hz`` and the low-pass's
    frequency and damping, from the family member and from D-dominated starts (:data:`SOFT_STARTS`); with
    ``shaping`` (1 or 2), that loop with as many shaping filters added (:func:`~ift_ros.core.tune.shaping.
    add_shaping_filters`, each ``fp / fz`` within ``filter_ratio_max``) when they lower the predicted error.
    ``admit``: a further check every shaped design must pass, given the design and ``frf`` (autotune's gate).
    ``unshaped``: this call's design without ``shaping`` when it is already known (only the filters are added).
    ``on_modes``: the notches of the trusted resonances ``notches`` leaves out, where shaping filters start too.
    Returns ``None`` when no member of the PID family passes the gate with ``|S| <= S_b - margin`` on the FRF.
    """
    f = frf.f_hz
    p = frf.response
    sb = bound.at(f)
    judged = [frf] if also is None or also is frf else [frf, also]
    f_all = np.concatenate([d.f_hz for d in judged])
    p_all = np.concatenate([d.response for d in judged])
    limit_all = bound.at(f_all) - settings.margin_db
    w_obj = (f <= f_design_hz) / f  # log-frequency weights over the design band
    if not w_obj.any():
        raise InvalidParameterError("f_design_hz", f_design_hz, f"must lie above the FRF's first point {f[0]:g} Hz")
    w_obj = w_obj / w_obj.sum()

    def s_db_all(params: ControllerParams) -> FloatArray:
        c = FeedbackResponse(params, (), f_all).response(params.rho_feedback)  # the realised sections' response
        return np.asarray(-20.0 * np.log10(np.abs(1.0 + c * p_all)))

    def passes(params: ControllerParams) -> bool:
        if float(np.max(s_db_all(params) - limit_all)) > 0.0:
            return False
        return all(check_controller(params, d, bound=bound, epsilon_db=epsilon_db).safe for d in judged)

    nyq = 0.5 / base.ts_s
    grid = [float(fc) for fc in np.geomspace(5.0, 0.2 * nyq, 60)]

    def member(fc: float) -> ControllerParams | None:
        try:
            return pid_family(fc, rigid.mass_kg, base, notches, settings.lowpass_zeta)
        except IftRosError:
            return None

    def hint(first: ControllerParams) -> list[bool | None]:
        """Each member's |S| under S_b - margin (to 1e-9 dB), in closed form for the whole family at once."""
        fam = FeedbackResponse(first, ("kp", "fd_hz", "fi_hz", "lp_f_hz"), f_all)
        rho = np.array([_family_rho(fc, rigid.mass_kg, nyq) for fc in grid])
        s_all = -20.0 * np.log10(np.abs(1.0 + fam.response(rho) * p_all))
        ok = np.max(s_all - limit_all, axis=1) <= 1e-9
        return [bool(o) if a else None for o, a in zip(ok, fam.admissible(rho), strict=True)]

    judged_points = _judged_points(judged, bound, settings.margin_db)
    densify = _densifier(judged, judged_points, bound, settings.margin_db)
    if weights is not None and shaping and unshaped is not None:
        design = unshaped
    else:
        best = _crossover_scan(grid, member, passes, hint)
        if best is None:
            return None
        if weights is None:
            return _design_for_bandwidth(best, f, p, sb, f_all, p_all, limit_all, w_obj, passes, nyq)
        design = _design_for_disturbance(best, weights, f, p, sb, judged_points, passes, nyq, densify)
    if shaping:
        lower, upper = _disturbance_box(design.params, nyq)
        shaped = add_shaping_filters(
            design.params,
            shaping,
            weights,
            judged_points,
            lambda q: passes(q) and (admit is None or admit(q, frf)),
            ratio_max=filter_ratio_max,
            lower=lower,
            upper=upper,
            densify=densify,
            on_modes=on_modes,
        )
        if shaped is not None and shaped.objective_db < design.objective_db:
            _, g_db, fc_found = _on_frf(shaped.params, f, p, sb)
            return LoopDesign(shaped.params, shaped.objective_db, g_db, fc_found, shaping=shaping)
    return design


def _judged_points(judged: Sequence[FrequencyResponse], bound: SensitivityBound, margin_db: float) -> JudgedPoints:
    """The judged FRFs' points once each (a debiased FRF repeats the measured one outside its fitted bands) and
    the midpoint of each two of an FRF's (:func:`~ift_ros.core.identify.between_points.between_points`: a design
    that keeps its ``|S|`` under the bound only at the points can peak between them), in frequency order, grouped
    for the constraint (:mod:`ift_ros.core.tune.grouped_margin`)."""
    parts = [(d.f_hz, d.response) for d in judged] + [between_points(d) for d in judged]
    f_all = np.concatenate([f for f, _ in parts])
    p_all = np.concatenate([p for _, p in parts])
    keys = np.stack([f_all, p_all.real, p_all.imag], axis=1)
    _, first = np.unique(keys, axis=0, return_index=True)  # sorted by frequency, then by the response
    f, p = f_all[first], np.asarray(p_all[first], dtype=complex)
    return JudgedPoints(f, p, bound.at(f) - margin_db, GroupedMargin.over([len(first)]))


DENSE_PER_INTERVAL = 16
"""After its polish, a design's ``|S|`` is read at ``DENSE_PER_INTERVAL - 1`` points between each two of an FRF's
(the plant interpolated: :func:`~ift_ros.core.identify.between_points.between_points`)."""
DENSE_SLACK_DB = 0.01
"""How far (dB) ``|S|`` may rise above ``S_b - margin`` at those points before they join the design's constraints."""
DENSE_BAND_DB = 1.0
"""When they join, the dense points of every FRF interval where ``|S|`` comes within this much (dB) of the limit
join with them."""


def _densifier(
    judged: Sequence[FrequencyResponse], points: JudgedPoints, bound: SensitivityBound, margin_db: float
) -> Densify:
    """The :data:`~ift_ros.core.tune.shaping.Densify` of a design judged at ``points`` on the FRFs ``judged``: a
    design constrained at a few points between the FRF's can still peak between those (a sharp shaping filter,
    polished against the bound). Where its ``|S|`` at the dense points (:data:`DENSE_PER_INTERVAL`) rises more than
    :data:`DENSE_SLACK_DB` above the limit, the dense points of every FRF interval where it comes within
    :data:`DENSE_BAND_DB` of the limit join the constraints, and the design is polished again. The band, not the
    peaks alone: a peak held at one point moves to the next in the next design, and which points join must not hang
    on rounding (those the band adds or leaves out are inactive, ``DENSE_BAND_DB`` below the limit)."""
    parts = [between_points(d, DENSE_PER_INTERVAL) for d in judged]
    f_d = np.concatenate([f for f, _ in parts])
    p_d = np.asarray(np.concatenate([q for _, q in parts]), dtype=complex)
    limit_d = bound.at(f_d) - margin_db

    def densify(design: ControllerParams, added: Any) -> tuple[JudgedPoints, Any] | None:
        c = FeedbackResponse(design, (), f_d).response(design.rho_feedback)
        excess = -20.0 * np.log10(np.abs(1.0 + c * p_d)) - limit_d
        if not np.any(excess > DENSE_SLACK_DB):
            return None
        close = (excess > -DENSE_BAND_DB).reshape(-1, DENSE_PER_INTERVAL - 1).any(axis=1)
        mask = np.repeat(close, DENSE_PER_INTERVAL - 1) | (False if added is None else added)
        k = np.nonzero(mask)[0]
        return points.with_points(f_d[k], p_d[k], limit_d[k]), mask

    return densify


def _design_for_bandwidth(
    best: ControllerParams,
    f: FloatArray,
    p: ComplexArray,
    sb: FloatArray,
    f_all: FloatArray,
    p_all: ComplexArray,
    limit_all: FloatArray,
    w_obj: FloatArray,
    passes: Callable[[ControllerParams], bool],
    nyq: float,
) -> LoopDesign:
    """:func:`design_loop` without weights: the mean ``|S|`` over the design band, from the family member."""
    x0 = np.log([best.kp, best.fd_hz, best.fi_hz, best.lowpass.f_hz])
    lo = np.log([1e-3 * best.kp, 0.5, 0.1, 20.0])
    hi = np.log([1e3 * best.kp, 0.3 * nyq, 0.3 * nyq, 0.45 * nyq])

    def at(x: FloatArray) -> ControllerParams | None:
        try:
            return _with_x(best, np.clip(x, lo, hi))
        except IftRosError:
            return None

    # |S| and its gradient in closed form on every judged point; a design is validated only where it is accepted
    loop_all = FeedbackResponse(best, ("kp", "fd_hz", "fi_hz", "lp_f_hz"), f_all)
    n_f = len(f)
    memo: list[tuple[bytes, tuple[FloatArray, FloatArray] | None]] = []

    def sens(x: FloatArray) -> tuple[FloatArray, FloatArray] | None:
        """``|S|_dB`` on ``f_all`` and its gradient in ``x`` (shape (4, M)); None outside the declared ranges."""
        key = np.asarray(x, dtype=float).tobytes()
        if not memo or memo[0][0] != key:
            rho = np.exp(np.clip(x, lo, hi))
            out = None
            if loop_all.admissible(rho):
                sd, ds = loop_all.sensitivity_db(rho, p_all)
                inside = (x >= lo) & (x <= hi)  # the clip holds the value where x leaves the bounds
                out = (sd, ds * (rho * inside)[:, None])
            memo[:] = [(key, out)]
        return memo[0][1]

    def evaluate(x: FloatArray) -> Evaluation | None:
        r = sens(x)
        if r is None:
            return None
        sd, ds = r
        return float(w_obj @ sd[:n_f]), np.asarray(ds[:, :n_f] @ w_obj), np.asarray(limit_all - sd), -ds.T

    def objective(x: FloatArray) -> float:
        r = evaluate(x)
        return OUTSIDE if r is None else r[0]

    x_end, _ = slsqp_design(evaluate, x0, lo, hi, len(f_all))
    chosen = best
    for frac in (1.0, 0.5, 0.25):  # SLSQP may leave the certified region: back along the path to the family point
        q = at(x0 + frac * (x_end - x0))
        if q is not None and passes(q) and objective(_x_of(q, 4)) < objective(x0):
            chosen = q
            break
    sd, g_db, fc_hz = _on_frf(chosen, f, p, sb)
    return LoopDesign(chosen, float(w_obj @ sd), g_db, fc_hz)


def _on_frf(
    params: ControllerParams, f: FloatArray, p: ComplexArray, sb: FloatArray
) -> tuple[FloatArray, float, float]:
    """``|S|_dB`` of ``params`` on the FRF ``p`` at ``f``, its largest excess over ``sb`` (dB), and the crossover:
    where ``|C P|`` first falls below 1 (Hz; the last point when it never does)."""
    loop = realise(params).response(f) * p
    sd = np.asarray(-20.0 * np.log10(np.abs(1.0 + loop)))
    below = np.nonzero(np.abs(loop) < 1.0)[0]
    return sd, float(np.max(sd - sb)), float(f[below[0]]) if below.size else float(f[-1])


SOFT_STARTS = ((1.0, 2.0), (0.5, 2.0), (0.25, 2.0))
"""D-dominated starts of the disturbance design, each ``(crossover factor, fd_hz)``: the family member's crossover
times the factor, reached by the derivative alone on the rigid body (``kp = m w_c 2 pi fd``), ``fi = fd / 20``, the
low-pass at 8 times the crossover with damping 0.3. The loop that rejects a disturbance concentrated above its
crossover keeps its phase near -90 degrees there (``|S| < 1``), which the family's PID does not."""
DISTURBANCE_LOWER = (1e-3, 0.5, 0.01, 20.0, 0.1)
"""Lower bounds of the disturbance design's ``kp`` (times the family member's), ``fd_hz``, ``fi_hz``,
``lp_f_hz`` (Hz) and ``lp_zeta``."""


def lowpass_box(nyq: float) -> tuple[tuple[float, float], tuple[float, float]]:
    """The low-pass every design keeps to: ``(lp_f_hz, lp_zeta)`` from ``(20 Hz, 0.1)`` to ``(0.45 nyq, 2)``
    (``nyq`` the Nyquist frequency, Hz)."""
    return (DISTURBANCE_LOWER[3], DISTURBANCE_LOWER[4]), (0.45 * nyq, 2.0)


def _disturbance_box(best: ControllerParams, nyq: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The disturbance design's box: ``kp`` (N/m), ``fd_hz``, ``fi_hz``, ``lp_f_hz`` (Hz), ``lp_zeta``."""
    k_lo, fd_lo, fi_lo = DISTURBANCE_LOWER[:3]
    (lp_lo, z_lo), (lp_hi, z_hi) = lowpass_box(nyq)
    return (k_lo * best.kp, fd_lo, fi_lo, lp_lo, z_lo), (1e3 * best.kp, 0.3 * nyq, 0.3 * nyq, lp_hi, z_hi)


def _design_for_disturbance(
    best: ControllerParams,
    weights: DisturbanceWeights,
    f: FloatArray,
    p: ComplexArray,
    sb: FloatArray,
    judged: JudgedPoints,
    passes: Callable[[ControllerParams], bool],
    nyq: float,
    densify: Densify | None = None,
) -> LoopDesign:
    """:func:`design_loop` with ``weights``: SLSQP from each start, the lowest predicted error that passes (and,
    with ``densify``, holds its limit between the judged points: :func:`_densifier`)."""
    names = ("kp", "fd_hz", "fi_hz", "lp_f_hz", "lp_zeta")
    lower, upper = _disturbance_box(best, nyq)
    lo, hi = np.log(lower), np.log(upper)
    loop_obj = FeedbackResponse(best, names, weights.f_hz)

    def evaluator(jp: JudgedPoints) -> Callable[[FloatArray], Evaluation | None]:
        loop_all = FeedbackResponse(best, names, jp.f_hz)

        def evaluate(x: FloatArray) -> Evaluation | None:
            """Objective, its gradient, the grouped margins and their Jacobian; None outside the ranges."""
            rho = np.exp(np.clip(x, lo, hi))
            if not loop_obj.admissible(rho):
                return None
            inside = (x >= lo) & (x <= hi)
            so, dso = loop_obj.sensitivity_db(rho, weights.plant)
            sa, dsa = loop_all.sensitivity_db(rho, jp.plant)
            scale = (rho * inside)[:, None]
            g, dg = jp.grouping.fold(jp.limit_db - sa, -(dsa * scale).T)
            return weights.predicted_db(so), weights.predicted_db_gradient(so, dso * scale), g, dg

        return evaluate

    evaluate = evaluator(judged)

    def at(x: FloatArray) -> ControllerParams | None:
        try:
            return _with_x(best, np.clip(x, lo, hi))
        except IftRosError:
            return None

    def objective(q: ControllerParams) -> float:
        r = evaluate(_x_of(q, 5))
        return 1e3 if r is None else r[0]

    m_w = best.kp * math.sqrt(10.0) / (2.0 * math.pi * max(best.fd_hz * 3.0, 1e-9))  # m w_c of the family member
    fc_hz = best.fd_hz * 3.0
    starts = [_x_of(best, 5)]
    for factor, fd in SOFT_STARTS:
        fc = factor * fc_hz
        kp = (m_w * factor) * (2.0 * math.pi * fd)
        starts.append(np.log([kp, fd, fd / 20.0, min(8.0 * fc, 0.45 * nyq), 0.3]))

    chosen, chosen_obj = best, objective(best)
    found = lowest_of_starts(
        evaluate,
        starts,
        lo,
        hi,
        judged.grouping.n_groups,
        passes_at(at, passes),
        below=chosen_obj,
        tighten=exchange(at, evaluator, densify),
    )
    if found is not None:
        q = at(found[0])
        assert q is not None  # passes_at held
        chosen, chosen_obj = q, objective(q)
    _, g_db, fc_found = _on_frf(chosen, f, p, sb)
    return LoopDesign(chosen, chosen_obj, g_db, fc_found)


@dataclass(frozen=True)
class Placement:
    """What :func:`place_controller` read off the FRF and designed.

    Attributes
    ----------
    rigid : RigidBody
    resonances : tuple of Resonance
        Every peak found, trusted or not.
    notched : tuple of int
        Indices into ``resonances`` that got a notch, in the order of the controller's notches.
    design : LoopDesign
    tried : tuple of (tuple of int, float)
        Each notch set tried and its objective (dB), in the order tried (without shaping filters).
    frf : FrequencyResponse or None
        The FRF the design judged ``|S|`` on: :func:`~ift_ros.core.identify.resonances.debiased_frf` of the measured
        one (the measured one when no resonance was fitted).
    """

    rigid: RigidBody
    resonances: tuple[Resonance, ...]
    notched: tuple[int, ...]
    design: LoopDesign
    tried: tuple[tuple[tuple[int, ...], float], ...] = field(default=())
    frf: FrequencyResponse | None = None

    @property
    def params(self) -> ControllerParams:
        return self.design.params

    @property
    def shaping_filters(self) -> tuple[Notch, ...]:
        """The controller's shaping filters (its last notches; the first ones sit on ``notched``)."""
        n = self.design.shaping
        return self.params.notches[len(self.params.notches) - n :] if n else ()


def place_controller(
    frf: FrequencyResponse,
    start: ControllerParams,
    bound: SensitivityBound,
    settings: PlacementSettings | None = None,
    *,
    epsilon_db: float = 0.5,
    filter_ratio_max: float = 1.1,
    admit: Callable[[ControllerParams, FrequencyResponse], bool] | None = None,
) -> Placement:
    """Design ``C_PID C_LP prod N_i`` from ``frf`` alone (see the module docstring); ``start``, the controller in
    force while ``frf`` was measured, supplies the sample time, the eq. (30) notch-gain reading and the feedforward,
    which are kept, and the loop the Welch kernel acted on
    (:func:`~ift_ros.core.identify.resonances.refine_resonances`).

    A loop shaped for the disturbance then tries shaping filters (``settings.shaped_filters``): for each number of
    notches kept, from all those chosen down to none (the ones that helped most first), it adds filters up to
    ``shaped_filters`` in all, each ``fp / fz`` within ``filter_ratio_max`` and accepted by ``admit`` (autotune's
    gate, given the design and the debiased FRF), and keeps the lowest predicted error.

    Raises
    ------
    FrfError
        If the FRF shows no rigid body, or no loop of the family passes on it.
    """
    st = settings or PlacementSettings()
    rigid = fit_rigid_body(frf)
    resonances = find_resonances(frf, rigid, st)
    if st.welch_fit:
        resonances = refine_resonances(frf, rigid, resonances, start)
    work = debiased_frf(frf, resonances)
    trusted = [i for i, r in enumerate(resonances) if r.trusted]
    f_design = st.f_design_hz or (min(resonances[i].f_hz for i in trusted) if trusted else 1000.0)
    nyq = 0.5 / start.ts_s
    notch_of = {i: place_notch(resonances[i], nyquist_hz=nyq) for i in trusted}
    weights = None
    if st.for_disturbance and frf.noise is not None:
        weights = disturbance_weights(frf.noise, work, start, rigid.mass_kg)

    designs: dict[tuple[tuple[int, ...], int], LoopDesign | None] = {}

    def design(chosen: Sequence[int], shaping: int = 0) -> LoopDesign | None:
        key = (tuple(chosen), shaping)
        if key not in designs:
            unshaped = design(chosen) if shaping else None
            designs[key] = design_loop(
                work,
                rigid,
                start,
                tuple(notch_of[i] for i in chosen),
                bound,
                st,
                f_design_hz=f_design,
                epsilon_db=epsilon_db,
                also=frf,
                weights=weights,
                shaping=shaping,
                filter_ratio_max=filter_ratio_max,
                admit=admit,
                unshaped=unshaped,
                on_modes=tuple(notch_of[i] for i in trusted if i not in chosen) if shaping else (),
            )
        return designs[key]

    chosen: list[int] = []
    added: list[int] = []  # the chosen notches in the order the greedy added them
    current = design(chosen)
    tried: list[tuple[tuple[int, ...], float]] = [((), current.objective_db if current else math.inf)]
    while len(chosen) < st.max_notches:  # greedy: add the notch that lowers the objective most
        best_i, best_d = None, current
        for i in trusted:
            if i in chosen:
                continue
            d = design(sorted([*chosen, i], key=lambda k: resonances[k].f_hz))
            tried.append((tuple(sorted([*chosen, i])), d.objective_db if d else math.inf))
            if d is not None and (best_d is None or d.objective_db < best_d.objective_db - 0.05):
                best_i, best_d = i, d
        if best_i is None:
            break
        chosen = sorted([*chosen, best_i], key=lambda k: resonances[k].f_hz)
        added.append(best_i)
        current = best_d
    if current is None:
        raise FrfError("no PID x low-pass loop passes the gate with |S| <= S_b - margin on the measured FRF")
    if weights is not None:
        for keep in range(min(len(added), st.shaped_filters - 1), -1, -1):
            kept = sorted(added[:keep], key=lambda k: resonances[k].f_hz)
            d = design(kept, min(st.shaped_filters - keep, 2))
            if d is not None and d.shaping and d.objective_db < current.objective_db:
                chosen, current = kept, d
    return Placement(rigid, resonances, tuple(chosen), current, tuple(tried), work)

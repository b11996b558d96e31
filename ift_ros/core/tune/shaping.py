"""Shaping filters: second-order filters placed for the measured disturbance, not on a mode.

A loop shaped for the disturbance (:mod:`ift_ros.core.tune.disturbance_weights`) has ``kp``, ``fd``, ``fi`` and the
low-pass tuned with the resonance notches fixed. A motion engineer also places filters that are not on a mode: a
lead-lag pair or a shallow notch that buys phase where the loop needs it and gain where the disturbance is, so the
loop rejects more under the same ``|S|`` bound. :func:`add_shaping_filters` adds ``n`` such filters, each with its
zero and pole frequency and damping free under autotune's structure rules (``1/r <= fp/fz <= r``,
``zeta_z <= zeta_p``), designed jointly with ``kp``, ``fd``, ``fi`` and the low-pass's frequency and damping:

* objective: the predicted error power :meth:`~ift_ros.core.tune.disturbance_weights.DisturbanceWeights.predicted_db`,
  with closed-form gradients (:class:`~ift_ros.core.model.loop_response.FeedbackResponse`);
* constraint: ``|S|_dB <= S_b - margin`` on every judged point, folded into soft minima per group of points
  (:mod:`ift_ros.core.tune.grouped_margin`);
* coordinates: ``log kp, log fd, log fi, log lp_f, log lp_zeta``, then per filter ``log fz, log(fp/fz),
  log zeta_p, log(zeta_z/zeta_p)``, so the structure rules are the box's bounds;
* SLSQP from each start (:func:`filter_starts`: the filters' zero frequencies on :data:`START_HZ`, ``fp = fz``,
  ``zeta_p`` 0.5, depth 0.3, and a filter on each trusted resonance the loop leaves without a notch, as its notch;
  where the loop's low-pass lies well below the top of its box, the filters at :data:`START_HZ` again with the
  low-pass at the top); the lowest predicted error whose design passes (``passes``: every point and the safety
  gate).

The search uses the FRF and the measured disturbance alone, as the rest of the placement does.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ift_ros.core.model.controllers import ControllerParams, Notch
from ift_ros.core.model.loop_response import FeedbackResponse
from ift_ros.core.model.lti import ComplexArray, FloatArray
from ift_ros.core.tune.disturbance_weights import DisturbanceWeights
from ift_ros.core.tune.grouped_margin import GroupedMargin
from ift_ros.core.tune.slsqp_design import Evaluation, Tightened, lowest_of_starts
from ift_ros.errors import IftRosError, InvalidParameterError

START_HZ = (60.0, 163.0, 445.0, 1212.0)
"""The filters' starting zero frequencies (Hz), a log grid over the band where a stage's loop is shaped: one filter
starts at each, two at each pair."""
START_ZETA_P = 0.5
START_DEPTH = 0.3
START_LOWPASS_ZETA = 0.7
"""The low-pass damping of the starts with the low-pass at the top of its box."""
LOWPASS_APART = math.log(1.5)
"""Those starts are added when the loop's low-pass lies more than this (log units) below the top of its box..."""
RESONANT_ZETA = 1.0 / math.sqrt(2.0)
"""... and its damping is below this: it peaks (a shaping element, not a roll-off)."""
KP_RANGE = 10.0
"""``kp`` stays within this factor of the loop's it starts from."""
FILTER_HZ_LO = 50.0
"""Lowest zero frequency of a shaping filter (Hz)."""
ZETA_P = (0.005, 2.0)
DEPTH_LO = 0.003
"""Smallest ``zeta_z / zeta_p``."""
LOOP_NAMES = ("kp", "fd_hz", "fi_hz", "lp_f_hz", "lp_zeta")


@dataclass(frozen=True)
class JudgedPoints:
    """Where a design's ``|S|`` is constrained: the judged FRFs' points, concatenated.

    Attributes
    ----------
    f_hz : ndarray, shape (M,)
    plant : ndarray of complex, shape (M,)
        The FRFs' responses there (m/N).
    limit_db : ndarray, shape (M,)
        ``S_b - margin`` there (dB).
    grouping : GroupedMargin
        How the points fold into constraints.
    """

    f_hz: FloatArray
    plant: ComplexArray
    limit_db: FloatArray
    grouping: GroupedMargin

    def with_points(self, f_hz: FloatArray, plant: ComplexArray, limit_db: FloatArray) -> JudgedPoints:
        """These points and ``f_hz`` (shape (K,), with their plant and limit) after them, as one group more."""
        g = self.grouping
        grouping = GroupedMargin(np.append(g.starts, g.n_points).astype(np.intp), g.n_points + len(f_hz), g.tau_db)
        return JudgedPoints(
            np.concatenate([self.f_hz, f_hz]),
            np.concatenate([self.plant, plant]),
            np.concatenate([self.limit_db, limit_db]),
            grouping,
        )


Densify = Callable[[ControllerParams, Any], "tuple[JudgedPoints, Any] | None"]
"""``(design, added) -> (points, added)``: the judged points with those added where ``design`` breaks its limit
between them, on top of those ``added`` before (None the first time), or None where it breaks none (the
``tighten`` of :func:`~ift_ros.core.tune.slsqp_design.lowest_of_starts`)."""


@dataclass(frozen=True)
class ShapedLoop:
    """A loop with its shaping filters and its predicted error.

    Attributes
    ----------
    params : ControllerParams
        The loop's notches first, then the shaping filters.
    objective_db : float
        Its predicted error power (dB relative to no feedback).
    """

    params: ControllerParams
    objective_db: float


class ShapingProblem:
    """The design of ``loop`` with ``n_filters`` shaping filters added, in the coordinates of the module docstring.

    Parameters
    ----------
    loop : ControllerParams
        The loop to extend; its notches stay as they are.
    n_filters : int
        Filters to add (1 or 2).
    weights : DisturbanceWeights
    judged : JudgedPoints
    ratio_max : float
        ``r`` of the structure rule ``1/r <= fp/fz <= r`` (>= 1).
    lower, upper : tuple of 5 float
        The disturbance design's box: ``kp`` (ignored: ``kp`` stays within :data:`KP_RANGE` of ``loop``'s), then
        ``fd_hz``, ``fi_hz``, ``lp_f_hz`` (Hz) and ``lp_zeta``.

    Attributes
    ----------
    names : tuple of str
        The parameters designed, :data:`LOOP_NAMES` then each filter's ``fz_hz, fp_hz, zeta_z, zeta_p``.
    lo, hi : ndarray, shape (n,)
        The box in the design's coordinates ``x``.
    """

    def __init__(
        self,
        loop: ControllerParams,
        n_filters: int,
        weights: DisturbanceWeights,
        judged: JudgedPoints,
        *,
        ratio_max: float,
        lower: tuple[float, ...],
        upper: tuple[float, ...],
    ) -> None:
        if n_filters not in (1, 2):
            raise InvalidParameterError("n_filters", n_filters, "must be 1 or 2")
        if not (math.isfinite(ratio_max) and ratio_max >= 1.0):
            raise InvalidParameterError("ratio_max", ratio_max, "must be finite and >= 1")
        self.loop, self.n_filters, self.weights, self.judged = loop, n_filters, weights, judged
        nyq = 0.5 / loop.ts_s
        first = len(loop.notches) + 1
        names = list(LOOP_NAMES)
        for i in range(first, first + n_filters):
            names += [f"notch{i}.fz_hz", f"notch{i}.fp_hz", f"notch{i}.zeta_z", f"notch{i}.zeta_p"]
        self.names = tuple(names)
        # log rho = A x; per filter (log fz, log fp/fz, log zeta_p, log depth) -> (log fz, log fp, log zz, log zp)
        a = np.eye(len(names))
        block = np.array([[1.0, 0, 0, 0], [1, 1, 0, 0], [0, 0, 1, 1], [0, 0, 1, 0]])
        for j in range(n_filters):
            k = len(LOOP_NAMES) + 4 * j
            a[k : k + 4, k : k + 4] = block
        self._a = a
        lr = math.log(ratio_max)
        lo = [math.log(loop.kp / KP_RANGE), *np.log(lower[1:])]
        hi = [math.log(loop.kp * KP_RANGE), *np.log(upper[1:])]
        for _ in range(n_filters):
            lo += [math.log(FILTER_HZ_LO), -lr, math.log(ZETA_P[0]), math.log(DEPTH_LO)]
            hi += [math.log(0.95 * nyq / ratio_max), lr, math.log(ZETA_P[1]), 0.0]
        self.lo, self.hi = np.array(lo), np.array(hi)
        base = self._seeded(START_HZ[:n_filters])
        self._on_weights = FeedbackResponse(base, names, weights.f_hz)
        self._on_judged = FeedbackResponse(base, names, judged.f_hz)

    def _seeded(self, fz_hz: tuple[float, ...]) -> ControllerParams:
        return replace(self.loop, notches=self.loop.notches + tuple(map(start_filter, fz_hz)))

    def start(self, fz_hz: tuple[float, ...]) -> FloatArray:
        """The start with the filters' zeros at ``fz_hz`` (:func:`start_filter`), inside the box."""
        return self.start_at(tuple(map(start_filter, fz_hz)))

    def start_at(self, filters: tuple[Notch, ...]) -> FloatArray:
        """The start with the added filters at ``filters`` (``n_filters`` of them), held to the box."""
        rho = replace(self.loop, notches=self.loop.notches + filters).feedback_vector(self.names)
        return np.asarray(np.clip(np.linalg.solve(self._a, np.log(rho)), self.lo, self.hi))

    def evaluate(self, x: FloatArray) -> Evaluation | None:
        """The predicted error (dB), its gradient, the grouped margins (dB) and their Jacobian at ``x`` (held to
        the box); ``None`` outside the parameters' declared ranges."""
        a = self._a
        rho = np.exp(a @ np.clip(x, self.lo, self.hi))
        if not self._on_weights.admissible(rho):
            return None
        inside = ((x >= self.lo) & (x <= self.hi)).astype(float)  # the clip holds the value where x leaves the box
        w, judged = self.weights, self.judged
        so, dso = self._on_weights.sensitivity_db(rho, w.plant)
        sa, dsa = self._on_judged.sensitivity_db(rho, judged.plant)
        grad = inside * (a.T @ w.predicted_db_gradient(so, dso * rho[:, None]))
        g, dg = judged.grouping.fold(judged.limit_db - sa, -(a.T @ (dsa * rho[:, None])).T * inside)
        return w.predicted_db(so), np.asarray(grad), g, dg

    def params(self, x: FloatArray) -> ControllerParams | None:
        """The controller at ``x`` (held to the box); ``None`` when it is not a valid controller."""
        try:
            return self._on_judged.params(np.exp(self._a @ np.clip(x, self.lo, self.hi)))
        except IftRosError:
            return None


def start_filter(fz_hz: float) -> Notch:
    """A start's added filter with its zero at ``fz_hz``: ``fp = fz``, ``zeta_p`` 0.5, depth 0.3."""
    return Notch(fz_hz, START_DEPTH * START_ZETA_P, fz_hz, START_ZETA_P)


def filter_starts(n_filters: int, on_modes: tuple[Notch, ...] = ()) -> list[tuple[Notch, ...]]:
    """The added filters of each start: :func:`start_filter` at :data:`START_HZ`, one at each, two at each pair;
    then those with a filter on a mode: each of ``on_modes`` (a trusted resonance's notch) alone (one filter), or
    with each later one of ``on_modes`` and with each filter at :data:`START_HZ` (two filters).

    A mode's notch is a start because the filter the loop needs there is often that notch reshaped, not a notch
    dropped: its pole moved off the zero (``fp / fz`` up to the structure rule's ratio), deeper or shallower, which
    no start away from the mode reaches under the ``|S|`` constraint the mode makes sharp.
    """
    generic = list(map(start_filter, START_HZ))
    starts = list(itertools.combinations(generic, n_filters))
    for k, mode in enumerate(on_modes):
        if n_filters == 1:
            starts.append((mode,))
        else:
            starts += [(mode, other) for other in [*on_modes[k + 1 :], *generic]]
    return starts


def passes_at(
    params_at: Callable[[FloatArray], ControllerParams | None], passes: Callable[[ControllerParams], bool]
) -> Callable[[FloatArray], bool]:
    """``passes`` of the design at ``x`` (``params_at(x)``; False where that is no valid controller): the
    ``passes`` of :func:`~ift_ros.core.tune.slsqp_design.lowest_of_starts`."""
    return lambda x: (q := params_at(x)) is not None and passes(q)


def exchange(
    params_at: Callable[[FloatArray], ControllerParams | None],
    on: Callable[[JudgedPoints], Callable[[FloatArray], Evaluation | None]],
    densify: Densify | None,
) -> Callable[[FloatArray, Any], Tightened | None] | None:
    """The ``tighten`` of :func:`~ift_ros.core.tune.slsqp_design.lowest_of_starts` for a design whose controller at
    ``x`` is ``params_at(x)`` and whose evaluation judged at ``points`` is ``on(points)``: the points ``densify``
    adds where the design breaks its limit between them (None without ``densify``)."""
    if densify is None:
        return None

    def tighten(x: FloatArray, added: Any) -> Tightened | None:
        q = params_at(x)
        more = None if q is None else densify(q, added)
        if more is None:
            return None
        points, added = more
        return on(points), points.grouping.n_groups, added

    return tighten


def add_shaping_filters(
    loop: ControllerParams,
    n_filters: int,
    weights: DisturbanceWeights,
    judged: JudgedPoints,
    passes: Callable[[ControllerParams], bool],
    *,
    ratio_max: float,
    lower: tuple[float, ...],
    upper: tuple[float, ...],
    densify: Densify | None = None,
    on_modes: tuple[Notch, ...] = (),
) -> ShapedLoop | None:
    """``loop`` with ``n_filters`` shaping filters added and redesigned (see the module docstring and
    :class:`ShapingProblem` for the parameters); ``passes``: whether a design passes on every judged point and
    the safety gate; ``densify``: the judged points with those added where a design breaks its limit between them
    (:data:`Densify`); ``on_modes``: the notches of the FRF's trusted resonances ``loop`` does not carry, each a
    start of a filter too (:func:`filter_starts`).

    Returns
    -------
    ShapedLoop or None
        The lowest predicted error that passes; ``None`` when no start ends in a design that passes.
    """
    problem = ShapingProblem(loop, n_filters, weights, judged, ratio_max=ratio_max, lower=lower, upper=upper)

    def on(points: JudgedPoints) -> Callable[[FloatArray], Evaluation | None]:
        return ShapingProblem(loop, n_filters, weights, points, ratio_max=ratio_max, lower=lower, upper=upper).evaluate

    starts = [problem.start_at(filters) for filters in filter_starts(n_filters, on_modes)]
    lp_top = math.log(upper[3])
    if abs(starts[0][3] - lp_top) > LOWPASS_APART and loop.lowpass.zeta < RESONANT_ZETA:
        # the loop's low-pass is doing a filter's job (a resonant one, below the disturbance): the filters at
        # START_HZ start again with it out of their way
        for generic in starts[: math.comb(len(START_HZ), n_filters)]:  # filter_starts lists them first
            x0 = generic.copy()
            x0[3], x0[4] = lp_top, math.log(START_LOWPASS_ZETA)
            starts.append(np.clip(x0, problem.lo, problem.hi))
    found = lowest_of_starts(
        problem.evaluate,
        starts,
        problem.lo,
        problem.hi,
        judged.grouping.n_groups,
        passes_at(problem.params, passes),
        tighten=exchange(problem.params, on, densify),
    )
    if found is None:
        return None
    q = problem.params(found[0])
    assert q is not None  # passes_at held
    return ShapedLoop(q, found[1])

"""The yardstick for autotune: the best controller of a given structure found offline *with the true plant*.

Nothing here is available to a tuner: it simulates the true stage and evaluates ``|S|`` on the true plant. For a
structure (a controller whose lowpass, notch dampings and feedforward are kept) and the parameters autotune refines
(``kp, fd_hz, fi_hz`` and the notches' ``fz_hz``, ``fp_hz``), :func:`best_controller` minimises the expected
``J_e`` under the same bound autotune keeps, ``max |S| <= S_b - margin`` on the true plant, and the same notch
structure rule (``1/r <= fp/fz <= r``).

The expected ``J_e`` is estimated with common random numbers: the mean ``J_e`` over a fixed set of experiment ids
(:func:`evaluation_cost`), so it is a smooth, deterministic function of the parameters that an optimiser can
descend, and every controller compared is judged on the same disturbance realisations.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.optimize as opt

from ift_ros.core.emulate.testbed import SimulatedTestbed, StageModel
from ift_ros.core.identify.stability import closed_loop_poles
from ift_ros.core.model.controllers import ControllerParams, realise
from ift_ros.core.model.lti import FloatArray
from ift_ros.core.model.trajectories import JerkProfile
from ift_ros.core.study.true_sensitivity import true_grid
from ift_ros.core.tune.ift import SensitivityBound
from ift_ros.core.tune.tuning import window_mask
from ift_ros.errors import IftRosError

EVALUATION_IDS = (900_001, 900_002, 900_003, 900_004)
"""Experiment ids (disturbance realisations) of :func:`evaluation_cost`, apart from any campaign's."""


def evaluation_cost(
    stage: StageModel,
    trajectory: JerkProfile,
    params: ControllerParams,
    window: tuple[str, ...],
    ids: Sequence[int] = EVALUATION_IDS,
) -> float:
    """Mean ``J_e`` (m^2) of ``params`` on the true ``stage`` over the experiments ``ids``; ``inf`` if one aborts."""
    tb = SimulatedTestbed(stage, trajectory, params)
    total = 0.0
    for i in ids:
        tr = tb.run(experiment_id=int(i), kind="oracle")
        if not tr.ok:
            return math.inf
        e = tr.e_m[window_mask(tr, trajectory, window)]
        total += float(e @ e) / (2.0 * len(e))
    return total / len(ids)


@dataclass(frozen=True)
class OracleResult:
    """The best controller found with the true plant.

    Attributes
    ----------
    params : ControllerParams
    cost_e : float
        Its :func:`evaluation_cost` (m^2).
    max_s_db : float
        ``max |S|`` on the true plant (dB), on the search grid.
    starts : int
        Optimiser starts tried.
    """

    params: ControllerParams
    cost_e: float
    max_s_db: float
    starts: int


def best_controller(
    stage: StageModel,
    trajectory: JerkProfile,
    starts: Sequence[ControllerParams],
    names: tuple[str, ...],
    bound: SensitivityBound,
    *,
    margin_db: float,
    window: tuple[str, ...],
    notch_ratio_max: float = 1.1,
    ids: Sequence[int] = EVALUATION_IDS,
    maxiter: int = 60,
) -> OracleResult:
    """Minimise :func:`evaluation_cost` over ``names`` from each of ``starts`` (SLSQP in log coordinates) subject
    to ``max |S|_dB <= S_b - margin_db`` on the true plant and ``1/r <= fp/fz <= r`` for each notch; the best
    feasible, closed-loop stable result over the starts (a start itself counts when it is feasible)."""
    plant = stage.plant
    f = true_grid(plant.ts_s, 12000)
    p = plant.response(f)
    limit = bound.at(f) - margin_db
    a = plant.ss

    def s_db(q: ControllerParams) -> FloatArray:
        return np.asarray(-20.0 * np.log10(np.abs(1.0 + realise(q).response(f) * p)))

    def cost_of(q: ControllerParams) -> float:
        return evaluation_cost(stage, trajectory, q, window, ids)

    def feasible(q: ControllerParams) -> bool:
        if float(np.max(s_db(q) - limit)) > 1e-6:
            return False
        return bool(np.max(np.abs(closed_loop_poles(a.a, a.b, a.c, realise(q)))) < 1.0)

    best: tuple[ControllerParams, float] | None = None
    for start in starts:
        for q, j in _optimise_from(start, names, s_db, limit, notch_ratio_max, maxiter, cost_of):
            if feasible(q) and (best is None or j < best[1]):  # SLSQP's end may cost more than its start
                best = (q, j)
    if best is None:
        raise IftRosError("no feasible start for the oracle: every start violates the bound on the true plant")
    return OracleResult(best[0], best[1], float(np.max(s_db(best[0]))), len(starts))


def _optimise_from(
    start: ControllerParams,
    names: tuple[str, ...],
    s_db: Callable[[ControllerParams], FloatArray],
    limit: FloatArray,
    notch_ratio_max: float,
    maxiter: int,
    cost_of: Callable[[ControllerParams], float],
) -> list[tuple[ControllerParams, float]]:
    """SLSQP from ``start``: the optimum then the start, each with its cost (those that are valid controllers)."""
    x0 = np.log(start.feedback_vector(names))
    cache: dict[bytes, float] = {}

    def at(x: FloatArray) -> ControllerParams | None:
        try:
            return start.with_feedback_vector(names, np.exp(np.clip(x, -60.0, 60.0)))
        except IftRosError:
            return None

    def cost(x: FloatArray) -> float:
        key = np.asarray(x).tobytes()
        if key not in cache:
            q = at(x)
            cache[key] = math.inf if q is None else cost_of(q)
        return cache[key]

    j0 = cost(x0)
    scale = j0 if math.isfinite(j0) and j0 > 0 else 1.0

    def objective(x: FloatArray) -> float:
        j = cost(x)
        return 1e6 if not math.isfinite(j) else math.log(j / scale)

    def margin(x: FloatArray) -> FloatArray:
        q = at(x)
        return np.full(len(limit), -1e3) if q is None else np.asarray(limit - s_db(q))

    cons: list[opt.NonlinearConstraint | opt.LinearConstraint] = [opt.NonlinearConstraint(margin, 0.0, np.inf)]
    rows = []
    for i in range(len(start.notches)):
        key_z, key_p = f"notch{i + 1}.fz_hz", f"notch{i + 1}.fp_hz"
        if key_z in names and key_p in names:
            r1 = np.zeros(len(names))
            r1[names.index(key_z)], r1[names.index(key_p)] = 1.0, -1.0  # |log fz - log fp| <= log r
            rows.append(r1)
    if rows:
        lr = math.log(notch_ratio_max)
        cons.append(opt.LinearConstraint(np.array(rows), -lr, lr))
    res = opt.minimize(
        objective, x0, method="SLSQP", constraints=cons, options={"maxiter": maxiter, "ftol": 1e-7, "eps": 1e-4}
    )
    out = []
    for x in (np.asarray(res.x, dtype=float), x0):
        q = at(x)
        if q is not None:
            out.append((q, cost(x)))
    return out

"""An independent yardstick for autotune: the best controller of the project's whole family, found with the true plant.

:func:`~ift_ros.core.study.oracle.best_controller` refines the structure a campaign placed, from the campaign's own
sets, so it measures the refinement's last steps. :func:`family_oracle` knows nothing of any campaign: it searches
``C_PID C_LP prod N_i`` with up to two second-order filters ``N_i`` (paper 1 eqs. 28-30) globally, by
:func:`scipy.optimize.differential_evolution` (seeded, serial, deterministic) and SLSQP finishes, over bounds
derived from the true plant's rigid-body mass and the Nyquist frequency alone.

The problem (:class:`FamilyProblem`) is the one a campaign promises to solve, judged as the study judges it:

* the cost is :func:`~ift_ros.core.study.oracle.evaluation_cost`: the mean ``J_e`` (m^2) over the fixed
  realisations :data:`~ift_ros.core.study.oracle.EVALUATION_IDS` on the campaign's window;
* the bound is ``max |S| <= S_b - margin`` on the true plant (a 12000-point grid in the search, then
  :func:`~ift_ros.core.study.true_sensitivity.true_sensitivity`, the study's judge with its refined peaks, for the
  pick), with every closed-loop eigenvalue strictly inside the unit circle;
* each filter obeys autotune's structure rules: ``1/r <= fp/fz <= r`` and ``zeta_z <= zeta_p`` (with ``fp != fz``
  a skewed notch: its gain rises near ``fp`` as it falls near ``fz``); a filter with ``fz = fp`` and
  ``zeta_z = zeta_p`` is the identity, so a structure with more filters contains the ones with fewer.

Each structure (0, 1 and 2 filters) is searched by its own differential evolution, then finished by SLSQP from the
best members of its last population and from the picks of the smaller structures, embedded with identity filters
(:meth:`FamilySpace.embed`), so a structure with more filters never ends worse. The 0-filter one is the best plain
``PID x LP`` (:attr:`FamilyOracleResult.plain`), which autotune must never end worse than. The search is global but
not exhaustive: its pick is an upper bound on the family's best ``J_e``.

The fast error path
-------------------
A candidate's ``J_e`` needs four closed-loop runs. :class:`FastEvaluator` draws each realisation's loop inputs
(reference, feedforward, disturbance, noise) once and runs the emulator's compiled loop
(:func:`~ift_ros.core.emulate.simulate.simulate`) on them for each candidate: the same operations in the same order
as :meth:`~ift_ros.core.emulate.testbed.SimulatedTestbed.run`, so its ``J_e`` equals ``evaluation_cost`` bit for
bit, interlocks, force ripple and cable force included (about 0.6 ms a run of 5251 samples here, against 5 ms for
a full evaluation that redraws the inputs). Filtering the inputs through the loop's ``S`` and ``P S``
(``scipy.signal.sosfilt``) would be no faster than that recursion and would only agree to a tolerance.

The least-squares feedforward (:meth:`FastEvaluator.least_squares`) uses the loop's linearity in
``u_ff = sum_k theta_k r_k`` over the gains it fits (by default every gain autotune tunes on the trajectory,
:func:`~ift_ros.core.tune.autotune.feedforward_gains`: ``ff_acc a_r + ff_vel v_r + ff_jerk j_r`` and ``ff_snap s_r``
on a fourth-order reference; no force ripple on the stage): ``e = e_0 + sum_k (theta_k - b_k) e_k``, with ``e_0``
each realisation's error with the base controller's gains ``b`` and ``e_k`` the response to the regressor ``r_k``
alone (the same for every realisation), so the mean ``J_e`` is a quadratic in ``theta`` minimised in closed form.
Superposing around ``b`` rather than zero keeps the terms summed near the size of the error left (a loop soft at
low frequency errs by 1e5 times more without feedforward, and the rounding of that sum would show at 1e-9). Its
errors equal the full simulation of the solved feedforward to a few ulps of the reference position, the rounding of
``e = r - y`` in the simulation itself (``tests/core/study/test_family_oracle.py``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.optimize as opt

from ift_ros.core.emulate.simulate import Interlocks, LoopInputs, simulate
from ift_ros.core.emulate.testbed import SimulatedTestbed, StageModel
from ift_ros.core.emulate.trace import Trace
from ift_ros.core.identify.stability import closed_loop_poles
from ift_ros.core.model.controllers import FEEDFORWARD_NAMES, ControllerParams, LowPass, Notch, realise
from ift_ros.core.model.lti import FloatArray
from ift_ros.core.model.plants import DiscretePlant
from ift_ros.core.model.trajectories import JerkProfile
from ift_ros.core.study.oracle import EVALUATION_IDS, evaluation_cost
from ift_ros.core.study.true_sensitivity import TrueSensitivity, true_grid, true_sensitivity
from ift_ros.core.tune.autotune import feedforward_gains
from ift_ros.core.tune.feedforward import feedforward_regressors
from ift_ros.core.tune.ff_tuning import check_feedforward_reference
from ift_ros.core.tune.ift import SensitivityBound
from ift_ros.core.tune.tuning import window_mask
from ift_ros.errors import IftRosError, InvalidParameterError

FEEDFORWARD_MODES = ("kept", "least_squares")
"""How a candidate's feedforward is chosen: the problem's base controller's, or the least-squares one."""
SEARCH_GRID_POINTS = 12000
"""Points of the log-spaced grid (:func:`~ift_ros.core.study.true_sensitivity.true_grid`) the search judges ``|S|``
on; the pick is judged again with the study's refined peaks."""
FINISH_CUSHION_DB = 1e-3
"""The finish keeps ``|S|`` this far inside the bound on the search grid (dB): SLSQP may end on the constraint's
far side by its tolerance, and the study's judge refines peaks between the grid's points."""
JUDGE_TOLERANCE_DB = 1e-6
"""The pick may exceed ``S_b - margin`` by this much on the study's judge (dB), SLSQP's constraint tolerance."""


def rigid_mass_kg(plant: DiscretePlant, f_hz: float = 10.0) -> float:
    """The rigid-body mass ``1 / (|P| w^2)`` read off the true plant at ``f_hz`` (kg): the scale of ``kp``'s bounds.

    At 10 Hz a stage's viscous term and its modes (hundreds of Hz and up) change it by a few per cent, which the
    search's bounds (a decade and a half of crossover) do not notice.
    """
    w = 2.0 * math.pi * f_hz
    return float(1.0 / (abs(complex(plant.response(np.array([f_hz]))[0])) * w * w))


# -- the fast error path --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FeedforwardFit:
    """The least-squares feedforward of one feedback controller.

    Attributes
    ----------
    names : tuple of str
        The gains fitted (a subset of :data:`~ift_ros.core.model.controllers.FEEDFORWARD_NAMES`).
    feedforward : tuple of float
        Every gain of :data:`~ift_ros.core.model.controllers.FEEDFORWARD_NAMES` (``ff_acc`` N s^2/m, ``ff_vel``
        N s/m, ``ff_jerk`` N s^3/m, ``ff_snap`` N s^4/m) that ``cost_e`` is taken with: the fitted ones solved
        (NaN when a run ended on a non-finite value), the others the evaluator's base values.
    cost_e : float
        The mean ``J_e`` (m^2) over the realisations with it; ``inf`` when an interlock would trip.
    """

    names: tuple[str, ...]
    feedforward: tuple[float, ...]
    cost_e: float

    @property
    def gains(self) -> dict[str, float]:
        """Every feedforward gain by name."""
        return dict(zip(FEEDFORWARD_NAMES, self.feedforward, strict=True))

    @property
    def values(self) -> tuple[float, ...]:
        """The fitted gains, in the order of ``names``."""
        g = self.gains
        return tuple(g[n] for n in self.names)

    @property
    def ff_acc(self) -> float:
        """N s^2/m."""
        return self.gains["ff_acc"]

    @property
    def ff_vel(self) -> float:
        """N s/m."""
        return self.gains["ff_vel"]

    def applied(self, params: ControllerParams) -> ControllerParams:
        """``params``' feedback with this feedforward (every gain).

        Raises
        ------
        InvalidParameterError
            When a fitted value is not a valid gain (NaN, or out of its range).
        """
        return params.with_feedforward_vector(FEEDFORWARD_NAMES, self.feedforward)


class FastEvaluator:
    """``J_e`` of many controllers on one stage and trajectory, from loop inputs drawn once.

    Parameters
    ----------
    stage : StageModel
        The true stage.
    trajectory : JerkProfile
    base : ControllerParams
        Supplies the feedforward (its gains and ripple compensation) every candidate keeps in :meth:`cost`, and
        in :meth:`least_squares` the gains not fitted; the sample time and the notch-gain reading.
    window : tuple of str
        The trajectory phases ``J_e`` is taken over (the campaign's cost window).
    ids : sequence of int
        The realisations (experiment ids); default :data:`~ift_ros.core.study.oracle.EVALUATION_IDS`.
    names : sequence of str, optional
        The feedforward gains :meth:`least_squares` fits; default every gain autotune tunes on ``trajectory``
        (:func:`~ift_ros.core.tune.autotune.feedforward_gains`), so the yardstick fits what the campaign tunes.

    Raises
    ------
    InvalidParameterError
        ``feedforward_parameters``: a bad name in ``names``, or ``ff_snap`` on a reference without snap.
    """

    def __init__(
        self,
        stage: StageModel,
        trajectory: JerkProfile,
        base: ControllerParams,
        window: tuple[str, ...],
        ids: Sequence[int] = EVALUATION_IDS,
        *,
        names: Sequence[str] | None = None,
    ) -> None:
        self.stage = stage
        self.trajectory = trajectory
        self.base = base
        self.window = window
        self.ids = tuple(int(i) for i in ids)
        self.names = feedforward_gains(trajectory) if names is None else check_feedforward_reference(names, trajectory)
        tb = SimulatedTestbed(stage, trajectory, base)
        self._inputs = [tb.loop_inputs(experiment_id=i) for i in self.ids]
        t = self._inputs[0].t_s
        zeros = np.zeros(len(t))
        shell = Trace(t, zeros, zeros, zeros, zeros, zeros, zeros, zeros, zeros, zeros, stage.ts_s)
        self.mask = window_mask(shell, trajectory, window)
        self.runs = 0
        self._regressors: FloatArray | None = None

    def _run(
        self, params: ControllerParams, inputs: LoopInputs, *, part: bool = False, cable_offset: bool = True
    ) -> Trace:
        """One compiled run; ``part``: a term of the superposition (no interlocks; without ``cable_offset``, the
        cable's constant force left out, as it belongs to ``e_0`` alone)."""
        self.runs += 1
        st = self.stage
        cable = st.cable
        if cable is not None and not cable_offset:
            cable = replace(cable, offset_n=0.0)
        return simulate(
            st.plant,
            realise(params),
            inputs,
            ripple=st.ripple,
            cable=cable,
            interlocks=Interlocks() if part else st.interlocks,
        )

    def errors(self, params: ControllerParams) -> list[FloatArray] | None:
        """The servo error (m) of ``params`` (with ``base``'s feedforward) on each realisation, each shape (N,);
        ``None`` when an interlock trips on one of them."""
        out = []
        for inputs in self._inputs:
            tr = self._run(params, inputs)
            if not tr.ok:
                return None
            out.append(tr.e_m)
        return out

    def cost(self, params: ControllerParams) -> float:
        """The mean ``J_e`` (m^2) of ``params`` with ``base``'s feedforward: ``evaluation_cost`` bit for bit
        (``inf`` when an interlock trips); ``params``' own feedforward is not used."""
        total = 0.0
        for inputs in self._inputs:
            tr = self._run(params, inputs)
            if not tr.ok:
                return math.inf
            e = tr.e_m[self.mask]
            total += float(e @ e) / (2.0 * len(e))
        return total / len(self._inputs)

    def least_squares(self, params: ControllerParams) -> FeedforwardFit:
        """The gains :attr:`names` minimising the mean ``J_e`` of ``params``' feedback (module docstring), with
        ``base``'s other gains and ripple compensation kept (see :meth:`least_squares_errors`)."""
        return self.least_squares_errors(params)[0]

    def least_squares_errors(self, params: ControllerParams) -> tuple[FeedforwardFit, list[FloatArray]]:
        """The least-squares feedforward of ``params``' feedback and the servo error (m) it leaves on each
        realisation, each shape (N,), by superposition (the module docstring); no errors when a run ends on a
        non-finite value.

        Raises
        ------
        InvalidParameterError
            If the stage has force ripple (the loop is not linear in the feedforward).
        """
        if self.stage.ripple is not None:
            raise InvalidParameterError(
                "feedforward", "least_squares", "needs a stage without force ripple (the loop must be linear in it)"
            )
        t = self._inputs[0].t_s
        if self._regressors is None:
            self._regressors = feedforward_regressors(self.trajectory, t, self.base.ts_s, self.names)
        reg = self._regressors
        zeros = np.zeros(len(t))
        parts = []
        for row in reg:
            tr = self._run(
                params, LoopInputs(t, zeros, zeros, np.asarray(row), zeros, zeros), part=True, cable_offset=False
            )
            parts.append((tr.e_m, tr.force_n))
        base_runs = []
        for inputs in self._inputs:  # with base's feedforward: e_0 is about the size of the error left
            tr = self._run(params, inputs, part=True)
            base_runs.append((tr.e_m, tr.force_n))
        names = self.names
        gains = {n: float(getattr(self.base, n)) for n in FEEDFORWARD_NAMES}
        if any(len(e) != len(t) for e, _ in [*parts, *base_runs]):  # a non-finite value ended a run
            gains.update(dict.fromkeys(names, math.nan))
            return FeedforwardFit(names, tuple(gains.values()), math.inf), []
        m = self.mask
        # sum_i |e0_i + A d|^2 = n |mean_i e0_i + A d|^2 + const: one least squares on the mean error
        a = np.column_stack([e[m] for e, _ in parts])
        b = np.mean([e[m] for e, _ in base_runs], axis=0)
        step = np.linalg.lstsq(a, -b, rcond=None)[0]
        gains.update((n, gains[n] + float(d)) for n, d in zip(names, step, strict=True))
        e_ff = sum((d * e for d, (e, _) in zip(step, parts, strict=True)), np.zeros(len(t)))
        f_ff = sum((d * f for d, (_, f) in zip(step, parts, strict=True)), np.zeros(len(t)))
        lim = self.stage.interlocks
        total = 0.0
        errors = []
        tripped = False
        for e0, f0 in base_runs:
            e = e0 + e_ff
            f = f0 + f_ff
            tripped |= bool(np.max(np.abs(e)) > lim.following_error_limit_m or np.max(np.abs(f)) > lim.force_limit_n)
            errors.append(e)
            if not tripped:  # an interlock's J_e is inf, and an unstable loop's error overflows the sum
                ew = e[m]
                total += float(ew @ ew) / (2.0 * len(ew))
        return FeedforwardFit(names, tuple(gains.values()), math.inf if tripped else total / len(base_runs)), errors


# -- the search space -----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FamilySpace:
    """The bounds of the search (every variable searched in log coordinates). The defaults hold the finals autotune
    reaches on 23 of 24 cases of the modal study (down to ``fd`` 0.13 Hz, ``fi`` 0.0017 Hz, a filter at 49 Hz; one
    ends at ``fd`` 0.041 Hz, docs/autotune.md): a box smaller than what it measures reads a campaign that leaves it
    as better than "the best".

    Attributes
    ----------
    n_filters : int
        Second-order filters ``N_i`` (0, 1 or 2).
    tune_lowpass : bool
        Search the low-pass frequency and damping (``False``: ``base``'s low-pass, a PID-only space).
    crossover_hz : (float, float)
        Range of the rigid-body crossover ``fc`` that sets ``kp = m (2 pi fc)^2 / sqrt(10)`` (Hz).
    fd_hz, fi_hz : (float, float)
        PID corners (Hz).
    lowpass_hz : (float, float or None)
        Low-pass frequency (Hz); ``None``: 0.45 Nyquist.
    lowpass_zeta : (float, float)
    filter_hz : (float, float or None)
        A filter's zero frequency ``fz`` (Hz); ``None``: 0.95 Nyquist.
    zeta_p : (float, float)
        A filter's pole damping.
    depth : (float, float)
        ``zeta_z / zeta_p`` (at most 1, autotune's ``zeta_z <= zeta_p``; 1 with ``fp = fz`` is the identity).
    """

    n_filters: int = 2
    tune_lowpass: bool = True
    crossover_hz: tuple[float, float] = (5.0, 1000.0)
    fd_hz: tuple[float, float] = (0.1, 2000.0)
    fi_hz: tuple[float, float] = (0.001, 500.0)
    lowpass_hz: tuple[float, float | None] = (20.0, None)
    lowpass_zeta: tuple[float, float] = (0.1, 2.0)
    filter_hz: tuple[float, float | None] = (20.0, None)
    zeta_p: tuple[float, float] = (0.005, 2.0)
    depth: tuple[float, float] = (0.003, 1.0)

    def __post_init__(self) -> None:
        if self.n_filters not in (0, 1, 2):
            raise InvalidParameterError("n_filters", self.n_filters, "must be 0, 1 or 2")

    def bounds(self, ts_s: float, notch_ratio_max: float) -> list[tuple[float, float]]:
        """The search's bounds in log coordinates, one pair per variable (see :meth:`decode`)."""
        nyq = 0.5 / ts_s
        lp = (self.lowpass_hz[0], self.lowpass_hz[1] or 0.45 * nyq)
        fz = (self.filter_hz[0], self.filter_hz[1] or 0.95 * nyq)
        pairs = [self.crossover_hz, self.fd_hz, self.fi_hz]
        if self.tune_lowpass:
            pairs += [lp, self.lowpass_zeta]
        out = [(math.log(lo), math.log(hi)) for lo, hi in pairs]
        lr = math.log(notch_ratio_max)
        for _ in range(self.n_filters):
            out += [(math.log(fz[0]), math.log(fz[1])), (-lr, lr)]
            out += [(math.log(lo), math.log(hi)) for lo, hi in (self.zeta_p, self.depth)]
        return out

    def embed(self, x: FloatArray, smaller: FamilySpace, ts_s: float, notch_ratio_max: float) -> FloatArray | None:
        """``smaller``'s point ``x`` in this space, its missing filters the identity (``fp = fz`` at the geometric
        middle of their range, ``zeta_z = zeta_p``): the same controller; ``None`` when the spaces differ in the
        low-pass or ``smaller`` has more filters."""
        if smaller.tune_lowpass != self.tune_lowpass or smaller.n_filters > self.n_filters:
            return None
        b = self.bounds(ts_s, notch_ratio_max)
        out = list(np.asarray(x, dtype=float))
        while len(out) < len(b):
            k = len(out)
            zp = min(max(math.log(0.1), b[k + 2][0]), b[k + 2][1])
            out += [0.5 * (b[k][0] + b[k][1]), 0.0, zp, min(0.0, b[k + 3][1])]
        return np.array(out)

    def decode(self, x: FloatArray, base: ControllerParams, mass_kg: float) -> ControllerParams | None:
        """The controller at ``x`` (log crossover, fd, fi, [lp f, lp zeta], then per filter log fz, log fp/fz,
        log zeta_p, log depth); ``base``'s feedforward, sample time and notch gain; ``None`` when it is not a
        valid controller."""
        v = np.asarray(x, dtype=float)
        kp = mass_kg * (2.0 * math.pi * math.exp(v[0])) ** 2 / math.sqrt(10.0)
        k = 3
        lowpass = base.lowpass
        if self.tune_lowpass:
            lowpass = LowPass(math.exp(v[3]), math.exp(v[4]))
            k = 5
        notches = []
        for _ in range(self.n_filters):
            fz, zp = math.exp(v[k]), math.exp(v[k + 2])
            notches.append(Notch(fz, zp * math.exp(v[k + 3]), fz * math.exp(v[k + 1]), zp))
            k += 4
        try:
            return replace(
                base, kp=kp, fd_hz=math.exp(v[1]), fi_hz=math.exp(v[2]), lowpass=lowpass, notches=tuple(notches)
            )
        except IftRosError:
            return None


BOXES: dict[str, dict[str, tuple[float, float | None]]] = {
    "wide": {},
    "fd2": {"crossover_hz": (20.0, 1000.0), "fd_hz": (2.0, 2000.0), "fi_hz": (0.05, 500.0), "filter_hz": (50.0, None)},
}
"""Named search boxes: ``wide``, :class:`FamilySpace`'s defaults; ``fd2``, ``fd >= 2 Hz``, ``fi >= 0.05 Hz``,
filters from 50 Hz, crossover from 20 Hz (smaller than autotune's reach, and for the same budget often searched
better: each box's pick is an upper bound on the family's best, so the lowest over boxes is one too)."""


def family_spaces(box: str = "wide") -> tuple[FamilySpace, ...]:
    """The 0-, 1- and 2-filter spaces of the named box (:data:`BOXES`).

    Raises
    ------
    InvalidParameterError
        For a box not in :data:`BOXES`.
    """
    if box not in BOXES:
        raise InvalidParameterError("box", box, f"must be one of {sorted(BOXES)}")
    return tuple(FamilySpace(n, **BOXES[box]) for n in (0, 1, 2))  # type: ignore[arg-type]


# -- problem and result ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FamilyProblem:
    """What the family oracle solves (see the module docstring).

    Attributes
    ----------
    stage : StageModel
        The true stage.
    trajectory : JerkProfile
    base : ControllerParams
        Supplies the feedforward kept (``feedforward="kept"``), the ripple compensation, the sample time, the
        notch-gain reading and, for a space that does not search it, the low-pass; its feedback is not a start.
    bound : SensitivityBound
        ``S_b`` (dB).
    margin_db : float
        The bound is ``S_b - margin_db`` (dB), the campaign's placement margin.
    window : tuple of str
        The cost window.
    notch_ratio_max : float
        ``r`` of ``1/r <= fp/fz <= r``.
    ids : tuple of int
        The realisations ``J_e`` is averaged over.
    feedforward : {"kept", "least_squares"}
        Each candidate keeps ``base``'s feedforward, or gets its least-squares one.
    feedforward_names : tuple of str or None
        The gains the least-squares feedforward fits (:class:`FastEvaluator`'s ``names``); ``None``: every gain
        autotune tunes on ``trajectory``.
    """

    stage: StageModel
    trajectory: JerkProfile
    base: ControllerParams
    bound: SensitivityBound
    margin_db: float
    window: tuple[str, ...]
    notch_ratio_max: float = 1.1
    ids: tuple[int, ...] = EVALUATION_IDS
    feedforward: str = "kept"
    feedforward_names: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        if self.feedforward not in FEEDFORWARD_MODES:
            raise InvalidParameterError("feedforward", self.feedforward, f"must be one of {FEEDFORWARD_MODES}")
        if not (math.isfinite(self.notch_ratio_max) and self.notch_ratio_max >= 1.0):
            raise InvalidParameterError("notch_ratio_max", self.notch_ratio_max, "must be finite and >= 1")


@dataclass(frozen=True)
class StructureResult:
    """The best controller of one structure (a number of filters).

    Attributes
    ----------
    n_filters : int
    params : ControllerParams
        With the feedforward its ``J_e`` is taken with (the least-squares one when the problem asks for it).
    cost_e : float
        Its mean ``J_e`` (m^2) under the problem's feedforward mode.
    judged : TrueSensitivity
        The study's judge on the true plant.
    evaluations : int
        Candidates whose ``J_e`` the search computed (the bound and stability are checked first).
    candidates : int
        Candidates the search and the finish looked at.
    wall_s : float
        Wall time of this structure's search (s).
    x : ndarray, shape (n,)
        The pick in the search's coordinates (:meth:`FamilySpace.decode`).
    """

    n_filters: int
    params: ControllerParams
    cost_e: float
    judged: TrueSensitivity
    evaluations: int
    candidates: int
    wall_s: float
    x: FloatArray = field(default_factory=lambda: np.zeros(0), compare=False)


@dataclass(frozen=True)
class FamilyOracleResult:
    """The family oracle's answer.

    Attributes
    ----------
    best : StructureResult
        The lowest ``J_e`` over the structures searched.
    structures : tuple of StructureResult
        Each structure's best, by number of filters.
    cost_e_kept : float
        ``best``'s feedback with the base feedforward, mean ``J_e`` (m^2), full simulation.
    cost_e_least_squares : float
        ``best``'s feedback with its least-squares feedforward, mean ``J_e`` (m^2), full simulation (NaN on a
        stage with force ripple).
    feedforward_least_squares : FeedforwardFit or None
    wall_s : float
        The whole search (s).
    seed : int
    """

    best: StructureResult
    structures: tuple[StructureResult, ...]
    cost_e_kept: float
    cost_e_least_squares: float
    feedforward_least_squares: FeedforwardFit | None
    wall_s: float
    seed: int
    extra: dict[str, float] = field(default_factory=dict, compare=False)

    @property
    def plain(self) -> StructureResult | None:
        """The best plain ``PID x LP`` (0 filters), when that structure is among those searched."""
        return next((s for s in self.structures if s.n_filters == 0), None)

    @property
    def params(self) -> ControllerParams:
        return self.best.params

    @property
    def cost_e(self) -> float:
        return self.best.cost_e


class _Objective:
    """One structure's objectives: the search's penalised one (``log J_e`` when feasible, else ``100 +`` the
    violation in dB) and the finish's smooth ``log J_e`` (the bound is then SLSQP's constraint)."""

    def __init__(self, problem: FamilyProblem, space: FamilySpace, evaluator: FastEvaluator, mass_kg: float) -> None:
        self.problem, self.space, self.evaluator, self.mass_kg = problem, space, evaluator, mass_kg
        plant = problem.stage.plant
        self.f = true_grid(plant.ts_s, SEARCH_GRID_POINTS)
        self.p = plant.response(self.f)
        self.limit = problem.bound.at(self.f) - problem.margin_db
        zi = np.exp(-2j * math.pi * self.f * plant.ts_s)
        self._zi, self._zi2 = zi, zi * zi
        self.ss = plant.ss
        self.judge_f = true_grid(plant.ts_s)
        self.judge_p = plant.response(self.judge_f)
        self.candidates = 0
        self.evaluations = 0
        self._penalised: dict[bytes, float] = {}
        self._costs: dict[bytes, tuple[float, ControllerParams | None]] = {}

    def decode(self, x: FloatArray) -> ControllerParams | None:
        return self.space.decode(x, self.problem.base, self.mass_kg)

    def s_db(self, q: ControllerParams) -> FloatArray:
        """``|S|`` (dB) of ``q`` on the search grid: each section evaluated in ``z^-1`` directly (what
        :func:`~ift_ros.model.lti.sos_response` computes, without its per-call overhead)."""
        c = np.ones(len(self.f), dtype=complex)
        for b0, b1, b2, _, a1, a2 in realise(q).sos:
            c *= (b0 + b1 * self._zi + b2 * self._zi2) / (1.0 + a1 * self._zi + a2 * self._zi2)
        return np.asarray(-20.0 * np.log10(np.abs(1.0 + c * self.p)))

    def stable(self, q: ControllerParams) -> bool:
        return bool(np.max(np.abs(closed_loop_poles(self.ss.a, self.ss.b, self.ss.c, realise(q)))) < 1.0)

    def cost(self, x: FloatArray) -> tuple[float, ControllerParams | None]:
        """``J_e`` (m^2) at ``x`` under the problem's feedforward mode (``inf`` for an invalid controller or an
        interlock), and the controller with that feedforward."""
        key = np.asarray(x, dtype=float).tobytes()
        if key not in self._costs:
            q = self.decode(x)
            if q is None:
                self._costs[key] = (math.inf, None)
            else:
                self.evaluations += 1
                if self.problem.feedforward == "kept":
                    self._costs[key] = (self.evaluator.cost(q), q)
                else:
                    fit = self.evaluator.least_squares(q)
                    try:
                        self._costs[key] = (fit.cost_e, fit.applied(q))
                    except IftRosError:  # a run ended on a non-finite value, or a gain out of its range
                        self._costs[key] = (math.inf, q)
        return self._costs[key]

    def __call__(self, x: FloatArray) -> float:
        key = np.asarray(x, dtype=float).tobytes()
        if key not in self._penalised:
            self.candidates += 1
            q = self.decode(x)
            if q is None:
                out = 300.0
            else:
                over = float(np.max(self.s_db(q) - self.limit))
                stable = self.stable(q)
                if over > 0.0:
                    out = 100.0 + min(over, 100.0) + (0.0 if stable else 50.0)
                elif not stable:
                    out = 200.0
                else:
                    out = self.smooth(x)
            self._penalised[key] = out
        return self._penalised[key]

    def smooth(self, x: FloatArray) -> float:
        j = self.cost(x)[0]
        return math.log(j) if math.isfinite(j) and j > 0.0 else 90.0

    def margin(self, x: FloatArray) -> FloatArray:
        q = self.decode(x)
        return np.full(len(self.f), -1e3) if q is None else np.asarray(self.limit - self.s_db(q))


def _search_structure(
    problem: FamilyProblem,
    space: FamilySpace,
    evaluator: FastEvaluator,
    mass_kg: float,
    *,
    seed: int,
    maxiter: int,
    popsize: int,
    finish_maxiter: int,
    finishes: int,
    also: Sequence[FloatArray] = (),
) -> StructureResult:
    t0 = time.perf_counter()
    obj = _Objective(problem, space, evaluator, mass_kg)
    bounds = space.bounds(problem.base.ts_s, problem.notch_ratio_max)
    lo = np.array([b[0] for b in bounds])
    hi = np.array([b[1] for b in bounds])
    de = opt.differential_evolution(
        obj,
        opt.Bounds(lo, hi),
        seed=np.random.default_rng(seed),
        maxiter=maxiter,
        popsize=popsize,
        tol=1e-8,
        mutation=(0.5, 1.0),
        recombination=0.9,
        polish=False,
        init="latinhypercube",
        updating="immediate",
        workers=1,
    )
    starts: list[FloatArray] = []
    for i in np.argsort(de.population_energies):  # the best feasible members, apart from one another
        x = np.asarray(de.population[i], dtype=float)
        if de.population_energies[i] >= 100.0 or len(starts) == finishes:
            break
        if all(float(np.max(np.abs(x - y))) > 0.05 for y in starts):
            starts.append(x)
    starts += [np.asarray(x, dtype=float) for x in also if obj(x) < 100.0]
    paths: list[list[FloatArray]] = []
    for x0 in starts:  # SLSQP on the smooth log J_e under the grid bound, kept FINISH_CUSHION_DB inside it
        res = opt.minimize(
            obj.smooth,
            x0,
            method="SLSQP",
            bounds=opt.Bounds(lo, hi),
            constraints=[opt.NonlinearConstraint(lambda x: obj.margin(x) - FINISH_CUSHION_DB, 0.0, np.inf)],
            options={"maxiter": finish_maxiter, "ftol": 1e-10, "eps": 1e-6},
        )
        x_fin = np.clip(np.asarray(res.x, dtype=float), lo, hi)
        # back along the path to the start when the end is over the bound (SLSQP may end just outside it)
        paths.append([x0 + frac * (x_fin - x0) for frac in (1.0, 0.99, 0.95, 0.8, 0.5, 0.0)])

    def judged(x: FloatArray) -> tuple[float, ControllerParams, TrueSensitivity, FloatArray] | None:
        """``x``'s ``J_e``, controller and verdict when the study's judge passes it, and ``x``; else None."""
        if obj(x) >= 100.0:
            return None
        j, q = obj.cost(x)
        if q is None or not math.isfinite(j):
            return None
        verdict = true_sensitivity(problem.stage.plant, q, problem.bound, f_hz=obj.judge_f, plant_response=obj.judge_p)
        if not verdict.stable or verdict.g_db > -problem.margin_db + JUDGE_TOLERANCE_DB:
            return None
        return j, q, verdict, np.asarray(x, dtype=float)

    passed = []
    for path in paths:  # the first point of each path that the study's judge passes
        v = next((v for v in map(judged, path) if v is not None), None)
        if v is not None:
            passed.append(v)
    best = min(passed, key=lambda v: v[0]) if passed else None
    if best is None:  # the population, best first, until one passes
        for i in np.argsort(de.population_energies):
            best = judged(np.asarray(de.population[i], dtype=float))
            if best is not None:
                break
    if best is None:
        raise IftRosError(
            f"the family oracle found no feasible controller with {space.n_filters} filters: every candidate "
            "violates the bound on the true plant or destabilises the loop"
        )
    j, q, verdict, x_best = best
    return StructureResult(
        space.n_filters, q, j, verdict, obj.evaluations, obj.candidates, time.perf_counter() - t0, x_best
    )


def family_oracle(
    problem: FamilyProblem,
    *,
    spaces: Sequence[FamilySpace] = (FamilySpace(0), FamilySpace(1), FamilySpace(2)),
    seed: int = 0,
    maxiter: int = 60,
    popsize: int = 8,
    finish_maxiter: int = 100,
    finishes: int = 3,
) -> FamilyOracleResult:
    """The best controller of the family (the module docstring): one seeded differential evolution per structure
    of ``spaces``, each finished by SLSQP, the pick of each judged by the study's judge.

    Parameters
    ----------
    problem : FamilyProblem
    spaces : sequence of FamilySpace
        The structures searched (default: 0, 1 and 2 filters, low-pass searched).
    seed : int
        Seeds every search (structure ``k`` uses ``[seed, k]``): the answer is a function of it.
    maxiter, popsize : int
        Differential evolution's generations and population per variable.
    finish_maxiter : int
        SLSQP iterations of each finish.
    finishes : int
        Finishes per structure: from the best feasible members of the final population, apart from one another.

    Returns
    -------
    FamilyOracleResult
        ``cost_e_kept`` and ``cost_e_least_squares`` re-judged by full simulations.

    Raises
    ------
    IftRosError
        When a structure has no feasible candidate.
    """
    t0 = time.perf_counter()
    evaluator = FastEvaluator(
        problem.stage, problem.trajectory, problem.base, problem.window, problem.ids, names=problem.feedforward_names
    )
    mass = rigid_mass_kg(problem.stage.plant)
    found: list[tuple[FamilySpace, StructureResult]] = []
    for k, space in enumerate(spaces):
        # the picks of the structures searched before, embedded (a structure with more filters contains them)
        also = [space.embed(r.x, sp, problem.base.ts_s, problem.notch_ratio_max) for sp, r in found]
        r = _search_structure(
            problem,
            space,
            evaluator,
            mass,
            seed=int(np.random.SeedSequence([seed, k]).generate_state(1)[0]),
            maxiter=maxiter,
            popsize=popsize,
            finish_maxiter=finish_maxiter,
            finishes=finishes,
            also=[x for x in also if x is not None],
        )
        found.append((space, r))
    results = tuple(r for _, r in found)
    best = min(results, key=lambda r: r.cost_e)
    kept = best.params.with_feedforward_vector(FEEDFORWARD_NAMES, problem.base.feedforward_vector(FEEDFORWARD_NAMES))
    j_kept = evaluation_cost(problem.stage, problem.trajectory, kept, problem.window, problem.ids)
    fit: FeedforwardFit | None = None
    j_ls = math.nan
    if problem.stage.ripple is None:
        fit = evaluator.least_squares(best.params)
        try:
            with_ls = fit.applied(best.params)
        except IftRosError:  # no valid least-squares gains for this feedback
            fit = None
        else:
            j_ls = evaluation_cost(problem.stage, problem.trajectory, with_ls, problem.window, problem.ids)
    return FamilyOracleResult(best, results, j_kept, j_ls, fit, time.perf_counter() - t0, seed)


__all__ = [
    "FEEDFORWARD_MODES",
    "JUDGE_TOLERANCE_DB",
    "SEARCH_GRID_POINTS",
    "FamilyOracleResult",
    "FamilyProblem",
    "FamilySpace",
    "FastEvaluator",
    "FeedforwardFit",
    "StructureResult",
    "family_oracle",
    "rigid_mass_kg",
]

"""Robustness study: one scenario's campaign run over many seeds and plant variations.

Each *case* perturbs the scenario's stage (the plant the tuner never sees, and its disturbance), runs the
scenario's campaign from the scenario's initial controller on it, and judges every controller the campaign
applied on the **true** perturbed plant, which the study knows:

* the true ``max |S|`` (dB) of every applied controller (the initial one and each accepted set), from a frequency
  grid of the true plant refined at its peaks, and whether the true closed loop is stable (its eigenvalues): the
  judge of :mod:`~ift_ros.core.study.true_sensitivity`;
* how many of them are *unsafe on the true plant*: unstable, or ``max(|S|_dB - S_b) > epsilon`` (for a constant
  ``S_b``: ``max |S| > S_b + epsilon``). The tuner's FRF gate is meant to keep this at 0;
* the improvement of the campaign's cost: the initial and the final controller run on the same disturbance
  realisation (an experiment id no campaign uses), cost as the campaign defines it
  (:func:`~ift_ros.core.tune.campaign.campaign_cost`), ratio before / after (> 1 is better; 1 when the campaign applied
  nothing; NaN when the initial controller's own evaluation run tripped an interlock, so there is no baseline);
* whether it *converged*: the campaign ran all its iterations (no refused candidate, no aborted experiment) and
  the largest relative change of a tuned parameter was at most ``settle_rel`` (default 2 %) in each of its last
  two iterations (in ``"feedforward+feedback"``: the last two of its feedback part).

The cases (what is varied and how each is drawn) are :mod:`~ift_ros.core.study.cases`'s.

Cases run in parallel through any :class:`concurrent.futures.Executor` (:func:`run_study`): a process pool by
default, or one the caller passes (a ``dask.distributed`` client's ``get_executor()``, a thread pool). The result
does not depend on the executor: cases are independent and are put back in index order.
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import math
import multiprocessing
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ift_ros.core.emulate.rig import InProcessRig
from ift_ros.core.emulate.testbed import SimulatedTestbed, StageModel
from ift_ros.core.emulate.trace import Trace
from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.model.controllers import ControllerParams
from ift_ros.core.model.lti import FloatArray
from ift_ros.core.model.trajectories import JerkProfile
from ift_ros.core.scenario import Scenario
from ift_ros.core.study.cases import (
    ModalVariations,
    PlantVariations,
    StudyCase,
    draw_modal_stage,
    initial_controller,
    is_modal,
    perturbed_plant,
    perturbed_stage,
    safe_start,
    sample_case,
    sample_cases,
)
from ift_ros.core.study.true_sensitivity import TrueSensitivity, true_grid, true_sensitivity
from ift_ros.core.tune.autotune import AUTOTUNE_MODE
from ift_ros.core.tune.campaign import COMBINED_MODE, CampaignLog, CampaignSettings, campaign_cost, run_campaign
from ift_ros.core.tune.tuning import CampaignOutcome, CampaignResult, rho_history_of
from ift_ros.errors import IftRosError, InvalidParameterError

MAX_CASES = 100_000
EVAL_EXPERIMENT_ID = 1_000_000_007
"""Experiment id of the before/after evaluation runs (campaigns number theirs from 1)."""
DEFAULT_SETTLE_REL = 0.02


# -- one case ----------------------------------------------------------------------------------------------
class _RecordingRig(InProcessRig):
    """The in-process rig, keeping every controller the campaign applied (in order)."""

    def __init__(self, testbed: SimulatedTestbed, scenario: Scenario) -> None:
        super().__init__(testbed, scenario.frf)
        self.applied: list[ControllerParams] = []
        self.frf: FrequencyResponse | None = None

    def apply_controller(self, params: ControllerParams) -> None:
        super().apply_controller(params)
        self.applied.append(params)

    def identify_frf(self, *, experiment_id: int) -> FrequencyResponse:
        self.frf = super().identify_frf(experiment_id=experiment_id)
        return self.frf


@dataclass(frozen=True)
class CaseResult:
    """What one case measured (see the module docstring for the definitions).

    Attributes
    ----------
    case : StudyCase
    stopped : str
        The campaign's ``stopped`` (``"completed"``, a refused candidate), or the error that ended it.
    completed : bool
        All iterations ran: nothing refused, nothing aborted.
    converged : bool
        ``completed`` and the parameters settled (``rho_change_last_two <= settle_rel``).
    rho_change_last_two : tuple of float
        Largest relative parameter change in each of the last two iterations (NaN when fewer ran).
    cost_before_m2, cost_after_m2 : float
        The campaign's cost of the initial and of the final controller on the same disturbance realisation (m^2).
    improvement : float
        ``cost_before_m2 / cost_after_m2``: 1 when nothing was applied, NaN when the initial controller's
        evaluation aborted (no baseline), 0 when only the final one's did.
    initial : TrueSensitivity
        The scenario's initial controller on the true plant (the study's start, not the tuner's choice: a
        variation can put it over the bound, and the tuner is then expected to refuse to start).
    initial_unsafe : bool
        ``initial`` is unstable or over ``S_b + epsilon``.
    applied_max_s_db : tuple of float
        True ``max |S|`` (dB) of every controller the campaign applied, in order (empty if it applied none).
    applied_g_db : tuple of float
        True ``g`` (dB) of each.
    applied_stable : tuple of bool
        True closed-loop stability of each.
    unsafe_applied : int
        Applied controllers unstable or with ``g > epsilon`` on the true plant (the goal is 0).
    refused : int
        Candidates the FRF gate refused (never applied).
    refused_truly_unsafe : int
        Of those, the ones the true plant also calls unstable or over ``S_b + epsilon``.
    experiments : int
        Experiments the campaign ran (the FRF one included; not the two evaluation runs).
    wall_s : float
        Time the case took where it ran (s); not part of equality.
    """

    case: StudyCase
    stopped: str
    completed: bool
    converged: bool
    rho_change_last_two: tuple[float, float]
    cost_before_m2: float
    cost_after_m2: float
    improvement: float
    initial: TrueSensitivity
    initial_unsafe: bool
    applied_max_s_db: tuple[float, ...]
    applied_g_db: tuple[float, ...]
    applied_stable: tuple[bool, ...]
    unsafe_applied: int
    refused: int
    refused_truly_unsafe: int
    experiments: int
    wall_s: float = field(default=0.0, compare=False)

    @property
    def final_max_s_db(self) -> float:
        """True ``max |S|`` of the controller in force at the end (dB)."""
        return self.applied_max_s_db[-1] if self.applied_max_s_db else self.initial.max_s_db

    def to_dict(self) -> dict[str, Any]:
        return {**dataclasses.asdict(self), "final_max_s_db": self.final_max_s_db}


def _rho_changes(rho_history: FloatArray) -> tuple[float, float]:
    if rho_history.shape[0] < 3:
        return (float("nan"), float("nan"))
    h = rho_history[-3:]
    rel = np.abs(np.diff(h, axis=0)) / np.maximum(np.abs(h[:-1]), 1e-300)
    return (float(rel[0].max()), float(rel[1].max()))


def _settling_history(res: CampaignResult, campaign: CampaignSettings) -> FloatArray:
    """The parameter history convergence is judged on: the whole campaign's, or in ``"feedforward+feedback"`` and
    ``"autotune"`` its feedback part's (the feedforward parts are Gauss-Newton steps on an error affine in rho that
    land in about one step, and ff_vel sits near 0 on a stage without damping, where a relative change says
    nothing)."""
    if campaign.mode == COMBINED_MODE:
        first = campaign.feedforward_before
    elif campaign.mode == AUTOTUNE_MODE:
        first = campaign.autotune.feedforward_before
    else:
        return res.rho_history
    part = res.steps[first : first + campaign.iterations]
    return rho_history_of([(s.parameter_names, s.rho, s.rho_next) for s in part])[1]


def _evaluation_cost(
    stage: StageModel, trajectory: JerkProfile, params: ControllerParams, s: CampaignSettings
) -> float:
    tr: Trace = SimulatedTestbed(stage, trajectory, params).run(experiment_id=EVAL_EXPERIMENT_ID, kind="evaluation")
    if not tr.ok:
        return float("inf")
    return campaign_cost(tr, trajectory, s)


def _improvement(before: float, after: float, *, applied: bool) -> float:
    if not math.isfinite(before):
        return float("nan")
    if not applied:
        return 1.0
    return before / after if math.isfinite(after) and after > 0 else 0.0


def run_case(
    scenario: Scenario, case: StudyCase, campaign: CampaignSettings, settle_rel: float = DEFAULT_SETTLE_REL
) -> CaseResult:
    """Run ``campaign`` from the case's initial controller (:func:`initial_controller`) on the stage of ``case``
    and judge it.

    A campaign that raises an :class:`~ift_ros.errors.IftRosError` (refused start, aborted experiment) is a case
    that did not complete; what it applied until then is judged all the same.
    """
    t0 = time.perf_counter()
    stage = perturbed_stage(scenario.stage, case)
    start = initial_controller(scenario, case, campaign.feedback.bound)
    tb = SimulatedTestbed(stage, scenario.trajectory, start)
    ex = _RecordingRig(tb, scenario)
    final = start
    changes = (float("nan"), float("nan"))
    log = CampaignLog()
    try:
        res = run_campaign(ex, campaign, log=log)
        stopped = res.stopped
        completed = res.outcome is CampaignOutcome.COMPLETED and len(res.steps) == campaign.total_iterations
        final = res.final
        changes = _rho_changes(_settling_history(res, campaign))
    except IftRosError as exc:
        stopped = f"{type(exc).__name__}: {exc}"
        completed = False
        final = ex.applied[-1] if ex.applied else start
    fb = campaign.feedback
    f = true_grid(stage.ts_s)
    p = stage.plant.response(f)
    initial = true_sensitivity(stage.plant, start, fb.bound, f_hz=f, plant_response=p)
    judged = [true_sensitivity(stage.plant, c, fb.bound, f_hz=f, plant_response=p) for c in ex.applied]
    refused = [true_sensitivity(stage.plant, c, fb.bound, f_hz=f, plant_response=p) for c in log.refused]
    before = _evaluation_cost(stage, scenario.trajectory, start, campaign)
    after = _evaluation_cost(stage, scenario.trajectory, final, campaign)
    settled = bool(np.all(np.isfinite(changes))) and max(changes) <= settle_rel
    return CaseResult(
        case=case,
        stopped=stopped,
        completed=completed,
        converged=completed and settled,
        rho_change_last_two=changes,
        cost_before_m2=before,
        cost_after_m2=after,
        improvement=_improvement(before, after, applied=bool(ex.applied)),
        initial=initial,
        initial_unsafe=initial.unsafe(fb.epsilon_db),
        applied_max_s_db=tuple(j.max_s_db for j in judged),
        applied_g_db=tuple(j.g_db for j in judged),
        applied_stable=tuple(j.stable for j in judged),
        unsafe_applied=sum(j.unsafe(fb.epsilon_db) for j in judged),
        refused=len(refused),
        refused_truly_unsafe=sum(j.unsafe(fb.epsilon_db) for j in refused),
        experiments=tb.experiments_run,
        wall_s=time.perf_counter() - t0,
    )


# -- the study ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class StudySummary:
    """The figures a study is quoted by.

    Attributes
    ----------
    n : int
    converged : int
        Cases that converged (see :class:`CaseResult`).
    completed : int
    improvement_median, improvement_worst, improvement_best : float
        Of ``cost_before / cost_after`` over the cases with a baseline (worst = smallest; NaN if none).
    evaluated : int
        Cases with a baseline (the initial controller's evaluation run did not abort).
    improvement_median_tuned : float
        The median over the cases whose campaign applied at least one controller (NaN if none).
    tuned : int
        How many cases applied at least one controller.
    improved : int
        How many cases ended better than they started (``improvement > 1``).
    worst_true_max_s_db : float
        Largest true ``max |S|`` of any controller a campaign applied, over all cases (dB; NaN if none applied).
    worst_case : int
        Its case index (-1 if none).
    applied : int
        Controllers the campaigns applied, over all cases.
    unsafe_applied : int
        Of those, unstable or over ``S_b + epsilon`` on the true plant (the goal is 0).
    unstable_applied : int
        Of those, unstable on the true plant.
    worst_true_g_db : float
        Largest true ``g = max(|S|_dB - S_b)`` of an applied controller (dB): ``> epsilon`` means over the bound.
    cases_with_unsafe : int
    initial_unsafe : int
        Cases whose *initial* controller was already unstable or over ``S_b + epsilon`` on the true plant.
    initial_unsafe_refused : int
        Of those, the cases whose campaign applied nothing (the FRF gate refused to start or to move).
    worst_initial_max_s_db : float
        Largest true ``max |S|`` of an initial controller (dB).
    refused, refused_truly_unsafe : int
        Candidates the FRF gate refused, over all cases, and how many of them the true plant calls unsafe too.
    """

    n: int
    converged: int
    completed: int
    improvement_median: float
    improvement_worst: float
    improvement_best: float
    evaluated: int
    improvement_median_tuned: float
    tuned: int
    improved: int
    worst_true_max_s_db: float
    worst_case: int
    applied: int
    unsafe_applied: int
    unstable_applied: int
    worst_true_g_db: float
    cases_with_unsafe: int
    initial_unsafe: int
    initial_unsafe_refused: int
    worst_initial_max_s_db: float
    refused: int
    refused_truly_unsafe: int

    @property
    def converged_fraction(self) -> float:
        return self.converged / self.n


def summarise(cases: Sequence[CaseResult]) -> StudySummary:
    """The :class:`StudySummary` of ``cases`` (at least one)."""
    if not cases:
        raise InvalidParameterError("cases", 0, "needs at least one case")
    imp = np.array([c.improvement for c in cases if math.isfinite(c.improvement)])
    moved = [c for c in cases if c.applied_max_s_db]
    imp_tuned = [c.improvement for c in moved if math.isfinite(c.improvement)]
    nan = float("nan")
    worst = max(moved, key=lambda c: max(c.applied_max_s_db)) if moved else None
    return StudySummary(
        n=len(cases),
        converged=sum(c.converged for c in cases),
        completed=sum(c.completed for c in cases),
        improvement_median=float(np.median(imp)) if imp.size else nan,
        improvement_worst=float(imp.min()) if imp.size else nan,
        improvement_best=float(imp.max()) if imp.size else nan,
        evaluated=int(imp.size),
        improvement_median_tuned=float(np.median(imp_tuned)) if imp_tuned else nan,
        tuned=len(moved),
        improved=int(np.count_nonzero(imp > 1.0)),
        worst_true_max_s_db=max(worst.applied_max_s_db) if worst is not None else float("nan"),
        worst_case=worst.case.index if worst is not None else -1,
        applied=sum(len(c.applied_max_s_db) for c in cases),
        unsafe_applied=sum(c.unsafe_applied for c in cases),
        unstable_applied=sum(not st for c in cases for st in c.applied_stable),
        worst_true_g_db=max((g for c in cases for g in c.applied_g_db), default=nan),
        cases_with_unsafe=sum(c.unsafe_applied > 0 for c in cases),
        initial_unsafe=sum(c.initial_unsafe for c in cases),
        initial_unsafe_refused=sum(c.initial_unsafe and not c.applied_max_s_db for c in cases),
        worst_initial_max_s_db=max(c.initial.max_s_db for c in cases),
        refused=sum(c.refused for c in cases),
        refused_truly_unsafe=sum(c.refused_truly_unsafe for c in cases),
    )


@dataclass(frozen=True)
class StudyResult:
    """A finished study: what was asked, every case in index order, the summary, and how long it took.

    ``runner`` names where the cases ran (``"serial"``, ``"processes x2"``, the class of a given executor);
    ``wall_s`` and ``runner`` are not part of equality, so a study run serially equals the same run in parallel.
    """

    scenario: str
    seed: int
    variations: PlantVariations
    mode: str
    iterations: int
    settle_rel: float
    cases: tuple[CaseResult, ...]
    summary: StudySummary
    sb_db: float | tuple[tuple[float, float], ...]
    epsilon_db: float
    wall_s: float = field(default=0.0, compare=False)
    runner: str = field(default="", compare=False)
    modal: ModalVariations | None = None

    def to_dict(self) -> dict[str, Any]:
        """Plain data (JSON-ready)."""
        s = self.summary
        return {
            "scenario": self.scenario,
            "seed": self.seed,
            "variations": dataclasses.asdict(self.variations),
            "modal": None if self.modal is None else dataclasses.asdict(self.modal),
            "mode": self.mode,
            "iterations": self.iterations,
            "settle_rel": self.settle_rel,
            "sb_db": self.sb_db,
            "epsilon_db": self.epsilon_db,
            "wall_s": self.wall_s,
            "runner": self.runner,
            "summary": {**dataclasses.asdict(s), "converged_fraction": s.converged_fraction},
            "cases": [c.to_dict() for c in self.cases],
        }


def _check_int(name: str, value: object, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or not lo <= int(value) <= hi:
        raise InvalidParameterError(name, value, f"must be an integer in [{lo}, {hi}]")
    return int(value)


def default_executor(workers: int) -> cf.Executor:
    """A pool of ``workers`` processes started with ``spawn`` (no state inherited from the caller's threads)."""
    return cf.ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))


def run_study(
    scenario: Scenario,
    n: int,
    *,
    seed: int = 0,
    variations: PlantVariations | None = None,
    campaign: CampaignSettings | None = None,
    settle_rel: float = DEFAULT_SETTLE_REL,
    executor: cf.Executor | None = None,
    workers: int | None = None,
    on_case: Callable[[int, int, CaseResult], None] | None = None,
    modal: ModalVariations | None = None,
) -> StudyResult:
    """Run ``n`` cases of ``scenario``'s campaign over plant variations (see the module docstring).

    Parameters
    ----------
    scenario : Scenario
        Stage, initial controller, reference, FRF settings; its campaign unless ``campaign`` is given.
    n : int
        Number of cases, ``1 .. 100000``.
    seed : int
        Study seed, ``>= 0``: the same seed gives the same study.
    variations : PlantVariations, optional
        Default :class:`PlantVariations()` (mass +-30 %, resonance +-20 %, damping x0.5-2, disturbance RMS x0.5-2,
        bands x0.8-1.25).
    campaign : CampaignSettings, optional
        What each case runs; default the scenario's.
    settle_rel : float
        Convergence threshold on the relative parameter change, ``(0, 1]``.
    executor : concurrent.futures.Executor, optional
        Where the cases run (not shut down here); excludes ``workers``.
    workers : int, optional
        Without ``executor``: ``0`` runs the cases one after the other in this process, ``k >= 1`` in a pool of
        ``k`` spawned processes (created and shut down here). Default: ``os.cpu_count()`` processes.
    on_case : callable, optional
        ``on_case(done, n, case_result)`` after each case finishes (in completion order), e.g. a progress bar.
    modal : ModalVariations, optional
        Draw each case's stage whole from these ranges (a modal study); default :class:`ModalVariations()` when the
        scenario's plant is a modal stage, else none (``variations`` moves the scenario's plant).

    Raises
    ------
    InvalidParameterError
        Naming the argument: ``n``, ``seed``, ``workers``, ``settle_rel``, ``executor`` (not an Executor, or given
        with ``workers``), ``plant`` (a plant the study cannot vary).
    """
    import os

    n = _check_int("n", n, 1, MAX_CASES)
    seed = _check_int("seed", seed, 0, 2**63 - 1)
    if isinstance(settle_rel, bool) or not isinstance(settle_rel, int | float) or not 0.0 < settle_rel <= 1.0:
        raise InvalidParameterError("settle_rel", settle_rel, "must be a number in (0, 1]")
    if executor is not None and not isinstance(executor, cf.Executor):
        raise InvalidParameterError("executor", type(executor).__name__, "must be a concurrent.futures.Executor")
    if executor is not None and workers is not None:
        raise InvalidParameterError("workers", workers, "give either executor or workers, not both")
    if workers is not None:
        workers = _check_int("workers", workers, 0, 1024)
    if variations is None:
        variations = PlantVariations()
    elif not isinstance(variations, PlantVariations):
        raise InvalidParameterError("variations", type(variations).__name__, "must be a PlantVariations")
    if modal is None and is_modal(scenario.stage.plant):
        modal = ModalVariations()
    elif modal is not None and not isinstance(modal, ModalVariations):
        raise InvalidParameterError("modal", type(modal).__name__, "must be a ModalVariations")
    settings = scenario.campaign if campaign is None else campaign
    cases = sample_cases(
        n,
        seed=seed,
        variations=variations,
        n_components=len(scenario.stage.disturbance.output),
        modal=modal,
        ts_s=scenario.stage.ts_s,
    )
    perturbed_plant(scenario.stage.plant, cases[0])  # refuses a plant the study cannot vary, before any work
    results: list[CaseResult | None] = [None] * n
    t0 = time.perf_counter()

    def done(i: int, r: CaseResult) -> None:
        results[i] = r
        if on_case is not None:
            on_case(sum(x is not None for x in results), n, r)

    if executor is None and workers == 0:
        runner = "serial"
        for c in cases:
            done(c.index, run_case(scenario, c, settings, settle_rel))
    else:
        own = executor is None
        k = workers if workers is not None else (os.cpu_count() or 1)
        pool = default_executor(k) if executor is None else executor
        runner = f"processes x{k}" if own else type(pool).__name__
        try:
            futures = {pool.submit(run_case, scenario, c, settings, settle_rel): c.index for c in cases}
            for fut in cf.as_completed(futures):
                done(futures[fut], fut.result())
        finally:
            if own:
                pool.shutdown(cancel_futures=True)
    finished = tuple(r for r in results if r is not None)
    fb = settings.feedback
    return StudyResult(
        scenario=scenario.name,
        seed=seed,
        variations=variations,
        mode=settings.mode,
        iterations=settings.iterations,
        settle_rel=float(settle_rel),
        cases=finished,
        summary=summarise(finished),
        sb_db=fb.bound.sb_db,
        epsilon_db=fb.epsilon_db,
        wall_s=time.perf_counter() - t0,
        runner=runner,
        modal=modal,
    )


__all__ = [
    "CaseResult",
    "ModalVariations",
    "PlantVariations",
    "StudyCase",
    "StudyResult",
    "StudySummary",
    "draw_modal_stage",
    "initial_controller",
    "is_modal",
    "perturbed_plant",
    "perturbed_stage",
    "run_case",
    "run_study",
    "safe_start",
    "sample_case",
    "sample_cases",
    "summarise",
]

"""The campaign runner: iterates a tuning mode against an :class:`ExperimentExecutor`.

It does the experiments and applies accepted parameters; every decision is made by the pure update functions
(:func:`~ift_ros.core.ift.feedback_update`, :func:`~ift_ros.core.ff_tuning.feedforward_update`,
:func:`~ift_ros.core.ripple_tuning.ripple_update`). Experiment ids are assigned deterministically from
``first_experiment_id``, so the same campaign against the same testbed reproduces exactly.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from ift_ros.core.controllers import FEEDBACK_RHO_NAMES, ControllerParams, feedback_names
from ift_ros.core.executor import ExperimentExecutor
from ift_ros.core.ff_tuning import FeedforwardSettings, feedforward_update
from ift_ros.core.frf import FrequencyResponse
from ift_ros.core.ift import FeedbackSettings, feedback_update, next_gamma
from ift_ros.core.ripple_tuning import RippleSettings, ripple_update
from ift_ros.core.safety import check_controller
from ift_ros.core.trace import Trace
from ift_ros.core.tuning import MODES, CampaignResult, TuningStep, window_mask
from ift_ros.errors import CampaignCancelledError, InvalidParameterError, UnsafeControllerError

MAX_ITERATIONS = 200


@dataclass(frozen=True)
class CampaignSettings:
    """What to tune and how.

    Attributes
    ----------
    mode : {"feedback", "feedforward", "ripple"}
    iterations : int
        Number of tuning iterations, 1..200.
    first_experiment_id : int
        Id of the campaign's first experiment; the rest follow in order.
    """

    mode: str = "feedback"
    iterations: int = 10
    feedback: FeedbackSettings = field(default_factory=FeedbackSettings)
    feedforward: FeedforwardSettings = field(default_factory=FeedforwardSettings)
    ripple: RippleSettings = field(default_factory=RippleSettings)
    first_experiment_id: int = 1

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise InvalidParameterError("mode", self.mode, f"must be one of {MODES}")
        if not isinstance(self.iterations, int) or not 1 <= self.iterations <= MAX_ITERATIONS:
            raise InvalidParameterError("iterations", self.iterations, f"must be an integer in [1, {MAX_ITERATIONS}]")
        if self.first_experiment_id < 0:
            raise InvalidParameterError("first_experiment_id", self.first_experiment_id, "must be >= 0")


@dataclass
class CampaignLog:
    """Everything a campaign measured, for reports and audits (the tuner's inputs, in order)."""

    frf: FrequencyResponse | None = None
    traces: list[Trace] = field(default_factory=list)
    final_trace: Trace | None = None


def run_campaign(
    executor: ExperimentExecutor,
    settings: CampaignSettings,
    *,
    on_step: Callable[[TuningStep], None] | None = None,
    log: CampaignLog | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> CampaignResult:
    """Run ``settings.iterations`` iterations of ``settings.mode`` and return the result.

    Feedback mode measures the plant FRF first (with the current, known-safe controller) and refuses to start
    from a controller the FRF says is unstable or (when constrained) violates the bound. Every accepted parameter
    set is checked the same way before ``executor.apply_controller``: one that fails is never applied, the
    campaign stops with the reason in ``stopped``, and the controller keeps its last accepted set. Feedforward and
    ripple modes do not change the feedback loop. A final experiment at the last parameters measures the cost.

    Cancelling: ``should_stop()`` is asked before each iteration, and the executor may raise
    :class:`~ift_ros.errors.CampaignCancelledError` instead of starting a call (the graph's does once a cancel was
    asked for: the experiment, IFT triple or FRF in flight ends first). Either way the campaign ends there:
    ``stopped`` is ``"cancelled after N iterations"``, the steps are the N completed ones (an iteration cut short
    leaves no step and applies nothing), no final experiment runs and ``final_cost_e`` is NaN.
    """
    log = log if log is not None else CampaignLog()
    params0 = executor.current_controller()
    run = _Run(params=params0, next_id=settings.first_experiment_id)
    try:
        _iterate(executor, settings, run, log, on_step, should_stop)
    except CampaignCancelledError:
        return CampaignResult(
            mode=settings.mode,
            steps=tuple(run.steps),
            initial=params0,
            final=run.params,
            stopped=f"cancelled after {len(run.steps)} iterations",
            final_cost_e=float("nan"),
        )
    final = executor.run_experiment(experiment_id=run.next_id, kind="final")
    log.final_trace = final
    fb = settings.feedback
    window = {
        "feedback": fb.window,
        "feedforward": settings.feedforward.window,
        "ripple": settings.ripple.window,
    }
    m = window_mask(final, executor.trajectory, window[settings.mode])
    e = final.e_m[m]
    return CampaignResult(
        mode=settings.mode,
        steps=tuple(run.steps),
        initial=params0,
        final=run.params,
        stopped=run.stopped,
        final_cost_e=float(e @ e) / (2.0 * len(e)) if settings.mode == "feedback" else float(e @ e),
    )


@dataclass
class _Run:
    """Where a campaign stands: the controller in force, why it stopped, the next experiment id, its steps."""

    params: ControllerParams
    next_id: int
    stopped: str = "completed"
    steps: list[TuningStep] = field(default_factory=list)


def _iterate(
    executor: ExperimentExecutor,
    settings: CampaignSettings,
    run: _Run,
    log: CampaignLog,
    on_step: Callable[[TuningStep], None] | None,
    should_stop: Callable[[], bool] | None,
) -> None:
    """The FRF and the iterations of :func:`run_campaign`, recorded in ``run`` as they complete."""
    steps = run.steps
    frf = None
    fb = settings.feedback
    bound = fb.bound if fb.constrained else None
    if settings.mode == "feedback":
        feedback_names(fb.parameters, len(run.params.notches))  # a notch it does not have: refused before any run
        # The FRF is measured with the current, known-safe controller; every later feedback change is judged on it.
        frf = executor.identify_frf(experiment_id=run.next_id)
        run.next_id += 1
        log.frf = frf
        verdict = check_controller(run.params, frf, bound=bound, epsilon_db=fb.epsilon_db)
        if not verdict.safe:
            raise UnsafeControllerError(f"the initial controller is refused: {verdict.reason}")
    for it in range(settings.iterations):
        if should_stop is not None and should_stop():
            raise CampaignCancelledError(f"cancelled before iteration {it}")
        if settings.mode == "feedback":
            tr_i, tr_ii, tr_iii = executor.run_ift_triple(first_experiment_id=run.next_id)
            run.next_id += 3
            log.traces.extend((tr_i, tr_ii, tr_iii))
            gamma = fb.gamma0 if not steps else next_gamma(steps[-2] if len(steps) > 1 else None, steps[-1], fb)
            step, new = feedback_update(
                run.params, (tr_i, tr_ii, tr_iii), frf, executor.trajectory, fb, iteration=it, gamma=gamma
            )
        else:
            tr = executor.run_experiment(experiment_id=run.next_id, kind=settings.mode)
            run.next_id += 1
            log.traces.append(tr)
            if settings.mode == "feedforward":
                step, new = feedforward_update(run.params, tr, executor.trajectory, settings.feedforward, iteration=it)
            else:
                step, new = ripple_update(run.params, tr, executor.trajectory, settings.ripple, iteration=it)
        if step.accepted and new != run.params and frf is not None:
            verdict = check_controller(new, frf, bound=bound, epsilon_db=fb.epsilon_db)
            if not verdict.safe:  # never applied: keep the last accepted set and stop, saying why
                step = dataclasses.replace(
                    step, accepted=False, rho_next=step.rho.copy(), note=f"refused: {verdict.reason}"
                )
                new = run.params
                run.stopped = f"stopped at iteration {it}: candidate refused ({verdict.reason})"
        if step.accepted and new != run.params:
            executor.apply_controller(new)
            run.params = new
        steps.append(step)
        if on_step is not None:
            on_step(step)
        if run.stopped != "completed":
            break


def rho_of(params: ControllerParams, mode: str, names: Sequence[str] = FEEDBACK_RHO_NAMES) -> np.ndarray:
    """The tuned vector of ``mode`` in ``params`` (feedback: the parameters ``names``)."""
    if mode == "feedback":
        return params.feedback_vector(names)
    if mode == "feedforward":
        return params.rho_feedforward
    if params.ripple is None:
        raise InvalidParameterError("ripple", None, "no ripple compensation configured")
    return params.ripple.theta

"""The campaign runner: iterates a tuning mode against an :class:`ExperimentRig`.

It does the experiments and applies accepted parameters; every decision is made by the pure update functions
(:func:`~ift_ros.core.tune.ift.feedback_update`, :func:`~ift_ros.core.tune.ff_tuning.feedforward_update`,
:func:`~ift_ros.core.tune.ripple_tuning.ripple_update`). Experiment ids are assigned deterministically from
``first_experiment_id``, so the same campaign against the same testbed reproduces exactly.

The combined mode ``"feedforward+feedback"`` runs, on one rig and in one campaign: the FRF experiment,
paper 2's feedforward tuning (``feedforward_before`` iterations), paper 1's constrained feedback IFT
(``iterations``), and the feedforward again (``feedforward_after``). Why in that order (measured on the
``wafer_stage`` scenario, see docs/results.md):

* the FRF first, with the initial controller, which must pass the gate on it (as in the feedback mode): no
  experiment runs on a loop the FRF calls unsafe, and every set the campaign applies, feedforward ones included,
  is gated on it. The plant FRF does not depend on the feedforward (its experiment runs without the reference);
* feedforward next: the feedforward tuner cannot touch the loop's robustness, and it removes
  the reference-induced error (the mass mismatch) that the feedback IFT would otherwise spend its robustness
  margin on. Feedback IFT tuned against that error raises the integrator (fi 20 -> 52 Hz from ff_acc = 18.5 kg;
  13 Hz when the feedforward was tuned first) and ends with a higher J_e than feedback tuned after the
  feedforward;
* the feedback then, against what is left (the disturbance), every candidate gated on the FRF as in the feedback
  mode;
* the feedforward again, briefly: its optimum in ``F = rho1 s^2 + rho2 s`` depends on the feedback controller
  when the plant is not in the feedforward's model set (eq. (27) has a resonance), so it is re-centred for the
  feedback just tuned. It does not change ``|S|`` or stability.

The feedforward's gradient stays valid with any feedback controller, and the IFT gradient with any feedforward
(experiment II's ``u_aux`` does not pass through the feedforward), so the parts need nothing from each other but
the controller in force. If a part stops (a refused candidate), the campaign stops there.

The mode ``"autotune"`` (:mod:`~ift_ros.core.tune.autotune`) starts from a safe, low-bandwidth controller: the FRF,
a placement of notches, low-pass and PID on it (``placement`` settings), then ``iterations`` trust-region IFT
steps (``autotune`` settings) under the ``feedback`` bound.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from ift_ros.core.declare import check_declared, flat_declared, group, setting
from ift_ros.core.emulate.rig import ExperimentRig
from ift_ros.core.emulate.trace import Trace
from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.model.controllers import FEEDBACK_RHO_NAMES, FEEDFORWARD_RHO_NAMES, ControllerParams, feedback_names
from ift_ros.core.model.trajectories import JerkProfile
from ift_ros.core.tune.autotune import AutotuneResult, AutotuneSettings, refined_names, run_autotune
from ift_ros.core.tune.ff_tuning import FeedforwardSettings, feedforward_update
from ift_ros.core.tune.ift import FeedbackSettings, feedback_update, next_gamma
from ift_ros.core.tune.modes import CAMPAIGN_MODES, GATED_MODES, CampaignMode
from ift_ros.core.tune.placement import PlacementSettings
from ift_ros.core.tune.ripple_tuning import RippleSettings, ripple_update
from ift_ros.core.tune.safety import check_controller
from ift_ros.core.tune.tuning import CampaignOutcome, CampaignResult, StepOutcome, TuningStep, window_mask
from ift_ros.errors import CampaignCancelledError, InvalidParameterError, UnsafeControllerError

MAX_ITERATIONS = 200
COMBINED_MODE = CampaignMode.COMBINED.value
"""Paper 2's feedforward, paper 1's feedback, then the feedforward again, in one campaign (see the module doc)."""


@dataclass(frozen=True)
class CampaignSettings:
    """What to tune and how.

    Attributes
    ----------
    mode : {"feedback", "feedforward", "ripple", "feedforward+feedback", "autotune"}
    iterations : int
        Number of tuning iterations, 1..200 (of the feedback part in ``"feedforward+feedback"``, of the
        refinement in ``"autotune"``).
    autotune, placement : AutotuneSettings, PlacementSettings
        ``"autotune"`` only: the refinement's rule, and how the FRF is read and the loop shaped.
    first_experiment_id : int
        Id of the campaign's first experiment; the rest follow in order.
    feedforward_before, feedforward_after : int
        ``"feedforward+feedback"`` only: feedforward iterations before and after the feedback part, 0..200.
    """

    mode: str = setting("feedback", request=True, choices=CAMPAIGN_MODES, description="what the campaign tunes")
    iterations: int = setting(
        10,
        request=True,
        lo=1,
        hi=MAX_ITERATIONS,
        description="tuning iterations (of the feedback part in feedforward+feedback, of the refinement in autotune)",
    )
    feedback: FeedbackSettings = group(factory=FeedbackSettings, prefix="feedback.")
    feedforward: FeedforwardSettings = group(factory=FeedforwardSettings, prefix="feedforward.")
    ripple: RippleSettings = group(factory=RippleSettings, prefix="ripple.")
    autotune: AutotuneSettings = group(factory=AutotuneSettings, prefix="autotune.")
    placement: PlacementSettings = group(factory=PlacementSettings, prefix="placement.")
    first_experiment_id: int = setting(1, lo=0, description="id of the campaign's first experiment")
    feedforward_before: int = setting(
        3, lo=0, hi=MAX_ITERATIONS, description="feedforward+feedback: feedforward iterations before the feedback"
    )
    feedforward_after: int = setting(
        2, lo=0, hi=MAX_ITERATIONS, description="feedforward+feedback: feedforward iterations after the feedback"
    )

    def __post_init__(self) -> None:
        check_declared(self)
        self.feedforward.validated()
        self.ripple.validated()

    @property
    def total_iterations(self) -> int:
        """Iterations over every part (``iterations`` but in ``"feedforward+feedback"``, and in ``"autotune"``,
        whose feedforward parts add ``autotune.feedforward_before + autotune.feedforward_after``)."""
        if self.mode == CampaignMode.AUTOTUNE:
            return self.iterations + self.autotune.feedforward_before + self.autotune.feedforward_after
        return sum(n for _, n in campaign_parts(self))


@dataclass
class CampaignLog:
    """Everything a campaign measured, for reports and audits (the tuner's inputs, in order), and the candidates
    the FRF gate refused (never applied; kept so an audit that knows the plant can judge the gate)."""

    frf: FrequencyResponse | None = None
    traces: list[Trace] = field(default_factory=list)
    final_trace: Trace | None = None
    refused: list[ControllerParams] = field(default_factory=list)
    autotune: AutotuneResult | None = None
    """An ``"autotune"`` campaign's whole account (the placement, ``|S|`` and ``J_e`` at each stage)."""


def run_campaign(
    rig: ExperimentRig,
    settings: CampaignSettings,
    *,
    on_step: Callable[[TuningStep], None] | None = None,
    log: CampaignLog | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> CampaignResult:
    """Run ``settings.iterations`` iterations of ``settings.mode`` and return the result.

    Feedback and feedforward+feedback modes measure the plant FRF first (with the current controller) and refuse
    to start from a controller the FRF says is unstable or (when constrained) violates the bound. Every accepted
    parameter set is checked the same way before ``rig.apply_controller``: one that fails is never applied,
    the campaign stops with the reason in ``stopped``, and the controller keeps its last accepted set. Feedforward
    and ripple modes do not change the feedback loop. A final experiment at the last parameters measures the cost.

    Cancelling: ``should_stop()`` is asked before each iteration, and the rig may raise
    :class:`~ift_ros.errors.CampaignCancelledError` instead of starting a call (the graph's does once a cancel was
    asked for: the experiment, IFT triple or FRF in flight ends first). Either way the campaign ends there:
    ``outcome`` is :attr:`~ift_ros.core.tune.tuning.CampaignOutcome.CANCELLED` and ``stopped`` says
    ``"cancelled after N iterations"``, the steps are the N completed ones (an iteration cut short
    leaves no step and applies nothing), no final experiment runs and ``final_cost_e`` is NaN.
    """
    log = log if log is not None else CampaignLog()
    if settings.mode == CampaignMode.AUTOTUNE:
        account = run_autotune(rig, settings, on_step=on_step, should_stop=should_stop)
        log.frf, log.autotune = account.frf, account
        return account.campaign_result()
    params0 = rig.current_controller()
    run = _Run(params=params0, next_id=settings.first_experiment_id)
    try:
        if settings.mode in (CampaignMode.FEEDBACK, CampaignMode.COMBINED):
            # a notch the controller does not have is refused before anything runs
            feedback_names(settings.feedback.parameters, len(params0.notches))
            _measure_frf(rig, settings, run, log)
        for mode, iterations in campaign_parts(settings):
            _iterate(rig, settings, run, log, on_step, should_stop, mode, iterations)
            if run.outcome is not CampaignOutcome.COMPLETED:
                break
    except CampaignCancelledError:
        return CampaignResult(
            mode=settings.mode,
            steps=tuple(run.steps),
            initial=params0,
            final=run.params,
            stopped=f"cancelled after {len(run.steps)} iterations",
            final_cost_e=float("nan"),
            outcome=CampaignOutcome.CANCELLED,
        )
    final = rig.run_experiment(experiment_id=run.next_id, kind="final")
    log.final_trace = final
    return CampaignResult(
        mode=settings.mode,
        steps=tuple(run.steps),
        initial=params0,
        final=run.params,
        stopped=run.stopped,
        final_cost_e=campaign_cost(final, rig.trajectory, settings),
        outcome=run.outcome,
    )


def campaign_cost(trace: Trace, trajectory: JerkProfile, settings: CampaignSettings) -> float:
    """The cost a campaign of ``settings.mode`` reports for one experiment, in m^2.

    Feedback: ``J_e = e^T e / 2N`` over the feedback window (paper 1 eq. 1); feedforward and ripple: the sum of
    squared error over their window (paper 2 eq. 1). ``trace`` is one experiment on ``trajectory``.
    """
    window: dict[str, tuple[str, ...]] = {
        CampaignMode.FEEDBACK: settings.feedback.window,
        CampaignMode.FEEDFORWARD: settings.feedforward.window,
        CampaignMode.RIPPLE: settings.ripple.window,
        CampaignMode.COMBINED: settings.feedback.window,
        CampaignMode.AUTOTUNE: settings.feedback.window,
    }
    e = trace.e_m[window_mask(trace, trajectory, window[settings.mode])]
    return float(e @ e) / (2.0 * len(e)) if settings.mode in GATED_MODES else float(e @ e)


COMMON_SETTINGS = ("mode", "iterations", "first_experiment_id")
"""The settings every mode reads."""
MODE_READS: dict[str, tuple[str, ...]] = {
    CampaignMode.FEEDBACK: ("feedback.",),
    CampaignMode.FEEDFORWARD: ("feedforward.",),
    CampaignMode.RIPPLE: ("ripple.",),
    CampaignMode.COMBINED: ("feedback.", "feedforward.", "feedforward_before", "feedforward_after"),
    CampaignMode.AUTOTUNE: ("feedback.", "feedforward.", "autotune.", "placement."),
}
"""The settings (flat names; a name ending in ``.``: its whole group) each mode reads, besides
:data:`COMMON_SETTINGS`."""
MODE_SKIPS: dict[str, tuple[str, ...]] = {
    # autotune takes S_b, epsilon and the window of the feedback settings; its refinement is a trust-region step
    # (autotune.*) over the parameters it places, not paper 1's step, and its feedforward gains follow the trajectory
    CampaignMode.AUTOTUNE: (
        "feedback.alpha_m2",
        "feedback.gamma0",
        "feedback.parameters",
        "feedback.frf_margin_db",
        "feedforward.parameters",
    ),
}
"""Within the groups of :data:`MODE_READS`, what a mode does not read."""


def reads_setting(mode: str, name: str) -> bool:
    """Whether a campaign of ``mode`` (one of :data:`CAMPAIGN_MODES`) reads the setting ``name`` (a flat name,
    ``feedback.parameters``)."""
    if name in COMMON_SETTINGS:
        return True
    if name in MODE_SKIPS.get(mode, ()):
        return False
    return any(name == r or (r.endswith(".") and name.startswith(r)) for r in MODE_READS[mode])


def check_request_applies(mode: str, named: Mapping[str, object]) -> None:
    """Refuse a request that names a setting its campaign's ``mode`` does not read (``named``: flat name -> value,
    what the request sets): a field a mode would silently ignore is a mistake in the request.

    Raises
    ------
    InvalidParameterError
        Naming the first such setting by its request field (``feedback_parameters``), the mode, and the modes that
        read it.
    """
    fields = {f.name: f.setting.request for f in flat_declared(CampaignSettings)}
    for name, value in named.items():
        if reads_setting(mode, name):
            continue
        req = fields.get(name)
        field_name = req if isinstance(req, str) else name.rsplit(".", 1)[-1] if req else name
        readers = [m for m in CAMPAIGN_MODES if reads_setting(m, name)]
        raise InvalidParameterError(
            field_name,
            list(value) if isinstance(value, tuple) else value,
            f"does not apply to mode {mode}: a {mode} campaign does not read {name} "
            f"(modes {', '.join(readers)} do); leave it unset",
        )


def campaign_parts(settings: CampaignSettings) -> tuple[tuple[str, int], ...]:
    """The single-mode parts a campaign runs, in order, as ``(mode, iterations)``; empty parts left out."""
    if settings.mode != CampaignMode.COMBINED:
        return ((settings.mode, settings.iterations),)
    parts = (
        (CampaignMode.FEEDFORWARD.value, settings.feedforward_before),
        (CampaignMode.FEEDBACK.value, settings.iterations),
        (CampaignMode.FEEDFORWARD.value, settings.feedforward_after),
    )
    return tuple(p for p in parts if p[1] > 0)


@dataclass
class _Run:
    """Where a campaign stands: the controller in force, why it stopped, the next experiment id, its steps."""

    params: ControllerParams
    next_id: int
    stopped: str = "completed"
    outcome: CampaignOutcome = CampaignOutcome.COMPLETED
    steps: list[TuningStep] = field(default_factory=list)
    frf: FrequencyResponse | None = None


def _measure_frf(rig: ExperimentRig, settings: CampaignSettings, run: _Run, log: CampaignLog) -> None:
    """Measure the plant FRF with the controller in force and refuse to go on if that controller fails the gate.

    The FRF is measured with the current, known-safe controller; every later change is judged on it.

    Raises
    ------
    UnsafeControllerError
        If the controller in force is unstable on the FRF or (constrained) violates the bound.
    """
    fb = settings.feedback
    run.frf = log.frf = rig.identify_frf(experiment_id=run.next_id)
    run.next_id += 1
    bound = fb.bound if fb.constrained else None
    verdict = check_controller(run.params, run.frf, bound=bound, epsilon_db=fb.epsilon_db)
    if not verdict.safe:
        raise UnsafeControllerError(f"the initial controller is refused: {verdict.reason}")


def _iterate(
    rig: ExperimentRig,
    settings: CampaignSettings,
    run: _Run,
    log: CampaignLog,
    on_step: Callable[[TuningStep], None] | None,
    should_stop: Callable[[], bool] | None,
    mode: str,
    iterations: int,
) -> None:
    """The FRF and the iterations of one part of :func:`run_campaign` (``mode`` for ``iterations``), recorded in
    ``run`` as they complete; iterations are numbered on from the steps already in ``run``."""
    steps: list[TuningStep] = []  # this part's, for the step size
    first = len(run.steps)
    frf = run.frf  # measured before the first part (feedback and combined modes); every change is gated on it
    fb = settings.feedback
    bound = fb.bound if fb.constrained else None
    for it in range(first, first + iterations):
        if should_stop is not None and should_stop():
            raise CampaignCancelledError(f"cancelled before iteration {it}")
        if mode == CampaignMode.FEEDBACK:
            tr_i, tr_ii, tr_iii = rig.run_ift_triple(first_experiment_id=run.next_id)
            run.next_id += 3
            log.traces.extend((tr_i, tr_ii, tr_iii))
            gamma = fb.gamma0 if not steps else next_gamma(steps[-2] if len(steps) > 1 else None, steps[-1], fb)
            step, new = feedback_update(
                run.params, (tr_i, tr_ii, tr_iii), frf, rig.trajectory, fb, iteration=it, gamma=gamma
            )
        else:
            tr = rig.run_experiment(experiment_id=run.next_id, kind=mode)
            run.next_id += 1
            log.traces.append(tr)
            if mode == CampaignMode.FEEDFORWARD:
                step, new = feedforward_update(run.params, tr, rig.trajectory, settings.feedforward, iteration=it)
            else:
                step, new = ripple_update(run.params, tr, rig.trajectory, settings.ripple, iteration=it)
        if step.accepted and new != run.params and frf is not None:
            verdict = check_controller(new, frf, bound=bound, epsilon_db=fb.epsilon_db)
            if not verdict.safe:  # never applied: keep the last accepted set and stop, saying why
                log.refused.append(new)
                step = dataclasses.replace(
                    step,
                    accepted=False,
                    rho_next=step.rho.copy(),
                    note=f"refused: {verdict.reason}",
                    outcome=StepOutcome.REFUSED,
                )
                new = run.params
                run.stopped = f"stopped at iteration {it}: candidate refused ({verdict.reason})"
                run.outcome = CampaignOutcome.REFUSED
        if step.accepted and new != run.params:
            rig.apply_controller(new)
            run.params = new
        steps.append(step)
        run.steps.append(step)
        if on_step is not None:
            on_step(step)
        if run.outcome is not CampaignOutcome.COMPLETED:
            break


def rho_of(
    params: ControllerParams,
    mode: str,
    names: Sequence[str] = FEEDBACK_RHO_NAMES,
    *,
    feedforward: Sequence[str] = FEEDFORWARD_RHO_NAMES,
) -> np.ndarray:
    """The tuned vector of ``mode`` in ``params`` (feedback: the parameters ``names``; feedforward: the gains
    ``feedforward``; ``"feedforward+feedback"``: the feedforward's, then the feedback's, the order of its default
    parts; ``"autotune"``: ``kp, fd_hz, fi_hz`` and each notch's frequencies,
    :func:`~ift_ros.core.tune.autotune.refined_names`)."""
    if mode == CampaignMode.FEEDBACK:
        return params.feedback_vector(names)
    if mode == CampaignMode.AUTOTUNE:
        return params.feedback_vector(refined_names(len(params.notches)))
    if mode == CampaignMode.FEEDFORWARD:
        return params.feedforward_vector(feedforward)
    if mode == CampaignMode.COMBINED:
        return np.concatenate([params.feedforward_vector(feedforward), params.feedback_vector(names)])
    if params.ripple is None:
        raise InvalidParameterError("ripple", None, "no ripple compensation configured")
    return params.ripple.theta

"""Data types shared by every tuner: what one iteration decided and what a campaign produced.

A tuner update is pure: ``update(params, traces, frf, settings) -> (TuningStep, new_params)``; the campaign
runner does the experiments. That is what lets ``retune`` recompute every decision from a bag.
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ift_ros.core.emulate.trace import Trace
from ift_ros.core.model.controllers import ControllerParams
from ift_ros.core.model.lti import BoolArray, FloatArray
from ift_ros.core.model.trajectories import JerkProfile
from ift_ros.core.tune.modes import SINGLE_MODES
from ift_ros.errors import InvalidParameterError

MODES = SINGLE_MODES
"""The modes a tuning step has (:data:`~ift_ros.core.tune.modes.SINGLE_MODES`)."""


class StepOutcome(enum.Enum):
    """How one tuner iteration ended; the step's ``note`` says it in words for people.

    ``ACCEPTED``, ``CONSTRAINED`` and ``BACKED_OFF`` steps are applied (``TuningStep.accepted``); the others keep
    the parameters the iteration ran with.
    """

    ACCEPTED = "accepted"
    """The candidate as computed (feedback: it met the constraint at once)."""
    CONSTRAINED = "constrained"
    """Brought within ``g <= epsilon`` on the measured FRF by inner iterations (paper 1 eqs. 23-26)."""
    BACKED_OFF = "backed off"
    """Shortened along the step until the measured FRF called it safe."""
    NO_SAFE_STEP = "no safe step"
    """No fraction of the step is safe on the measured FRF: the parameters are kept."""
    NO_VALID_STEP = "no valid step"
    """Every step length left the parameters' valid range (a frequency <= 0, say): the parameters are kept."""
    REFUSED = "refused"
    """The campaign's safety gate refused the step's set, which was never applied (the campaign stops)."""


class CampaignOutcome(enum.Enum):
    """How a campaign ended; ``CampaignResult.stopped`` says it in words for people."""

    COMPLETED = "completed"
    """Every iteration ran."""
    REFUSED = "refused"
    """Stopped at a candidate the safety gate refused; the controller keeps its last accepted set."""
    CANCELLED = "cancelled"
    """Stopped on a cancel, after the call in flight; the iteration it cut short left no step."""


@dataclass(frozen=True)
class TuningStep:
    """One iteration of a tuner.

    Attributes
    ----------
    iteration : int
        0-based iteration number.
    parameter_names : tuple of str
    rho : ndarray, shape (m,)
        Parameters the iteration's experiments ran with.
    rho_next : ndarray, shape (m,)
        The update (equal to ``rho`` when nothing was accepted).
    cost : float
        ``J`` at ``rho`` (feedback: ``J_e + alpha J_g``; feedforward/ripple: the data cost).
    cost_e : float
        The time-domain part ``J_e`` (m^2).
    gradient : ndarray, shape (m,)
    hessian : ndarray, shape (m, m)
        Gauss-Newton approximation used for the step (``R`` for feedforward).
    g_db : float
        Constraint value at ``rho`` on the measured FRF (dB); NaN where not applicable.
    g_next_db : float
        Constraint value predicted for ``rho_next`` (dB); NaN where not applicable.
    gamma : float
        Step size used.
    inner_iterations : int
        Constraint iterations (eqs. 23-26) needed to bring ``g`` under ``epsilon``.
    accepted : bool
        Whether ``rho_next`` was applied.
    note : str
        Why the step ended as it did, in words.
    experiment_ids : tuple of int
        The experiments that fed this step.
    extra : dict of str to float
        Figures of the step that only some tuners have (feedforward, ripple: the peak ``|e|`` and the predicted
        cost).
    outcome : StepOutcome
        How the step ended, for code to act on.
    """

    iteration: int
    parameter_names: tuple[str, ...]
    rho: FloatArray
    rho_next: FloatArray
    cost: float
    cost_e: float
    gradient: FloatArray
    hessian: FloatArray
    g_db: float = float("nan")
    g_next_db: float = float("nan")
    gamma: float = 1.0
    inner_iterations: int = 0
    accepted: bool = True
    note: str = ""
    experiment_ids: tuple[int, ...] = ()
    extra: dict[str, float] = field(default_factory=dict, compare=False)
    outcome: StepOutcome = StepOutcome.ACCEPTED


@dataclass(frozen=True)
class CampaignResult:
    """A finished (or stopped) campaign: ``outcome`` says how it ended, ``stopped`` says it in words."""

    mode: str
    steps: tuple[TuningStep, ...]
    initial: ControllerParams
    final: ControllerParams
    stopped: str = "completed"
    final_cost_e: float = float("nan")
    outcome: CampaignOutcome = CampaignOutcome.COMPLETED

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """The tuned parameters; a campaign of several parts (``"feedforward+feedback"``) tunes the union of its
        parts' parameters, in the order they first appear."""
        return rho_history_of([(s.parameter_names, s.rho, s.rho_next) for s in self.steps])[0]

    @property
    def rho_history(self) -> FloatArray:
        """Shape (iterations + 1, m): the start and every update, over :attr:`parameter_names` (see
        :func:`rho_history_of`)."""
        return rho_history_of([(s.parameter_names, s.rho, s.rho_next) for s in self.steps])[1]


def rho_history_of(
    steps: Sequence[tuple[Sequence[str], FloatArray, FloatArray]],
) -> tuple[tuple[str, ...], FloatArray]:
    """The parameter names and the history of ``steps`` given as ``(names, rho, rho_next)``, in order.

    Returns the union of the names in the order they first appear and an array of shape (len(steps) + 1, m): the
    start and every update. In a campaign of several parts a step changes its own part's parameters only; the
    others keep their values (a parameter's start is the ``rho`` of the first step that tunes it, which no earlier
    part moved). With one part this is ``vstack([rho_0, rho_next_0, rho_next_1, ...])``. No steps: ``()`` and an
    array of shape (0, 0).
    """
    if not steps:
        return (), np.zeros((0, 0))
    names: list[str] = []
    row: dict[str, float] = {}
    for step_names, rho, _ in steps:
        for n, v in zip(step_names, rho, strict=True):
            if n not in row:
                names.append(n)
                row[n] = float(v)
    rows = [[row[n] for n in names]]
    for step_names, _, rho_next in steps:
        row.update(zip(step_names, (float(v) for v in rho_next), strict=True))
        rows.append([row[n] for n in names])
    return tuple(names), np.array(rows)


def window_mask(trace: Trace, trajectory: JerkProfile, phases: tuple[str, ...] | None) -> BoolArray:
    """Boolean mask (N,) of the samples in the named trajectory phases; ``None`` or ``()`` = every sample."""
    if not phases:
        return np.ones(len(trace), dtype=bool)
    m = np.zeros(len(trace), dtype=bool)
    for name in phases:
        ph = trajectory.phase(name)
        m[trace.window(ph.t0_s, ph.t1_s)] = True
    if not m.any():
        raise InvalidParameterError("window", phases, "selects no samples of the trace")
    return m

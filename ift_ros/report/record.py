"""What a campaign report shows, as one pure data object.

A :class:`CampaignRecord` holds everything the figures and the HTML page need and nothing they would have to
recompute from a plant: the tuner's steps, the controllers before and after, the measured FRF, the experiment
traces in order, the tuning reference and the cost window. An offline run fills it with
:meth:`CampaignRecord.from_campaign`; a bag reader fills the same fields from recorded messages.

No matplotlib and no ROS here: the record can be built and inspected anywhere.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ift_ros.core.emulate.trace import Trace
from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.model.controllers import FEEDBACK_RHO_NAMES, FEEDFORWARD_RHO_NAMES, ControllerParams
from ift_ros.core.model.lti import FloatArray
from ift_ros.core.model.trajectories import JerkProfile
from ift_ros.core.tune.campaign import CampaignLog, CampaignSettings, rho_of
from ift_ros.core.tune.ift import SensitivityBound
from ift_ros.core.tune.modes import CampaignMode
from ift_ros.core.tune.ripple_tuning import ripple_parameter_names
from ift_ros.core.tune.tuning import MODES, CampaignResult, TuningStep, window_mask
from ift_ros.errors import InvalidParameterError

if TYPE_CHECKING:
    from ift_ros.core.scenario import Scenario

PARAMETER_UNITS: dict[str, str] = {
    "kp": "N/m",
    "fd_hz": "Hz",
    "fi_hz": "Hz",
    "lp_f_hz": "Hz",
    "ff_acc": "N s²/m",
    "ff_vel": "N s/m",
    "ff_jerk": "N s³/m",
    "ff_snap": "N s⁴/m",
    "gamma0": "-",
    "gamma1": "1/m",
}
"""Units of the tuned parameters; ripple ``a_k``, ``b_k`` are dimensionless."""


def parameter_unit(name: str) -> str:
    """Unit of a tuned parameter (``"-"`` for dimensionless ones such as the ripple ``a_k``, ``b_k``)."""
    if name.startswith("notch") and name.endswith("_hz"):
        return "Hz"
    return PARAMETER_UNITS.get(name, "-")


def default_parameter_names(mode: str, params: ControllerParams) -> tuple[str, ...]:
    """The names of the vector ``mode`` tunes in ``params`` (used when a campaign recorded no step)."""
    if mode == CampaignMode.FEEDBACK:
        return FEEDBACK_RHO_NAMES
    if mode == CampaignMode.FEEDFORWARD:
        return FEEDFORWARD_RHO_NAMES
    if params.ripple is None:
        raise InvalidParameterError("ripple", None, "ripple mode needs a configured ripple compensation")
    return ripple_parameter_names(params.ripple)


def data_cost(e_m: FloatArray, mode: str) -> float:
    """The data cost of a windowed error ``e_m`` (m) as the tuner of ``mode`` defines it, m^2.

    Feedback: ``J_e = e^T e / 2N`` (paper 1 eq. 1); feedforward and ripple: ``sum e^2`` (paper 2 eq. 1).
    """
    e = np.asarray(e_m, dtype=float)
    if mode == CampaignMode.FEEDBACK:
        return float(e @ e) / (2.0 * len(e))
    return float(e @ e)


@dataclass(frozen=True, kw_only=True, eq=False)
class CampaignRecord:
    """Everything a report of one tuning campaign needs.

    Attributes
    ----------
    mode : {"feedback", "feedforward", "ripple"}
    parameter_names : tuple of str, length m
        Names of the tuned vector, in the order of ``TuningStep.rho``.
    steps : tuple of TuningStep
        One per iteration, in order.
    initial, final : ControllerParams
        The controller before the first and after the last iteration.
    frf : FrequencyResponse or None
        The measured plant FRF (m/N); feedback mode only.
    traces : tuple of Trace
        Every tuning experiment in the order it ran (feedback: I, II, III per iteration). ``traces[0]`` is the
        "before" experiment.
    final_trace : Trace or None
        The final experiment at ``final``: the "after" experiment.
    trajectory : JerkProfile
        The tuning reference (its phases give the cost window).
    window : tuple of str
        The trajectory phases of the cost; ``()`` = every sample.
    sb_db_curve : SensitivityBound
        ``S_b`` (dB), paper 1 eq. (3).
    epsilon_db : float
        Tolerated violation of ``S_b`` (dB), paper 1 remark 1.
    title : str
    source : str
        Where the data came from (a scenario file, a bag path).
    final_cost_e : float
        Data cost of the final experiment (m^2); NaN = compute it from ``final_trace``.
    stopped : str
        ``"completed"`` or why the campaign ended early.
    """

    mode: str
    parameter_names: tuple[str, ...]
    steps: tuple[TuningStep, ...]
    initial: ControllerParams
    final: ControllerParams
    frf: FrequencyResponse | None
    traces: tuple[Trace, ...]
    final_trace: Trace | None
    trajectory: JerkProfile
    window: tuple[str, ...]
    sb_db_curve: SensitivityBound
    epsilon_db: float
    title: str
    source: str
    final_cost_e: float = math.nan
    stopped: str = "completed"

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise InvalidParameterError("mode", self.mode, f"must be one of {MODES}")
        m = len(self.parameter_names)
        for s in self.steps:
            if s.rho.shape != (m,) or s.rho_next.shape != (m,):
                raise InvalidParameterError(
                    f"steps[{s.iteration}].rho", s.rho.shape, f"must have {m} entries like parameter_names"
                )
        for name in self.window:
            self.trajectory.phase(name)  # raises on an unknown phase
        if not math.isfinite(self.epsilon_db) or self.epsilon_db < 0.0:
            raise InvalidParameterError("epsilon_db", self.epsilon_db, "must be finite and >= 0 dB")

    # -- construction ---------------------------------------------------------------------------------------
    @classmethod
    def from_campaign(
        cls,
        result: CampaignResult,
        log: CampaignLog,
        scenario: Scenario,
        *,
        settings: CampaignSettings | None = None,
        title: str | None = None,
        source: str | None = None,
    ) -> CampaignRecord:
        """Build the record of an offline campaign.

        Parameters
        ----------
        result : CampaignResult
            What :func:`~ift_ros.core.tune.campaign.run_campaign` returned.
        log : CampaignLog
            The log passed to the same ``run_campaign`` call.
        scenario : Scenario
            The scenario whose rig ran it (gives the trajectory and, by default, the settings).
        settings : CampaignSettings, optional
            The settings the campaign ran with, when not ``scenario.campaign`` (e.g. fewer iterations). The
            cost window and the sensitivity bound are taken from here.
        title, source : str, optional
            Default: ``"<scenario>: <mode> tuning"`` and the scenario's file.
        """
        s = settings if settings is not None else scenario.campaign
        windows = {"feedback": s.feedback.window, "feedforward": s.feedforward.window, "ripple": s.ripple.window}
        tuned = {"feedback": s.feedback.parameters, "feedforward": s.feedforward.parameters}
        names = result.parameter_names or tuned.get(result.mode) or default_parameter_names(result.mode, result.initial)
        return cls(
            mode=result.mode,
            parameter_names=names,
            steps=result.steps,
            initial=result.initial,
            final=result.final,
            frf=log.frf,
            traces=tuple(log.traces),
            final_trace=log.final_trace,
            trajectory=scenario.trajectory,
            window=tuple(windows[result.mode]),
            sb_db_curve=s.feedback.bound,
            epsilon_db=float(s.feedback.epsilon_db),
            title=title if title is not None else f"{scenario.name}: {result.mode} tuning",
            source=source if source is not None else scenario.source,
            final_cost_e=float(result.final_cost_e),
            stopped=result.stopped,
        )

    # -- views ----------------------------------------------------------------------------------------------
    @property
    def iterations(self) -> int:
        return len(self.steps)

    @property
    def before(self) -> Trace | None:
        """The first experiment of iteration 0 (at ``initial``), or None when no iteration ran."""
        return self.traces[0] if self.traces else None

    @property
    def after(self) -> Trace | None:
        """The final experiment (at ``final``)."""
        return self.final_trace

    @property
    def rho_initial(self) -> FloatArray:
        """The tuned vector of ``initial``, shape (m,)."""
        return rho_of(self.initial, self.mode, self.parameter_names, feedforward=self._feedforward_names)

    @property
    def rho_final(self) -> FloatArray:
        """The tuned vector of ``final``, shape (m,)."""
        return rho_of(self.final, self.mode, self.parameter_names, feedforward=self._feedforward_names)

    @property
    def _feedforward_names(self) -> tuple[str, ...]:
        """The feedforward gains a feedforward campaign tuned (paper 2's two otherwise)."""
        return self.parameter_names if self.mode == CampaignMode.FEEDFORWARD else FEEDFORWARD_RHO_NAMES

    @property
    def rho_history(self) -> FloatArray:
        """Shape (iterations + 1, m): row ``i`` is what iteration ``i`` ran with, the last row is ``final``."""
        if not self.steps:
            return np.atleast_2d(self.rho_initial)
        return np.vstack([s.rho for s in self.steps] + [self.rho_final])

    @property
    def cost_name(self) -> str:
        """What ``cost_history`` holds, for labels."""
        return "J_e = eᵀe / 2N" if self.mode == CampaignMode.FEEDBACK else "sum of squared error Σe²"

    def window_mask(self, trace: Trace) -> NDArray[np.bool_]:
        """Boolean mask (N,) of the cost-window samples of ``trace``."""
        return np.asarray(window_mask(trace, self.trajectory, self.window), dtype=bool)

    def final_cost(self) -> float:
        """The final experiment's data cost (m^2): ``final_cost_e``, else computed from ``final_trace``."""
        if math.isfinite(self.final_cost_e):
            return self.final_cost_e
        if self.final_trace is None:
            return math.nan
        return data_cost(self.final_trace.e_m[self.window_mask(self.final_trace)], self.mode)

    @property
    def cost_history(self) -> FloatArray:
        """Data cost per iteration (``steps[i].cost_e``) then the final experiment's, shape (iterations + 1,),
        m^2."""
        return np.array([s.cost_e for s in self.steps] + [self.final_cost()], dtype=float)

    @property
    def g_history_db(self) -> FloatArray:
        """Constraint ``g`` (dB) at each iteration's parameters, shape (iterations,); NaN where n/a."""
        return np.array([s.g_db for s in self.steps], dtype=float)

"""Where experiments come from, as the tuner sees it.

The tuner talks to an :class:`ExperimentRig` only: it applies controllers, asks for experiments on the
tuning reference and for an FRF measurement, and gets traces and frequency-response data back. It never sees
the plant. :class:`InProcessRig` wraps the emulator in-process; the ROS orchestrator client implements the
same protocol over services, and a bag reader implements it for replay.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from ift_ros.core.declare import NYQUIST, check_declared, setting
from ift_ros.core.emulate.testbed import SimulatedTestbed
from ift_ros.core.emulate.trace import Trace
from ift_ros.core.identify.frf import FrequencyResponse, estimate_plant_frf_from_signals, identification_excitation
from ift_ros.core.model.controllers import ControllerParams
from ift_ros.core.model.lti import FloatArray
from ift_ros.core.model.trajectories import JerkProfile
from ift_ros.errors import ExperimentAbortedError, InvalidParameterError


@dataclass(frozen=True)
class FrfSettings:
    """How the FRF experiment is run: duration (s), excitation RMS (m), band edge and resolution (Hz)."""

    duration_s: float = setting(
        20.0, unit="s", lo=0.0, hi=3600.0, lo_open=True, description="length of the FRF excitation experiment"
    )
    amplitude_m: float = setting(
        1e-6, unit="m", lo=0.0, hi=1e-2, lo_open=True, description="RMS of the excitation added to the reference"
    )
    f_max_hz: float = setting(
        4500.0, unit="Hz", lo=0.0, hi=NYQUIST, lo_open=True, hi_open=True, description="upper edge of the FRF band"
    )
    resolution_hz: float = setting(
        2.0, unit="Hz", lo=0.0, hi=1000.0, lo_open=True, description="frequency resolution of the estimate"
    )

    def __post_init__(self) -> None:
        check_declared(self)


FRF_SETTLE_S = 0.1
"""The FRF estimate discards this much of the excitation experiment (the loop's transient), s."""


@dataclass(frozen=True)
class FrfPlan:
    """One FRF experiment as it runs: the excitation both sides make from these numbers, and the estimate.

    Attributes
    ----------
    experiment_id : int
        Also the excitation's seed.
    duration_s, rms_m, f_max_hz, resolution_hz, ts_s : float
        Length (s), excitation RMS (m), excitation band edge and estimate resolution (Hz), sample time (s).
    """

    experiment_id: int
    duration_s: float
    rms_m: float
    f_max_hz: float
    resolution_hz: float
    ts_s: float

    def excitation(self) -> FloatArray:
        """The excitation added to the loop, shape (round(duration_s / ts_s) + 1,), m."""
        return identification_excitation(
            self.experiment_id, duration_s=self.duration_s, rms_m=self.rms_m, f_max_hz=self.f_max_hz, ts_s=self.ts_s
        )

    def estimate(self, d_m: FloatArray, u_n: FloatArray, y_m: FloatArray, *, ts_s: float) -> FrequencyResponse:
        """The plant FRF from the experiment's excitation ``d_m``, commanded force ``u_n`` (feedback plus
        feedforward) and output ``y_m``, shape (N,) each.

        Raises
        ------
        ExperimentAbortedError
            If the stage returned another number of samples than the excitation has.
        """
        if np.shape(y_m)[0] != np.shape(d_m)[0] or np.shape(u_n)[0] != np.shape(d_m)[0]:
            raise ExperimentAbortedError(
                f"FRF experiment {self.experiment_id}: the stage returned {np.shape(y_m)[0]} samples "
                f"for {np.shape(d_m)[0]} of excitation"
            )
        return estimate_plant_frf_from_signals(
            d_m,
            u_n,
            y_m,
            ts_s=ts_s,
            experiment_id=self.experiment_id,
            resolution_hz=self.resolution_hz,
            settle_s=FRF_SETTLE_S,
        )


def plan_frf(
    settings: FrfSettings,
    *,
    experiment_id: int,
    ts_s: float,
    duration_s: float = 0.0,
    amplitude_m: float = 0.0,
    max_duration_s: float = math.inf,
    max_amplitude_m: float = math.inf,
) -> FrfPlan:
    """The FRF experiment ``settings`` describe, with a request's ``duration_s`` / ``amplitude_m`` (0: the
    settings') within the limits ``max_duration_s`` / ``max_amplitude_m``.

    Raises
    ------
    InvalidParameterError
        For a duration or amplitude out of range (nothing runs): a duration too short for four Welch segments at the
        settings' resolution, or above the limit.
    """
    shortest = FRF_SETTLE_S + 4.0 / settings.resolution_hz + ts_s  # 4 Welch segments after settling
    if not (duration_s == 0.0 or (math.isfinite(duration_s) and shortest <= duration_s <= max_duration_s)):
        raise InvalidParameterError(
            "duration_s",
            duration_s,
            f"must lie in [{shortest:g}, {max_duration_s:g}] s for a {settings.resolution_hz:g} Hz resolution "
            f"(0 = the scenario's {settings.duration_s:g} s)",
        )
    if not (amplitude_m == 0.0 or (math.isfinite(amplitude_m) and 0.0 < amplitude_m <= max_amplitude_m)):
        raise InvalidParameterError(
            "amplitude_m",
            amplitude_m,
            f"must lie in (0, {max_amplitude_m:g}] m (0 = the scenario's {settings.amplitude_m:g} m; "
            "max_frf_amplitude_m)",
        )
    return FrfPlan(
        experiment_id=int(experiment_id),
        duration_s=duration_s or settings.duration_s,
        rms_m=amplitude_m or settings.amplitude_m,
        f_max_hz=settings.f_max_hz,
        resolution_hz=settings.resolution_hz,
        ts_s=ts_s,
    )


@runtime_checkable
class ExperimentRig(Protocol):
    """What a testbed offers a tuner."""

    @property
    def trajectory(self) -> JerkProfile:
        """The tuning reference the experiments run (the tuner knows what it commands)."""
        ...

    def current_controller(self) -> ControllerParams:
        """The controller applied now."""
        ...

    def apply_controller(self, params: ControllerParams) -> None:
        """Apply ``params``; raises an :class:`~ift_ros.errors.IftRosError` when refused."""
        ...

    def run_experiment(self, *, experiment_id: int, kind: str, u_aux_m: FloatArray | None = None) -> Trace:
        """Run one experiment on the tuning reference with the applied controller."""
        ...

    def run_ift_triple(self, *, first_experiment_id: int) -> tuple[Trace, Trace, Trace]:
        """IFT experiments I (``u_aux = 0``), II (``u_aux = e_I``) and III, ids ``first..first+2``."""
        ...

    def identify_frf(self, *, experiment_id: int) -> FrequencyResponse:
        """Measure the plant FRF in closed loop with the applied controller."""
        ...


class InProcessRig:
    """The emulator as a rig, in this process."""

    def __init__(self, testbed: SimulatedTestbed, frf: FrfSettings | None = None) -> None:
        self._tb = testbed
        self.frf_settings = frf or FrfSettings()
        self.traces_run = 0

    @property
    def trajectory(self) -> JerkProfile:
        return self._tb.trajectory

    def current_controller(self) -> ControllerParams:
        return self._tb.controller

    def apply_controller(self, params: ControllerParams) -> None:
        self._tb.apply(params)

    def run_experiment(self, *, experiment_id: int, kind: str, u_aux_m: FloatArray | None = None) -> Trace:
        tr = self._tb.run(experiment_id=experiment_id, kind=kind, u_aux_m=u_aux_m)
        self.traces_run += 1
        if not tr.ok:
            raise ExperimentAbortedError(f"experiment {experiment_id} ({kind}) aborted: {tr.message}")
        return tr

    def run_ift_triple(self, *, first_experiment_id: int) -> tuple[Trace, Trace, Trace]:
        return ift_triple(self, first_experiment_id)

    def identify_frf(self, *, experiment_id: int) -> FrequencyResponse:
        plan = plan_frf(self.frf_settings, experiment_id=experiment_id, ts_s=self._tb.stage.ts_s)
        d = plan.excitation()
        tr = self._tb.run(
            experiment_id=experiment_id, kind="frf", u_aux_m=d, duration_s=plan.duration_s, reference=False
        )
        if not tr.ok:
            raise ExperimentAbortedError(f"FRF experiment {experiment_id} aborted: {tr.message}")
        return plan.estimate(d, tr.u_fb_n + tr.u_ff_n, tr.y_m, ts_s=tr.ts_s)


class _RunsExperiments(Protocol):
    def run_experiment(self, *, experiment_id: int, kind: str, u_aux_m: FloatArray | None = None) -> Trace: ...


def ift_triple(rig: _RunsExperiments, first_experiment_id: int) -> tuple[Trace, Trace, Trace]:
    """Paper 1 section 2.3: experiment I, then II with ``u_aux = e_I``, then III (ids in that order)."""
    tr_i = rig.run_experiment(experiment_id=first_experiment_id, kind="ift_I")
    tr_ii = rig.run_experiment(experiment_id=first_experiment_id + 1, kind="ift_II", u_aux_m=tr_i.e_m)
    tr_iii = rig.run_experiment(experiment_id=first_experiment_id + 2, kind="ift_III")
    return tr_i, tr_ii, tr_iii

"""Where experiments come from, as the tuner sees it.

The tuner talks to an :class:`ExperimentExecutor` only: it applies controllers, asks for experiments on the
tuning reference and for an FRF measurement, and gets traces and frequency-response data back. It never sees
the plant. :class:`InProcessExecutor` wraps the emulator in-process; the ROS orchestrator client implements the
same protocol over services, and a bag reader implements it for replay.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from ift_ros.core.controllers import ControllerParams
from ift_ros.core.declare import NYQUIST, check_declared, setting
from ift_ros.core.frf import FrequencyResponse, estimate_plant_frf, identification_excitation
from ift_ros.core.lti import FloatArray
from ift_ros.core.testbed import SimulatedTestbed
from ift_ros.core.trace import Trace
from ift_ros.core.trajectories import JerkProfile
from ift_ros.errors import ExperimentAbortedError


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


@runtime_checkable
class ExperimentExecutor(Protocol):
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


class InProcessExecutor:
    """The emulator as an executor, in this process."""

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
        s = self.frf_settings
        d = identification_excitation(
            experiment_id, duration_s=s.duration_s, rms_m=s.amplitude_m, f_max_hz=s.f_max_hz, ts_s=self._tb.stage.ts_s
        )
        tr = self._tb.run(experiment_id=experiment_id, kind="frf", u_aux_m=d, duration_s=s.duration_s, reference=False)
        if not tr.ok:
            raise ExperimentAbortedError(f"FRF experiment {experiment_id} aborted: {tr.message}")
        return estimate_plant_frf(tr, resolution_hz=s.resolution_hz)


class _RunsExperiments(Protocol):
    def run_experiment(self, *, experiment_id: int, kind: str, u_aux_m: FloatArray | None = None) -> Trace: ...


def ift_triple(executor: _RunsExperiments, first_experiment_id: int) -> tuple[Trace, Trace, Trace]:
    """Paper 1 section 2.3: experiment I, then II with ``u_aux = e_I``, then III (ids in that order)."""
    tr_i = executor.run_experiment(experiment_id=first_experiment_id, kind="ift_I")
    tr_ii = executor.run_experiment(experiment_id=first_experiment_id + 1, kind="ift_II", u_aux_m=tr_i.e_m)
    tr_iii = executor.run_experiment(experiment_id=first_experiment_id + 2, kind="ift_III")
    return tr_i, tr_ii, tr_iii

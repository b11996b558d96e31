"""The emulated testbed: a plant the tuner never sees, its disturbances, a reference, and the controller that
is currently applied. It runs experiments and returns traces, as a real stage would.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ift_ros.core.emulate.simulate import Interlocks, LoopInputs, simulate
from ift_ros.core.emulate.trace import Trace
from ift_ros.core.model.controllers import ControllerParams, ControllerRealisation, realise
from ift_ros.core.model.disturbances import CableForce, DisturbanceModel, ForceRipple
from ift_ros.core.model.lti import FloatArray
from ift_ros.core.model.plants import DiscretePlant
from ift_ros.core.model.trajectories import JerkProfile
from ift_ros.core.tune.feedforward import feedforward_force
from ift_ros.errors import InvalidParameterError


@dataclass(frozen=True)
class StageModel:
    """Everything physical about an emulated stage (what a real testbed hides)."""

    plant: DiscretePlant
    disturbance: DisturbanceModel = field(default_factory=DisturbanceModel)
    ripple: ForceRipple | None = None
    cable: CableForce | None = None
    interlocks: Interlocks = field(default_factory=Interlocks)

    @property
    def ts_s(self) -> float:
        return self.plant.ts_s


class SimulatedTestbed:
    """An in-process stage: runs experiments with the applied controller.

    Parameters
    ----------
    stage : StageModel
    trajectory : JerkProfile
        The reference used by every tuning experiment.
    controller : ControllerParams
        Initially applied controller.
    """

    def __init__(self, stage: StageModel, trajectory: JerkProfile, controller: ControllerParams) -> None:
        if abs(controller.ts_s - stage.ts_s) > 1e-15:
            raise InvalidParameterError("ts_s", controller.ts_s, f"must equal the plant's {stage.ts_s}")
        self.stage = stage
        self.trajectory = trajectory
        self._params = controller
        self._real = realise(controller)
        self.version = 1
        self.experiments_run = 0

    # -- controller ---------------------------------------------------------------------------------------
    @property
    def controller(self) -> ControllerParams:
        return self._params

    @property
    def realisation(self) -> ControllerRealisation:
        return self._real

    def apply(self, params: ControllerParams, realisation: ControllerRealisation | None = None) -> None:
        """Apply a controller (already validated by construction).

        ``realisation`` is the discrete filter to run, as a controller node publishes it (embedded mode runs
        exactly what it receives); ``None`` realises ``params`` here.
        """
        self._real = realise(params) if realisation is None else realisation
        self._params = params
        self.version += 1

    # -- experiments --------------------------------------------------------------------------------------
    def time_grid(self, duration_s: float | None = None, trajectory: JerkProfile | None = None) -> FloatArray:
        """``t_k = k ts_s`` over ``duration_s`` (None or 0: the trajectory's, ``trajectory`` or the testbed's)."""
        own = self.trajectory if trajectory is None else trajectory
        d = own.duration_s if duration_s is None or duration_s <= 0.0 else duration_s
        n = round(d / self.stage.ts_s) + 1
        return np.arange(n, dtype=float) * self.stage.ts_s

    def loop_inputs(
        self,
        *,
        experiment_id: int,
        u_aux_m: FloatArray | None = None,
        duration_s: float | None = None,
        reference: bool = True,
        trajectory: JerkProfile | None = None,
    ) -> LoopInputs:
        """Everything one experiment feeds the loop (arguments as :meth:`run`): the time grid, the reference and
        its feedforward with the applied controller, the auxiliary input, and the disturbance realisation.

        Raises
        ------
        InvalidParameterError
            If ``u_aux_m`` has the wrong length or a non-finite sample.
        """
        profile = self.trajectory if trajectory is None else trajectory
        t = self.time_grid(duration_s, profile)
        n = len(t)
        if u_aux_m is None:
            u_aux = np.zeros(n)
        else:
            u_aux = np.asarray(u_aux_m, dtype=float)
            if u_aux.shape != (n,):
                raise InvalidParameterError("u_aux_m", f"shape {u_aux.shape}", f"must have {n} samples")
            if not np.all(np.isfinite(u_aux)):
                raise InvalidParameterError("u_aux_m", "non-finite", "every sample must be finite")
        if reference:
            r = profile.sample(t).pos_m
            u_ff = feedforward_force(self._params, profile, t)
        else:
            r = np.zeros(n)
            u_ff = np.zeros(n)
        v, noise = self.stage.disturbance.realise(n, experiment_id, self.stage.ts_s)
        return LoopInputs(t, r, u_aux, u_ff, v, noise)

    def run(
        self,
        *,
        experiment_id: int,
        kind: str = "nominal",
        u_aux_m: FloatArray | None = None,
        duration_s: float | None = None,
        reference: bool = True,
        trajectory: JerkProfile | None = None,
    ) -> Trace:
        """Run one experiment on the tuning reference (or at standstill with ``reference=False``).

        Parameters
        ----------
        experiment_id : int
            Selects the disturbance realisation; reusing an id reproduces the experiment exactly.
        u_aux_m : ndarray, shape (N,), optional
            Auxiliary input added at the error summation (experiment II uses ``e_I``).
        trajectory : JerkProfile, optional
            The reference of this experiment (an experiment request's); None: the testbed's.
        """
        inputs = self.loop_inputs(
            experiment_id=experiment_id,
            u_aux_m=u_aux_m,
            duration_s=duration_s,
            reference=reference,
            trajectory=trajectory,
        )
        self.experiments_run += 1
        tr = simulate(
            self.stage.plant,
            self._real,
            inputs,
            ripple=self.stage.ripple,
            cable=self.stage.cable,
            interlocks=self.stage.interlocks,
            experiment_id=experiment_id,
            kind=kind,
        )
        return replace(tr, controller_version=self.version)

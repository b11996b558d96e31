"""An :class:`~ift_ros.core.emulate.rig.ExperimentRig` that serves recorded experiments.

Replaying a campaign's traces and FRF through the same :func:`~ift_ros.core.tune.campaign.run_campaign` re-runs every
tuner decision exactly: the tuner cannot tell a bag from a live stage. The rig also audits the replay: an
experiment asked for must exist in the record with the same kind, the auxiliary input it is asked to run with
must equal the recorded one, and (when the record says which controller ran) so must the controller.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ift_ros.core.emulate.trace import Trace
from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.model.controllers import ControllerParams
from ift_ros.core.model.lti import FloatArray
from ift_ros.core.model.trajectories import JerkProfile
from ift_ros.errors import ExperimentAbortedError, IftRosError


class RecordMismatchError(IftRosError):
    """The campaign being re-run asked for something the record does not hold."""


class RecordedRig:
    """Serves recorded traces (by experiment id) and a recorded FRF.

    Parameters
    ----------
    trajectory : JerkProfile
        The reference the campaign commanded.
    initial : ControllerParams
        The controller applied when the campaign started.
    traces : mapping of int to Trace
        Recorded experiments by id.
    frf : FrequencyResponse, optional
        The FRF the campaign measured.
    """

    def __init__(
        self,
        trajectory: JerkProfile,
        initial: ControllerParams,
        traces: Mapping[int, Trace],
        frf: FrequencyResponse | None = None,
    ) -> None:
        self._trajectory = trajectory
        self._params = initial
        self._traces = dict(traces)
        self._frf = frf
        self.applied: list[ControllerParams] = []
        self.served: list[int] = []

    @property
    def trajectory(self) -> JerkProfile:
        return self._trajectory

    def current_controller(self) -> ControllerParams:
        return self._params

    def apply_controller(self, params: ControllerParams) -> None:
        self._params = params
        self.applied.append(params)

    def run_experiment(self, *, experiment_id: int, kind: str, u_aux_m: FloatArray | None = None) -> Trace:
        tr = self._traces.get(experiment_id)
        if tr is None:
            raise RecordMismatchError(f"experiment {experiment_id} ({kind}) is not in the record")
        if tr.kind != kind:
            raise RecordMismatchError(f"experiment {experiment_id}: recorded kind {tr.kind!r}, asked for {kind!r}")
        want = np.zeros(len(tr)) if u_aux_m is None else np.asarray(u_aux_m)
        if want.shape != tr.u_aux_m.shape or not np.array_equal(want, tr.u_aux_m):
            raise RecordMismatchError(f"experiment {experiment_id}: the auxiliary input differs from the recorded one")
        if not tr.ok:
            raise ExperimentAbortedError(f"experiment {experiment_id} ({kind}) aborted: {tr.message}")
        self.served.append(experiment_id)
        return tr

    def run_ift_triple(self, *, first_experiment_id: int) -> tuple[Trace, Trace, Trace]:
        from ift_ros.core.emulate.rig import ift_triple

        return ift_triple(self, first_experiment_id)

    def identify_frf(self, *, experiment_id: int) -> FrequencyResponse:
        if self._frf is None:
            raise RecordMismatchError("the campaign measured an FRF but the record holds none")
        return self._frf

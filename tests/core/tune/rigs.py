"""Test rigs for the tuners' campaign tests: the emulator with one experiment damaged."""

from __future__ import annotations

from collections.abc import Callable

from ift_ros.core.emulate.rig import InProcessRig
from ift_ros.core.emulate.testbed import SimulatedTestbed
from ift_ros.core.emulate.trace import Trace
from ift_ros.core.model.controllers import ControllerParams
from ift_ros.core.model.lti import FloatArray


class DamagesOneTrace(InProcessRig):
    """The emulator, except that experiment ``bad_id`` comes back damaged by ``damage``; keeps every controller
    applied, in order."""

    def __init__(self, testbed: SimulatedTestbed, bad_id: int, damage: Callable[[Trace], Trace]) -> None:
        super().__init__(testbed)
        self.bad_id = bad_id
        self.damage = damage
        self.applied: list[ControllerParams] = []

    def apply_controller(self, params: ControllerParams) -> None:
        self.applied.append(params)
        super().apply_controller(params)

    def run_experiment(self, *, experiment_id: int, kind: str, u_aux_m: FloatArray | None = None) -> Trace:
        tr = super().run_experiment(experiment_id=experiment_id, kind=kind, u_aux_m=u_aux_m)
        return self.damage(tr) if experiment_id == self.bad_id else tr

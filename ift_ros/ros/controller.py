# mypy: disallow-untyped-calls=False
"""The ``/controller`` node: every controller parameter is a ROS parameter; it publishes what is in force.

* Parameters (see :mod:`ift_ros.ros.params`): declared with descriptors (units, ranges), validated on set by
  the core (:class:`~ift_ros.core.controllers.ControllerParams` validates itself). A refused set changes
  nothing and says why; ``set_parameters_atomically`` applies several parameters together or not at all.
* After every accepted set it realises the controller and publishes, latched, ``/controller/params`` and
  ``/controller/realisation`` with a ``version`` that grows by one per update.
* Lockstep mode: answers each ``/stage/loop_sample`` (the error) with ``/controller/control`` (the feedback
  force), running the published realisation sample by sample (:class:`~ift_ros.core.simulate.SosState`).
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from typing import Any

from ift_ros_msgs.msg import ControllerParams as ControllerParamsMsg
from ift_ros_msgs.msg import ControllerRealisation as ControllerRealisationMsg
from ift_ros_msgs.msg import ControlSample, LoopSample
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from ift_ros.core.controllers import ControllerParams, ControllerRealisation, realise
from ift_ros.core.simulate import SosState
from ift_ros.errors import IftRosError
from ift_ros.ros import convert, params
from ift_ros.ros.common import LATCHED, LOCKSTEP, now_stamp, run_nodes
from ift_ros.ros.tuner_view import controller_view

_ARRAY_TYPE = {params.DOUBLE_ARRAY: Parameter.Type.DOUBLE_ARRAY}


class ControllerNode(Node):
    """The stage controller as a node.

    Parameters
    ----------
    node_name : str
        Default ``controller``.
    **kwargs
        Passed to :class:`rclpy.node.Node` (``context``, ``parameter_overrides``, ...).
    """

    def __init__(self, node_name: str = "controller", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        scenario = self.declare_parameter(
            "scenario",
            "wafer_stage",
            ParameterDescriptor(description="scenario file or shipped name (initial controller, ts_s)", read_only=True),
        ).value
        initial = controller_view(scenario)
        self._ts_s = initial.ts_s
        for spec in params.SPECS:
            value = params.values_of(initial)[spec.name]
            desc = params.descriptor(spec, ts_s=self._ts_s)
            if isinstance(value, list) and not value:  # an empty list would be declared as a byte array
                self.declare_parameter(spec.name, Parameter.Type.DOUBLE_ARRAY, desc)
                try:
                    self.get_parameter(spec.name)
                except Exception:  # not overridden: uninitialised
                    self.set_parameters([Parameter(spec.name, Parameter.Type.DOUBLE_ARRAY, [])])
            else:
                self.declare_parameter(spec.name, value, desc)
        self._lock = threading.Lock()
        self._checked: tuple[ControllerParams, ControllerRealisation] | None = None
        self._params = params.params_from_values(self._values(), ts_s=self._ts_s)  # overrides validated here
        self._realisation = realise(self._params)
        self._version = 1
        self._params_pub = self.create_publisher(ControllerParamsMsg, "~/params", LATCHED)
        self._real_pub = self.create_publisher(ControllerRealisationMsg, "~/realisation", LATCHED)
        self.add_on_set_parameters_callback(self._on_set)
        self.add_post_set_parameters_callback(self._on_applied)
        self._publish()

        # lockstep: one filter state per experiment, restarted at sample 0
        self._loop_state: SosState | None = None
        self._loop_key: tuple[int, int] = (-1, -1)
        self._loop_last = 0.0
        self._control_pub = self.create_publisher(ControlSample, "~/control", LOCKSTEP)
        self.create_subscription(
            LoopSample,
            "stage/loop_sample",
            self._on_loop_sample,
            LOCKSTEP,
        )
        self.get_logger().info(f"scenario {scenario}: controller version 1 ({self._summary(self._params)})")

    # -- parameters -----------------------------------------------------------------------------------------
    @property
    def controller(self) -> ControllerParams:
        """The parameters in force."""
        return self._params

    @property
    def version(self) -> int:
        """Version of the realisation in force (1 at start, +1 per accepted set)."""
        return self._version

    def _values(self, changes: Sequence[Parameter] = ()) -> dict[str, Any]:
        values = {name: self.get_parameter(name).value for name in params.NAMES}
        for p in changes:
            if p.name in values:
                values[p.name] = p.value
        return values

    def _candidate(self, changes: Sequence[Parameter]) -> tuple[ControllerParams, ControllerRealisation]:
        cand = params.params_from_values(self._values(changes), ts_s=self._ts_s)
        if self._checked is not None and self._checked[0] == cand:  # realised by the on-set check just before
            return self._checked
        self._checked = (cand, realise(cand))
        return self._checked

    def _on_set(self, changes: list[Parameter]) -> SetParametersResult:
        """Refuse the whole set unless current values plus all changes make a valid controller."""
        if not any(p.name in params.NAMES for p in changes):
            return SetParametersResult(successful=True)
        try:
            self._candidate(changes)
        except IftRosError as exc:
            self.get_logger().warning(f"refused {[p.name for p in changes]}: {exc}")
            return SetParametersResult(successful=False, reason=str(exc))
        except (TypeError, ValueError) as exc:  # anything the core did not name
            return SetParametersResult(successful=False, reason=f"invalid controller: {exc}")
        return SetParametersResult(successful=True)

    def _on_applied(self, changes: list[Parameter]) -> None:
        if not any(p.name in params.NAMES for p in changes):
            return
        cand, real = self._candidate(())
        with self._lock:
            self._params, self._realisation = cand, real
            self._version += 1
        self._publish()
        self.get_logger().info(f"controller version {self._version} ({self._summary(cand)})")

    def _publish(self) -> None:
        with self._lock:
            real, version = self._realisation, self._version
        self._params_pub.publish(convert.params_to_msg(real.params))
        self._real_pub.publish(convert.realisation_to_msg(real, version=version, stamp=now_stamp(self)))

    @staticmethod
    def _summary(p: ControllerParams) -> str:
        return (
            f"kp={p.kp:.6g} N/m, fd={p.fd_hz:.6g} Hz, fi={p.fi_hz:.6g} Hz, ff_acc={p.ff_acc:.6g}, ff_vel={p.ff_vel:.6g}"
        )

    # -- lockstep -------------------------------------------------------------------------------------------
    def _on_loop_sample(self, m: LoopSample) -> None:
        key = (int(m.experiment_id), int(m.index))
        if key == self._loop_key:  # the stage resent a sample whose answer it missed: same answer, no step
            u = self._loop_last
        elif m.index == 0:
            with self._lock:
                self._loop_state = SosState(self._realisation.sos)
            u = self._loop_state.step(float(m.e_m))
        elif self._loop_state is not None and key == (self._loop_key[0], self._loop_key[1] + 1):
            u = self._loop_state.step(float(m.e_m))
        else:
            self.get_logger().warning(f"lockstep: sample {key} out of order after {self._loop_key}; ignored")
            return
        self._loop_key, self._loop_last = key, u
        self._control_pub.publish(ControlSample(experiment_id=m.experiment_id, index=m.index, u_fb_n=u))


def main(args: Sequence[str] | None = None) -> int:
    """Run the ``/controller`` node until Ctrl-C or SIGTERM."""
    return run_nodes([ControllerNode], args)


if __name__ == "__main__":
    raise SystemExit(main())

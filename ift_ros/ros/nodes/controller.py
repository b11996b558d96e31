"""The ``/controller`` node: every controller parameter is a ROS parameter; it publishes what is in force.

* Parameters (see :mod:`ift_ros.ros.params`): declared with descriptors (units, ranges), validated on set by
  the core (:class:`~ift_ros.core.model.controllers.ControllerParams` validates itself: every filter stays realisable,
  frequencies in (0, Nyquist), dampings > 0, poles and notch zeros strictly inside the unit circle). A refused set
  changes nothing and says why; ``set_parameters_atomically`` applies several parameters together or not at all.
  Eq. (30)'s notch-gain reading is the scenario's (``controller.notch_gain``), fixed like the sample time; the
  realisation message names it in ``discretisation``.
* After every accepted set it realises the controller and publishes, latched, ``/controller/params`` and
  ``/controller/realisation`` with a ``version`` that grows by one per update.
* Lockstep mode: answers each ``/stage/loop_sample`` (the error) with ``/controller/control`` (the feedback
  force), running the published realisation sample by sample (:class:`~ift_ros.core.emulate.simulate.SosState`).
* Safety gate: the node keeps the last good FRF from the latched ``/orchestrator/frf`` (a malformed one is ignored
  with a warning). While ``safety.enforce`` is on (default) and an FRF is known, a set that changes the feedback
  loop (``kp``, ``fd_hz``, ``fi_hz``, ``lp_*``, ``notch_*``) is judged by
  :func:`~ift_ros.core.tune.safety.check_controller` on it: Nyquist stability always, and ``g <= safety.epsilon_db``
  for the bound ``safety.sb_db`` when ``safety.check_bound`` is on (default). A set that fails is refused, with
  the verdict, the modulus margin and ``g`` in the reason; the controller keeps what it had. The tuner's own sets
  pass the same gate. Plain (unconstrained) IFT needs ``safety.check_bound`` off, set on purpose; stability is
  checked regardless while ``safety.enforce`` is on.
* Campaign lock: while a tuning campaign runs, ``campaign.id`` names it (the tuner sets it at the start and clears it
  at the end), and every controller parameter belongs to it: the campaign's data are valid only for the controller
  it applies. A set of one of them is then refused, naming the campaign and how to cancel it, unless the same set
  names the campaign (the tuner's own sets do). The ``safety.*`` parameters stay settable (tightening the gate is
  always allowed; the tuner names such changes in its answer). The claim names the tuner's process instance
  (``campaign.owner``); the lock is dropped once that instance stops beating, or if it has not beaten within
  :data:`~ift_ros.ros.nodes.controller_lock.CLAIM_HEARD_WITHIN_S` (a claim from a tuner that died);
  ``ros2 param set /controller campaign.id ''`` drops it by hand (:mod:`~ift_ros.ros.nodes.controller_lock`).
* Durable state: with ``state_file`` (the launcher gives one next to the bags), every accepted set and its version
  are written there (:mod:`~ift_ros.ros.nodes.controller_state`); a controller started with ``resume`` (the
  launcher's restart) comes back with that set and version, never the scenario's start, so the stage, which keeps
  the realisation it had meanwhile, gets the same one again.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ift_ros_msgs.msg import ControllerParams as ControllerParamsMsg
from ift_ros_msgs.msg import ControllerRealisation as ControllerRealisationMsg
from ift_ros_msgs.msg import ControlSample, Frf, LoopSample
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from ift_ros.core.declare import flat_values
from ift_ros.core.emulate.simulate import SosState
from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.model.controllers import ControllerParams, ControllerRealisation, realise
from ift_ros.core.tune.ift import SensitivityBound
from ift_ros.core.tune.safety import GateSettings, SafetyVerdict, campaign_within_gate, judge
from ift_ros.errors import IftRosError
from ift_ros.ros import convert, params
from ift_ros.ros.errors import ControllerStateError, GraphError
from ift_ros.ros.nodes import controller_lock, controller_state
from ift_ros.ros.nodes.controller_lock import CampaignLock
from ift_ros.ros.nodes.controller_loop import LoopAnswers
from ift_ros.ros.nodes.controller_words import gate_refusal, summary
from ift_ros.ros.nodes.health import controller_health
from ift_ros.ros.nodes.options import ControllerOptions
from ift_ros.ros.nodes.tuner_view import controller_view
from ift_ros.ros.runtime import (
    ALIVE_PERIOD_S,
    LATCHED,
    LOCKSTEP,
    Diagnostics,
    FastLog,
    Peer,
    ServoThread,
    announce_alive,
    declare_typed,
    now_stamp,
    run_nodes,
)
from ift_ros.ros.runtime.options import declare_options

SAFETY_ENFORCE, SAFETY_CHECK_BOUND = params.SAFETY_ENFORCE, params.SAFETY_CHECK_BOUND
SAFETY_SB_DB, SAFETY_EPSILON_DB, SAFETY_NAMES = params.SAFETY_SB_DB, params.SAFETY_EPSILON_DB, params.SAFETY_NAMES
CAMPAIGN_ID, CAMPAIGN_OWNER = params.CAMPAIGN_ID, params.CAMPAIGN_OWNER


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
        self._options = declare_options(self, ControllerOptions).current  # read-only: fixed while it runs
        scenario = self._options.scenario
        initial, gate = controller_view(scenario)
        self._ts_s = initial.ts_s
        self._notch_gain = initial.notch_gain  # eq. (30)'s reading: structure, like ts_s, not a ROS parameter
        start = {
            **params.values_of(initial),
            **{f"{params.SAFETY_PREFIX}{k}": v for k, v in flat_values(gate).items()},
            **params.campaign_bound_values(None, 0.0),
        }
        for spec in (*params.SPECS, *params.SAFETY_SPECS, *params.CAMPAIGN_SPECS):
            self._declare(spec, start[spec.name])
        self.declare_parameter(
            CAMPAIGN_ID,
            "",
            ParameterDescriptor(
                description="the tuning campaign that owns the controller parameters while it runs (set by /tuner "
                "with the campaign.* bound it promised; '' = none): a set of one of them is accepted only in a set "
                "naming the same campaign.id"
            ),
        )
        self.declare_parameter(
            CAMPAIGN_OWNER,
            "",
            ParameterDescriptor(
                description="the tuner process instance that claimed campaign.id (set with it; '' = the first heard)"
            ),
        )
        self._scenario = str(scenario)
        restored = self._restore()
        self._campaign_lock = CampaignLock()
        self._frf: FrequencyResponse | None = None
        self.refusals = 0
        """Feedback sets the gate refused (for tests and the log)."""
        self.frf_ignored = 0
        """Malformed FRF messages ignored."""
        self._lock = threading.Lock()
        self._log = FastLog(self)
        self._checked: tuple[dict[str, Any], ControllerParams, ControllerRealisation] | None = None
        """The values last built into a candidate, the candidate and its realisation: the on-set check builds it,
        and the post-set callback that follows takes it from here instead of building (and validating) it again."""
        self._params = self._from_values(self._values())  # overrides validated here
        self._realisation = realise(self._params)
        self._version = restored or 1
        self._save()
        self._params_pub = self.create_publisher(ControllerParamsMsg, "~/params", LATCHED)
        self._real_pub = self.create_publisher(ControllerRealisationMsg, "~/realisation", LATCHED)
        self.add_on_set_parameters_callback(self._on_set)
        self.add_post_set_parameters_callback(self._on_applied)
        self._publish()

        # lockstep: one filter state per experiment, restarted at sample 0
        self._loop = LoopAnswers(self._loop_start)
        self._control_pub = self.create_publisher(ControlSample, "~/control", LOCKSTEP)
        # answered by a thread of its own: a sample never waits behind parameter services or the gate
        self._servo = ServoThread(self)
        self._servo.node.create_subscription(LoopSample, "stage/loop_sample", self._on_loop_sample, LOCKSTEP)
        self._servo.start()
        self.create_subscription(Frf, "orchestrator/frf", self._on_frf, LATCHED)
        self._tuner = Peer(self, "tuner")
        self.create_timer(ALIVE_PERIOD_S, self._watch_lock)
        self._alive = announce_alive(self)
        self.diagnostics = Diagnostics(self, lambda: controller_health(self))
        came = f"restored from {self._options.state_file}: " if restored else ""
        self.get_logger().info(
            f"scenario {scenario}: {came}controller version {self._version} ({summary(self._params)})"
        )

    # -- durable state --------------------------------------------------------------------------------------
    def _restore(self) -> int:
        """With ``resume``, take the set kept in ``state_file`` as the parameters' values; returns its version (0:
        nothing restored).

        Raises
        ------
        ControllerStateError
            ``resume`` without a readable state of this scenario: the node does not start from the scenario's set.
        """
        path = self._options.state_file
        if not self._options.resume:
            return 0
        if not path:
            raise ControllerStateError("resume: true needs a state_file")
        saved = controller_state.load(Path(path), scenario=self._scenario)
        values = []
        for name, v in saved.values.items():
            if isinstance(v, list) and not v:  # an empty list would be taken for a byte array
                values.append(Parameter(name, Parameter.Type.DOUBLE_ARRAY, []))
            else:
                values.append(Parameter(name, value=[float(x) for x in v] if isinstance(v, list) else v))
        self.set_parameters(values)  # no callbacks yet; the core validates them below (_from_values)
        return saved.version

    def _save(self) -> None:
        """Keep the set in force and its version in ``state_file`` (a failure is logged: the node goes on)."""
        path = self._options.state_file
        if not path:
            return
        with self._lock:
            version, values = self._version, params.values_of(self._params)
        try:
            controller_state.save(Path(path), controller_state.SavedController(version, values, self._scenario))
        except OSError as exc:
            self.get_logger().error(f"controller version {version} not kept in {path}: {exc}")

    # -- parameters -----------------------------------------------------------------------------------------
    def _declare(self, spec: params.ParamSpec, value: Any) -> None:
        declare_typed(self, spec.name, value, params.descriptor(spec, ts_s=self._ts_s))

    @property
    def controller(self) -> ControllerParams:
        """The parameters in force."""
        return self._params

    @property
    def version(self) -> int:
        """Version of the realisation in force (1 at start, +1 per accepted set)."""
        return self._version

    def _values(self, changes: Sequence[Parameter] = ()) -> dict[str, Any]:
        return self._current(params.NAMES, changes)

    def _from_values(self, values: dict[str, Any]) -> ControllerParams:
        return params.params_from_values(values, ts_s=self._ts_s, notch_gain=self._notch_gain)

    def _candidate(self, changes: Sequence[Parameter]) -> tuple[ControllerParams, ControllerRealisation]:
        values = self._values(changes)
        if self._checked is not None and self._checked[0] == values:  # built by the on-set check just before
            return self._checked[1], self._checked[2]
        cand = self._from_values(values)
        self._checked = (values, cand, realise(cand))
        return cand, self._checked[2]

    @property
    def frf(self) -> FrequencyResponse | None:
        """The FRF the safety gate judges on (None until one was received)."""
        return self._frf

    def _on_frf(self, m: Frf) -> None:
        try:
            frf = convert.frf_from_msg(m)
            if not frf.quantity.startswith("plant"):
                raise GraphError(f"quantity {frf.quantity!r} is not a plant response")
        except (IftRosError, ValueError, TypeError) as exc:
            kept = f"keeping FRF {self._frf.experiment_id}" if self._frf is not None else "no FRF yet"
            self.frf_ignored += 1
            self.get_logger().warning(f"ignored FRF message {m.experiment_id}: {exc}; {kept}")
            return
        self._frf = frf
        self.get_logger().info(
            f"safety gate: FRF {frf.experiment_id} ({frf.f_hz.size} points, {frf.f_hz[0]:g}..{frf.f_hz[-1]:g} Hz)"
        )

    def _current(self, names: Sequence[str], changes: Sequence[Parameter] = ()) -> dict[str, Any]:
        """The values of ``names``, with those in ``changes`` applied."""
        values = {name: self.get_parameter(name).value for name in names}
        values.update({p.name: p.value for p in changes if p.name in values})
        return values

    def gate_settings(self, changes: Sequence[Parameter] = ()) -> GateSettings:
        """The gate's own settings (``safety.*``), with those in ``changes`` applied.

        Raises
        ------
        InvalidParameterError
            Naming the ``safety.*`` parameter.
        """
        return params.gate_from_values(self._current(SAFETY_NAMES, changes))

    def campaign_bound(self, changes: Sequence[Parameter] = ()) -> tuple[SensitivityBound, float] | None:
        """The bound and epsilon the campaign that owns the controller promised (``campaign.*``); None when no
        campaign owns it or it promised none.

        Raises
        ------
        InvalidParameterError
            Naming the ``campaign.*`` parameter.
        """
        if not self._current((CAMPAIGN_ID,), changes)[CAMPAIGN_ID]:
            return None
        values = self._current(params.CAMPAIGN_BOUND_NAMES, changes)
        if math.isnan(values[params.CAMPAIGN_SB_DB]) and not len(values[params.CAMPAIGN_SB_CURVE_F_HZ]):
            return None  # a campaign that promised no bound (feedforward, ripple): the gate's own holds
        return params.campaign_bound_from_values(values)

    def gate(self, cand: ControllerParams, changes: Sequence[Parameter] = ()) -> SafetyVerdict | None:
        """The safety gate's verdict on ``cand`` (with the gate and campaign settings in ``changes`` applied): on
        the bound of the campaign that owns the controller and on the gate's own, both; None when the gate does
        not act (off, no FRF, or the feedback loop unchanged)."""
        gate, frf = self.gate_settings(changes), self._frf
        campaign = self.campaign_bound(changes)
        if campaign is not None:
            verdict = judge(self._params, cand, frf, gate, campaign_bound=campaign[0], campaign_epsilon_db=campaign[1])
            if verdict is not None and not verdict.safe:
                return verdict
        return judge(self._params, cand, frf, gate)

    def _watch_lock(self) -> None:
        """Drop ``campaign.id`` when the tuner instance that took it has died (its campaign cannot end it)."""
        if self._campaign_lock.gone(str(self.get_parameter(CAMPAIGN_ID).value), self._tuner):
            campaign = self.get_parameter(CAMPAIGN_ID).value
            self.get_logger().warning(f"/tuner, which ran campaign {campaign}, is gone: {CAMPAIGN_ID} dropped")
            self.set_parameters([Parameter(CAMPAIGN_ID, value="")])

    def _on_set(self, changes: list[Parameter]) -> SetParametersResult:
        """Refuse the whole set unless current values plus all changes make a valid controller that, if it changes
        the feedback loop, the safety gate accepts, and no other campaign owns the controller."""
        locked = controller_lock.refusal(str(self.get_parameter(CAMPAIGN_ID).value), changes, self._version)
        if locked:
            self.get_logger().warning(f"refused: {locked}")
            return SetParametersResult(successful=False, reason=locked)
        if any(p.name in params.CAMPAIGN_BOUND_NAMES for p in changes) and not any(
            p.name == CAMPAIGN_ID for p in changes
        ):
            reason = f"{', '.join(params.CAMPAIGN_BOUND_NAMES)} are set by /tuner with {CAMPAIGN_ID}, in one call"
            return SetParametersResult(successful=False, reason=reason)
        try:
            gate = self.gate_settings(changes)
            campaign = self.campaign_bound(changes)
            if campaign is not None and any(p.name == CAMPAIGN_ID for p in changes):  # a claim
                campaign_within_gate(campaign[0], campaign[1], gate, what=params.CAMPAIGN_SB_DB)
        except IftRosError as exc:
            self.get_logger().warning(f"refused {[p.name for p in changes]}: {exc}")
            return SetParametersResult(successful=False, reason=str(exc))
        for p in changes:
            if p.name in (SAFETY_ENFORCE, SAFETY_CHECK_BOUND) and p.value is False:
                self.get_logger().warning(f"{p.name} turned OFF: feedback changes are judged less strictly")
        if not any(p.name in params.NAMES for p in changes):
            return SetParametersResult(successful=True)
        try:
            cand, _ = self._candidate(changes)
            verdict = self.gate(cand, changes)
        except IftRosError as exc:
            self.get_logger().warning(f"refused {[p.name for p in changes]}: {exc}")
            return SetParametersResult(successful=False, reason=str(exc))
        except (TypeError, ValueError) as exc:  # anything the core did not name
            return SetParametersResult(successful=False, reason=f"invalid controller: {exc}")
        if verdict is not None and not verdict.safe:
            assert self._frf is not None
            reason = gate_refusal(verdict, frf_experiment_id=self._frf.experiment_id, version=self._version)
            self.refusals += 1
            self.get_logger().warning(f"refused {[p.name for p in changes]}: {reason}")
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _on_applied(self, changes: list[Parameter]) -> None:
        for campaign in self._campaign_lock.applied(changes, self._tuner):
            if campaign:
                self._alive.busy(f"campaign:{campaign}")
            else:
                self._alive.idle()
        if not any(p.name in params.NAMES for p in changes):
            return
        cand, real = self._candidate(())
        with self._lock:
            self._params, self._realisation = cand, real
            self._version += 1
        self._save()  # before the realisation goes out: a restart after it comes back with this set
        self._publish()
        self._log.info(f"controller version {self._version} ({summary(cand)})")

    def _publish(self) -> None:
        with self._lock:
            real, version = self._realisation, self._version
        self._params_pub.publish(convert.params_to_msg(real.params))
        self._real_pub.publish(convert.realisation_to_msg(real, version=version, stamp=now_stamp(self)))

    def destroy_node(self) -> None:
        self._servo.destroy()
        super().destroy_node()

    # -- lockstep -------------------------------------------------------------------------------------------
    def _loop_start(self) -> SosState:
        with self._lock:
            return SosState(self._realisation.sos)

    def _on_loop_sample(self, m: LoopSample) -> None:
        last = self._loop.key
        u = self._loop.answer(int(m.experiment_id), int(m.index), float(m.e_m))
        if u is None:
            key = (int(m.experiment_id), int(m.index))
            self._log.warning(f"lockstep: sample {key} out of order after {last}; ignored")
            return
        self._control_pub.publish(ControlSample(experiment_id=m.experiment_id, index=m.index, u_fb_n=u))


def main(args: Sequence[str] | None = None) -> int:
    """Run the ``/controller`` node until Ctrl-C or SIGTERM."""
    return run_nodes([ControllerNode], args)


if __name__ == "__main__":
    raise SystemExit(main())

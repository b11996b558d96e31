"""The ``/stage`` node: the emulated testbed (the only node that has the plant).

* ``/stage/run_experiment`` (``RunExperiment``): runs one experiment at 10 kHz with the controller realisation
  the ``/controller`` node published (re-loaded whenever a newer version comes; a request may name the version it
  needs and the stage waits for it), returns the trace and publishes it on ``/stage/trace``. A restarted
  controller publishes the version it had (its durable state): the stage keeps the one loaded meanwhile, and
  ignores an older one.
* ``/stage/run_experiments`` (``RunExperiments``): a batch of experiments run back to back, in order, answered
  together (an IFT iteration's three: no round trip between them); an item's ``u_aux_from`` takes the error of an
  earlier one as its ``u_aux`` (experiment II's ``e_I``). It stops at the first experiment refused or aborted.
* ``/stage/telemetry`` (``TelemetryBatch``): the loop's samples in batches of ``telemetry_batch``, for viewing.
* ``/stage/reset`` (``ResetStage``): a fresh testbed with the controller in force; leaves the safe state.

Interlocks, like a real stage's: ``|e|`` above the following-error limit, ``|F|`` above the actuator limit, or a
non-finite value in the loop (and, in lockstep mode, a controller that stops answering) aborts the experiment.
The trace ends with the offending sample (before it when non-finite: nothing non-finite is ever published), the
response is ``success: false`` with the reason, and the stage goes to its **safe state**: it refuses every
experiment, saying why, until ``/stage/reset`` is called.

Lifecycle (a managed node, ``rclpy.lifecycle``; ``ros2 lifecycle get/set /stage``): experiments run only while it
is **active**; unconfigured and inactive, every one is refused, saying so. ``configure`` builds a fresh testbed (the
controller in force kept), ``activate`` allows experiments, ``deactivate`` stops one in flight at its next telemetry
batch (the trace ends there, ``status: aborted``, the answer says the stage was deactivated; no trip, no reset
needed; in lockstep mode the answer carries no trace). ``autostart`` (read-only, default true) configures and
activates at construction (a graph in one process); the launcher starts the stage with ``autostart:=false`` and
brings it up through ``~/change_state``, as a lifecycle manager does. The contract a stage follows is
``docs/stage-contract.md``.

Each request's ``trajectory`` is the reference the experiment follows (built by the core's
:class:`~ift_ros.core.model.reference.ReferenceSpec`); a request without one runs the scenario's.

Parameters (declared by :class:`~ift_ros.ros.nodes.options.StageOptions`, the interlocks' by the scenario's
:class:`~ift_ros.core.emulate.simulate.Interlocks`): ``contract_version`` (read-only: the stage contract it speaks),
``scenario`` (read-only), ``autostart`` (read-only), ``loop_mode`` (``embedded``: the loop runs here, compiled, like a
real-time servo target; ``lockstep``: every sample's feedback comes from the controller node over DDS),
``real_time_factor`` (0: as fast as possible; 1: the 10 kHz loop paced to the wall clock; the achieved
factor is in the response and the log), ``telemetry_batch``, ``controller_timeout_s``, ``lockstep_timeout_s``,
``max_duration_s`` (longest experiment a request may ask for), ``interlocks.following_error_limit_m`` and
``interlocks.force_limit_n`` (default: the scenario's machine limits; they can be tightened, never raised).

The node is the ROS side only: the stage's state and its experiments are
:class:`~ift_ros.ros.nodes.stage_runner.StageRunner`'s (the run loop,
:class:`~ift_ros.core.emulate.stage_loop.StageLoop`), the requests' answers
:class:`~ift_ros.ros.nodes.stage_experiments.ExperimentRunner`'s, the lockstep exchange :mod:`.lockstep`'s.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from ift_ros_msgs.msg import ControllerRealisation as ControllerRealisationMsg
from ift_ros_msgs.msg import ControlSample, LoopSample, TelemetryBatch
from ift_ros_msgs.msg import Trace as TraceMsg
from ift_ros_msgs.srv import ResetStage, RunExperiment, RunExperiments
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter

from ift_ros.core.declare import declaration, declared
from ift_ros.core.emulate.simulate import Interlocks
from ift_ros.core.emulate.stage_loop import OnSample
from ift_ros.core.emulate.testbed import SimulatedTestbed
from ift_ros.core.emulate.trace import TRACE_SIGNALS, Trace
from ift_ros.core.scenario import load_scenario
from ift_ros.errors import IftRosError
from ift_ros.ros import convert
from ift_ros.ros.nodes import lockstep
from ift_ros.ros.nodes.health import stage_health
from ift_ros.ros.nodes.options import StageOptions
from ift_ros.ros.nodes.stage_experiments import ExperimentRunner
from ift_ros.ros.nodes.stage_runner import StageRunner
from ift_ros.ros.runtime import (
    LATCHED,
    LOCKSTEP,
    TELEMETRY,
    TRACES,
    Caller,
    CallMemo,
    Diagnostics,
    FastLog,
    Health,
    announce_alive,
    now_stamp,
    run_nodes,
    threaded,
)
from ift_ros.ros.runtime.options import declare_options

INTERLOCK_PARAMS = {f"interlocks.{d.name}": d.name for d in declared(Interlocks)}
"""Stage parameter -> :class:`~ift_ros.core.emulate.simulate.Interlocks` field."""


def _interlock_parameter(machine: Interlocks, attr: str) -> tuple[float, ParameterDescriptor]:
    """The default (the machine's limit) and the descriptor of the ``interlocks.<attr>`` parameter."""
    limit = getattr(machine, attr)
    text = f"{declaration(Interlocks, attr).text()}; 0 < value <= the scenario's {limit:g} (tighten only)"
    return float(limit), ParameterDescriptor(description=text)


class StageNode(LifecycleNode):
    """The emulated stage as a managed node (see the module docstring): the ROS side of :attr:`runner` (the
    stage's state and its experiments) and :attr:`experiments` (the requests' answers)."""

    def __init__(self, node_name: str = "stage", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self._options = declare_options(self, StageOptions)
        start = self._options.current
        scenario = load_scenario(start.scenario)
        for name, attr in INTERLOCK_PARAMS.items():
            self.declare_parameter(name, *_interlock_parameter(scenario.stage.interlocks, attr))
        # one reentrant group: a running experiment (an async service task) must not hold back the
        # subscription it waits for (the realisation)
        group = ReentrantCallbackGroup()
        self._trace_pub = self.create_publisher(TraceMsg, "~/trace", TRACES)
        self._telemetry_pub = self.create_publisher(TelemetryBatch, "~/telemetry", TELEMETRY)
        self._loop_pub = self.create_publisher(LoopSample, "~/loop_sample", LOCKSTEP)
        # lockstep: the experiment's thread takes the controller's answers itself (no hand-off per sample)
        self._loop = Caller(self, suffix="loop")
        self._link = lockstep.ControlLink(
            self._send_sample, wait=self._loop.spin_until, timeout_s=start.lockstep_timeout_s
        )
        self._control_sub = self._loop.subscription(ControlSample, "controller/control", self._on_control, LOCKSTEP)
        log = FastLog(self)
        self.runner = StageRunner(
            scenario,
            options=lambda: self._options.current,
            interlocks=lambda: {a: float(self.get_parameter(n).value) for n, a in INTERLOCK_PARAMS.items()},
            log=log,
            busy=lambda state, for_s: self._alive.busy(state, for_s),  # the heartbeat starts last, below
            idle=lambda: self._alive.idle(),
            publish=self._publish_telemetry,
            lockstep=self._lockstep,
            name=self.get_fully_qualified_name(),
        )
        self.experiments = ExperimentRunner(
            self.runner,
            answer=self._answer,
            topics=(self._telemetry_pub.topic_name, self._trace_pub.topic_name),
            log=log,
        )
        self.add_on_set_parameters_callback(self._on_set)
        self.create_subscription(
            ControllerRealisationMsg, "controller/realisation", self._on_realisation, LATCHED, callback_group=group
        )
        # a repeat of an answer of megabytes, while it may still cross a slow link, gets `pending`, not it again
        answers, batch_answers = CallMemo(self, size=convert.answer_bytes), CallMemo(self, size=convert.answer_bytes)
        self.create_service(
            RunExperiment,
            "~/run_experiment",
            threaded(self, self._on_run_experiment, inline=self._runs_inline, memo=answers, announce=self._answering),
            callback_group=group,
        )
        self.create_service(
            RunExperiments,
            "~/run_experiments",
            threaded(
                self,
                self._on_run_experiments,
                inline=self._batch_runs_inline,
                memo=batch_answers,
                announce=self._answering,
            ),
            callback_group=group,
        )
        self.create_service(ResetStage, "~/reset", threaded(self, self._on_reset), callback_group=group)
        self._alive = announce_alive(self)
        self.diagnostics = Diagnostics(self, self.health)
        self.get_logger().info(
            f"scenario {scenario.name} ({scenario.source}), loop_mode={start.loop_mode}, "
            f"real_time_factor={start.real_time_factor}"
        )
        if start.autostart:
            self.trigger_configure()
            self.trigger_activate()

    def health(self) -> Health:
        """The stage's status on ``/diagnostics`` (:func:`~ift_ros.ros.nodes.health.stage_health`)."""
        return stage_health(self.runner, self.experiments, self._options.current.loop_mode)

    @property
    def state(self) -> str:
        """The lifecycle state experiments are judged by: unconfigured, inactive, active or finalized."""
        return self.runner.state

    @property
    def fault(self) -> str:
        """Why the stage is in its safe state ("" when it is not)."""
        return self.runner.fault

    @property
    def version(self) -> int:
        """Version of the controller realisation loaded (0: none received yet)."""
        return self.runner.version

    @property
    def testbed(self) -> SimulatedTestbed:
        """The testbed experiments run on."""
        return self.runner.testbed

    # -- lifecycle ------------------------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.runner.configure()
        self.get_logger().info("configured: testbed built; inactive (not moving)")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.runner.activate()
        self.get_logger().info("active: experiments allowed")
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.runner.stopping("inactive")
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.runner.state = "unconfigured"
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.runner.stopping("finalized")
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.runner.stopping("unconfigured")
        return TransitionCallbackReturn.SUCCESS

    def _on_set(self, changes: list[Parameter]) -> SetParametersResult:
        """Refuse an ``interlocks.*`` set that raises a limit above the scenario's (the stage's own parameters are
        checked by their declarations, :class:`~ift_ros.ros.nodes.options.StageOptions`)."""
        limits = {INTERLOCK_PARAMS[p.name]: p.value for p in changes if p.name in INTERLOCK_PARAMS}
        try:
            self.runner.machine_limits.tightened(limits)
        except IftRosError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    # -- controller -----------------------------------------------------------------------------------------
    def _on_realisation(self, m: ControllerRealisationMsg) -> None:
        try:
            self.runner.load(convert.realisation_from_msg(m), int(m.version))
        except IftRosError as exc:
            self.get_logger().error(f"ignored controller realisation {m.version}: {exc}")

    def _on_control(self, m: ControlSample) -> None:
        self._link.on_control(int(m.experiment_id), int(m.index), float(m.u_fb_n))

    def _send_sample(self, experiment_id: int, index: int, e_m: float, r_m: float) -> None:
        self._loop_pub.publish(LoopSample(experiment_id=experiment_id, index=index, e_m=e_m, r_m=r_m))

    def _lockstep(self, testbed: SimulatedTestbed, on_sample: OnSample, **experiment: Any) -> Trace:
        """One experiment with every sample's feedback from the controller node
        (:data:`~ift_ros.ros.nodes.stage_runner.Lockstep`)."""
        self._link.timeout_s = self._options.current.lockstep_timeout_s
        return lockstep.run_connected(testbed, self._link, connected=self._connected, on_sample=on_sample, **experiment)

    def _connected(self) -> bool:
        """Whether the controller node listens to the loop's samples and answers on its control topic."""
        return self._loop_pub.get_subscription_count() > 0 and self._control_sub.get_publisher_count() > 0

    # -- experiments ----------------------------------------------------------------------------------------
    def _runs_inline(self, req: RunExperiment.Request) -> bool:
        """Whether an experiment can run in the executor thread (:meth:`StageRunner.runs_inline`)."""
        return self.runner.runs_inline(int(req.controller_version))

    def _batch_runs_inline(self, req: RunExperiments.Request) -> bool:
        """As :meth:`_runs_inline`, for every experiment of a batch."""
        return all(self._runs_inline(item) for item in req.experiments)

    def _publish_telemetry(self, experiment_id: int, first: int, ts_s: float, r: Any, y: Any, e: Any, f: Any) -> bool:
        if self._telemetry_pub.get_subscription_count() == 0:
            return False
        self._telemetry_pub.publish(
            TelemetryBatch(
                stamp=now_stamp(self),
                experiment_id=experiment_id,
                first_index=first,
                ts_s=ts_s,
                r_m=convert.to_array(r),
                y_m=convert.to_array(y),
                e_m=convert.to_array(e),
                force_n=convert.to_array(f),
            )
        )
        return True

    def _answer(self, trace: Trace, signals: tuple[str, ...]) -> tuple[TraceMsg, int]:
        """Publish ``trace`` whole on ``/stage/trace`` for a listener; the answer's message (``signals``), and
        how many trace messages went out."""
        stamp = now_stamp(self)
        whole, n = None, 0
        if self._trace_pub.get_subscription_count():  # an FRF trace is 16 MB: serialise it only for a listener
            whole = convert.trace_to_msg(trace, stamp=stamp)
            self._trace_pub.publish(whole)
            n = 1
        if whole is None or signals != TRACE_SIGNALS:  # the request may ask for fewer signals than the topic carries
            whole = convert.trace_to_msg(trace, stamp=stamp, signals=signals)
        return whole, n

    def _on_run_experiment(self, req: RunExperiment.Request, resp: RunExperiment.Response) -> RunExperiment.Response:
        try:
            ran = self.experiments.experiment(req)
        except IftRosError as exc:
            resp.success, resp.message = False, str(exc)
            self.get_logger().warning(f"experiment {req.experiment_id} ({req.kind}) refused: {exc}")
            return resp
        convert.set_published(resp, ran.published)
        resp.trace, resp.wall_time_s, resp.real_time_factor = ran.msg, ran.wall_s, ran.real_time_factor
        resp.success, resp.message = ran.trace.ok, ran.outcome
        return resp

    def _answering(self, answer: Any) -> None:
        """Say in a heartbeat sent now that an answer of this size follows (peers then wait for it on a slow link)."""
        traces = convert.answer_traces(answer)
        first = traces[0].experiment_id if traces else 0
        self._alive.answering(f"experiment:{first}", convert.answer_bytes(answer))

    def _on_run_experiments(
        self, req: RunExperiments.Request, resp: RunExperiments.Response
    ) -> RunExperiments.Response:
        """The batch's experiments in order (:meth:`ExperimentRunner.batch`)."""
        batch = self.experiments.batch(list(req.experiments))
        resp.success, resp.message = batch.success, batch.message
        if batch.ran is not None:
            resp.traces = [r.msg for r in batch.ran]
            resp.wall_time_s = [r.wall_s for r in batch.ran]
            convert.set_published(resp, batch.published)
        return resp

    def _on_reset(self, _req: ResetStage.Request, resp: ResetStage.Response) -> ResetStage.Response:
        cleared = self.runner.reset()
        resp.success = True
        resp.message = f"stage reset (controller realisation {self.runner.version or 'none'})" + (
            f"; left the safe state ({cleared})" if cleared else ""
        )
        self.get_logger().info(resp.message)
        return resp


def main(args: Sequence[str] | None = None) -> int:
    """Run the ``/stage`` node until Ctrl-C or SIGTERM."""
    return run_nodes([StageNode], args)


if __name__ == "__main__":
    raise SystemExit(main())

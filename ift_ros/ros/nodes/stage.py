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
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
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
from ift_ros.core.emulate.trace import TRACE_SIGNALS, Trace
from ift_ros.core.model.trajectories import JerkProfile
from ift_ros.core.scenario import Scenario, load_scenario
from ift_ros.errors import ExperimentAbortedError, IftRosError
from ift_ros.ros import convert
from ift_ros.ros.contract import CONTRACT_VERSION, VERSION_PARAMETER
from ift_ros.ros.errors import GraphError
from ift_ros.ros.nodes import stage_request
from ift_ros.ros.nodes.lockstep import ControlLink, run_lockstep
from ift_ros.ros.nodes.options import StageOptions
from ift_ros.ros.nodes.stage_request import MAX_BATCH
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
DEACTIVATE_WAIT_S = 10.0
"""How long ``deactivate`` waits for the experiment in flight to stop (at its next telemetry batch), s."""


class _DeactivatedError(Exception):
    """The stage was deactivated during an experiment (raised out of a lockstep sample)."""


def _cut(trace: Trace, n: int, message: str) -> Trace:
    """The first ``n`` samples of ``trace``, marked aborted with ``message``."""
    return replace(
        trace, **{name: getattr(trace, name)[:n] for name in TRACE_SIGNALS}, status="aborted", message=message
    )


class _Pacer:
    """Holds sample ``k`` back until ``(k + 1) ts / rtf`` after the start (``rtf = 0``: never waits); a wait that
    finds itself more than one period late is a missed deadline (``missed``)."""

    def __init__(self, ts_s: float, rtf: float) -> None:
        self.period_s = ts_s / rtf if rtf > 0.0 else 0.0
        self.t0 = time.perf_counter()
        self.missed = 0

    def wait(self, k: int) -> None:
        if self.period_s:
            delay = self.t0 + (k + 1) * self.period_s - time.perf_counter()
            if delay > 0.0:
                time.sleep(delay)
            elif delay < -self.period_s:
                self.missed += 1


@dataclass(frozen=True)
class _Ran:
    """One experiment the stage ran, as its answer needs it."""

    trace: Trace
    msg: TraceMsg
    """The trace with the signals asked for."""
    wall_s: float
    real_time_factor: float
    published: dict[str, int]
    """Messages per topic published for it."""
    outcome: str
    """The answer's message: its length, or why it aborted."""


class StageNode(LifecycleNode):
    """The emulated stage as a managed node (see the module docstring)."""

    def __init__(self, node_name: str = "stage", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self._options = declare_options(self, StageOptions)
        start = self._options.current
        self._scenario: Scenario = load_scenario(start.scenario)
        self._machine_limits = self._scenario.stage.interlocks
        for name, attr in INTERLOCK_PARAMS.items():
            self.declare_parameter(
                name,
                float(getattr(self._machine_limits, attr)),
                ParameterDescriptor(
                    description=f"{declaration(Interlocks, attr).text()}; "
                    f"0 < value <= the scenario's {getattr(self._machine_limits, attr):g} (tighten only)"
                ),
            )
        self.add_on_set_parameters_callback(self._on_set)
        self._testbed = self._scenario.testbed()
        self._apply_interlocks()
        self._fault = ""  # why the stage is in its safe state ("" = it is not)
        # load the compiled loop now (numba's cache), not in the first experiment: a target boots before it serves
        self._scenario.testbed().run(experiment_id=0, kind="warm-up", duration_s=10 * self._testbed.stage.ts_s)
        self._version = 0  # no realisation from the controller yet
        self._telemetry_sent = 0  # /stage/telemetry messages of the experiment running (under self._cond)
        self._cond = threading.Condition()
        self.last_real_time_factor = float("nan")
        self._state = "unconfigured"  # the lifecycle state experiments are judged by
        self._last_experiment = ""  # for the diagnostics: "id (kind): outcome"
        self._trips = 0
        self._missed = 0
        self._stop = threading.Event()  # set by deactivate: the experiment in flight stops

        # one reentrant group: a running experiment (an async service task) must not hold back the
        # subscription it waits for (the realisation)
        group = ReentrantCallbackGroup()
        self._trace_pub = self.create_publisher(TraceMsg, "~/trace", TRACES)
        self._telemetry_pub = self.create_publisher(TelemetryBatch, "~/telemetry", TELEMETRY)
        self._loop_pub = self.create_publisher(LoopSample, "~/loop_sample", LOCKSTEP)
        # lockstep: the experiment's thread takes the controller's answers itself (no hand-off per sample)
        self._loop = Caller(self, suffix="loop")
        self._link = ControlLink(self._send_sample, wait=self._loop.spin_until, timeout_s=start.lockstep_timeout_s)
        self._control_sub = self._loop.subscription(ControlSample, "controller/control", self._on_control, LOCKSTEP)
        self._log = FastLog(self)
        self.create_subscription(
            ControllerRealisationMsg,
            "controller/realisation",
            self._on_realisation,
            LATCHED,
            callback_group=group,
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
            f"scenario {self._scenario.name} ({self._scenario.source}), loop_mode={start.loop_mode}, "
            f"real_time_factor={start.real_time_factor}"
        )
        if start.autostart:
            self.trigger_configure()
            self.trigger_activate()

    def health(self) -> Health:
        """The stage's status on ``/diagnostics``: ERROR in the safe state, WARN when not active."""
        fault = self._fault
        level = "ERROR" if fault else ("OK" if self._state == "active" else "WARN")
        return Health(
            level,
            f"safe state: {fault}" if fault else self._state,
            {
                "state": self._state,
                "last_experiment": self._last_experiment,
                "interlock_trips": self._trips,
                "missed_deadlines": self._missed,
                "controller_version": self._version,
                VERSION_PARAMETER: CONTRACT_VERSION,
                "loop_mode": self._options.current.loop_mode,
                "real_time_factor": f"{self.last_real_time_factor:.3g}",
            },
        )

    # -- lifecycle ------------------------------------------------------------------------------------------
    @property
    def state(self) -> str:
        """The lifecycle state experiments are judged by: unconfigured, inactive, active or finalized."""
        return self._state

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        with self._cond:
            self._fresh_testbed()
            self._state = "inactive"
        self.get_logger().info("configured: testbed built; inactive (not moving)")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop.clear()
        self._state = "active"
        self.get_logger().info("active: experiments allowed")
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stopping("inactive")
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._state = "unconfigured"
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stopping("finalized")
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stopping("unconfigured")
        return TransitionCallbackReturn.SUCCESS

    def _stopping(self, new_state: str) -> None:
        """Refuse new experiments (``new_state``), stop the one in flight and wait for it, bounded."""
        self._state = new_state
        self._stop.set()
        # held by the experiment in flight until it has stopped; one waiting for its controller version releases it
        # while it waits, and gives up when notified
        if self._cond.acquire(timeout=DEACTIVATE_WAIT_S):
            self._cond.notify_all()
            self._cond.release()
        else:
            self.get_logger().error(f"{new_state}: the experiment in flight did not stop within {DEACTIVATE_WAIT_S} s")
        self.get_logger().info(f"{new_state}: experiments refused")

    def _on_set(self, changes: list[Parameter]) -> SetParametersResult:
        """Refuse an ``interlocks.*`` set that raises a limit above the scenario's (the stage's own parameters are
        checked by their declarations, :class:`~ift_ros.ros.nodes.options.StageOptions`)."""
        limits = {INTERLOCK_PARAMS[p.name]: p.value for p in changes if p.name in INTERLOCK_PARAMS}
        try:
            self._machine_limits.tightened(limits)
        except IftRosError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _fresh_testbed(self) -> None:
        """A fresh testbed with the controller in force and the interlocks set (with ``self._cond`` held)."""
        fresh = self._scenario.testbed()
        if self._version:
            fresh.apply(self._testbed.controller, self._testbed.realisation)
        self._testbed = fresh
        self._apply_interlocks()

    def _apply_interlocks(self) -> None:
        """Put the interlock parameters into the testbed (called with the testbed idle)."""
        limits = self._machine_limits.tightened(
            {a: float(self.get_parameter(n).value) for n, a in INTERLOCK_PARAMS.items()}
        )
        self._testbed.stage = replace(self._testbed.stage, interlocks=limits)

    @property
    def fault(self) -> str:
        """Why the stage is in its safe state ("" when it is not)."""
        return self._fault

    def _check_request(self, kind: str, duration_s: float) -> None:
        """Refuse a request the stage cannot run, naming the field and its allowed range."""
        stage_request.check_kind_and_duration(kind, duration_s, self._options.current.max_duration_s)

    # -- controller -----------------------------------------------------------------------------------------
    @property
    def version(self) -> int:
        """Version of the controller realisation loaded (0: none received yet)."""
        return self._version

    def _on_realisation(self, m: ControllerRealisationMsg) -> None:
        try:
            real = convert.realisation_from_msg(m)
            if abs(real.ts_s - self._testbed.stage.ts_s) > 1e-15:
                raise GraphError(f"realisation ts_s={real.ts_s} differs from the stage's {self._testbed.stage.ts_s}")
        except IftRosError as exc:
            self.get_logger().error(f"ignored controller realisation {m.version}: {exc}")
            return
        if self._version and m.version < self._version:  # a controller restarted without its last accepted set
            self.get_logger().error(
                f"ignored controller realisation {m.version}: older than the loaded {self._version} (a restarted "
                f"/controller that lost its set?); keeping {self._version}"
            )
            return
        if self._version and m.version == self._version:  # a restarted controller, restored: the one loaded
            self.get_logger().info(f"controller realisation {m.version} again: the one loaded, kept")
            return
        with self._cond:  # waits for a running experiment: a realisation changes between experiments only
            self._testbed.apply(real.params, real)
            self._version = int(m.version)
            self._cond.notify_all()
        self.get_logger().debug(f"loaded controller realisation {m.version}")

    def _runs_inline(self, req: RunExperiment.Request) -> bool:
        """Whether an experiment can run in the executor thread: unpaced and embedded (milliseconds; an FRF tens),
        its controller already loaded (waiting for one needs the executor), and no other experiment running."""
        options = self._options.current
        if options.loop_mode != "embedded" or options.real_time_factor != 0.0:
            return False
        if not (self._version > 0 and int(req.controller_version) <= self._version):
            return False
        if not self._cond.acquire(blocking=False):  # another experiment runs in a worker: wait there, not here
            return False
        self._cond.release()
        return True

    def _batch_runs_inline(self, req: RunExperiments.Request) -> bool:
        """As :meth:`_runs_inline`, for every experiment of a batch."""
        return all(self._runs_inline(item) for item in req.experiments)

    def _wait_version(self, version: int) -> None:
        """With ``self._cond`` held: wait until realisation ``version`` (0: any) is loaded."""
        timeout = self._options.current.controller_timeout_s
        if not self._cond.wait_for(lambda: self._version >= max(version, 1) or self._stop.is_set(), timeout):
            raise GraphError(
                f"controller realisation {version or 'any'} not received within {timeout:g} s "
                f"(loaded: {self._version or 'none'}); is /controller running?"
            )

    # -- experiments ----------------------------------------------------------------------------------------
    def run(
        self,
        *,
        experiment_id: int,
        kind: str = "nominal",
        u_aux_m: Any = None,
        duration_s: float | None = None,
        reference: bool = True,
        controller_version: int = 0,
        trajectory: JerkProfile | None = None,
    ) -> tuple[Trace, float, int]:
        """Run one experiment; returns the trace, the wall-clock time it took (s) and how many
        ``/stage/telemetry`` messages it published. ``trajectory``: the reference (an experiment request's),
        None: the scenario's.

        Raises
        ------
        IftRosError
            Bad input (``InvalidParameterError``), missing controller (``GraphError``), lockstep timeout.
        """
        self._check_request(kind, 0.0 if duration_s is None else duration_s)
        with self._cond:
            self._check_active()
            if self._fault:
                raise ExperimentAbortedError(
                    f"the stage is in its safe state ({self._fault}); call /stage/reset (ResetStage) first"
                )
            self._wait_version(controller_version)
            self._check_active()
            self._apply_interlocks()
            self._alive.busy(f"experiment:{experiment_id}", self._expected_s(duration_s, trajectory))
            try:
                return self._run_locked(experiment_id, kind, u_aux_m, duration_s, reference, trajectory)
            finally:
                self._alive.idle()

    def _expected_s(self, duration_s: float | None, trajectory: JerkProfile | None = None) -> float:
        """About how long an experiment of ``duration_s`` (None: the trajectory's) takes here, s: its length over
        the real-time factor when paced, plus a margin (unpaced, milliseconds to tens of them; lockstep, a sample
        per round trip). What the heartbeats say, so that a supervisor takes a long experiment for busy."""
        length = self._testbed.time_grid(duration_s, trajectory).size * self._testbed.stage.ts_s
        options = self._options.current
        rtf = options.real_time_factor
        paced = length / rtf if rtf > 0.0 else 0.0
        lockstep = length * 1e4 * 1e-3 if options.loop_mode == "lockstep" else 0.0  # ~1 ms a sample
        return max(paced, lockstep) + 1.0

    def _run_locked(
        self,
        experiment_id: int,
        kind: str,
        u_aux_m: Any,
        duration_s: float | None,
        reference: bool,
        trajectory: JerkProfile | None,
    ) -> tuple[Trace, float, int]:
        """:meth:`run`'s experiment, with ``self._cond`` held and the request checked."""
        self._telemetry_sent = 0
        options = self._options.current  # one set of values for the whole experiment
        mode, rtf, batch = options.loop_mode, options.real_time_factor, options.telemetry_batch
        ts = self._testbed.stage.ts_s
        pacer = _Pacer(ts, rtf)
        if mode == "lockstep":
            try:
                trace = self._run_lockstep(
                    experiment_id, kind, u_aux_m, duration_s, reference, trajectory, pacer, batch
                )
            except ExperimentAbortedError as exc:  # the controller stopped answering: trip, like a servo
                self._trip(f"experiment {experiment_id} ({kind}) aborted: {exc}")
                raise
            except _DeactivatedError as exc:
                raise ExperimentAbortedError(
                    f"experiment {experiment_id} ({kind}) stopped: the stage was deactivated at sample {exc}"
                ) from None
        stopped = False
        if mode != "lockstep":
            trace = self._testbed.run(
                experiment_id=experiment_id,
                kind=kind,
                u_aux_m=u_aux_m,
                duration_s=duration_s,
                reference=reference,
                trajectory=trajectory,
            )
            for i0 in range(0, len(trace), batch):
                if self._stop.is_set():  # the samples after i0 have not happened yet (paced): cut them
                    trace = _cut(trace, i0, f"stopped: the stage was deactivated ({self._state}) at sample {i0}")
                    stopped = True
                    break
                i1 = min(i0 + batch, len(trace))
                pacer.wait(i1 - 1)
                self._publish_telemetry(
                    experiment_id,
                    i0,
                    ts,
                    trace.r_m[i0:i1],
                    trace.y_m[i0:i1],
                    trace.e_m[i0:i1],
                    trace.force_n[i0:i1],
                )
        wall = time.perf_counter() - pacer.t0
        self._missed += pacer.missed
        if not trace.ok and not stopped:
            self._trip(f"experiment {experiment_id} ({kind}) aborted: {trace.message}")
        return replace(trace, controller_version=self._version), wall, self._telemetry_sent

    def _check_active(self) -> None:
        """Refuse an experiment unless the stage is active (with ``self._cond`` held)."""
        if self._state != "active":
            raise ExperimentAbortedError(
                f"the stage is {self._state}, not active: experiments run only when it is active "
                f"(ros2 lifecycle set {self.get_fully_qualified_name()} activate)"
            )

    def _trip(self, reason: str) -> None:
        """Enter the safe state (with ``self._cond`` held): no experiment runs until ``/stage/reset``."""
        self._fault = reason
        self._trips += 1
        self.get_logger().error(f"INTERLOCK: {reason}; safe state until /stage/reset")

    def _run_lockstep(
        self,
        experiment_id: int,
        kind: str,
        u_aux_m: Any,
        duration_s: float | None,
        reference: bool,
        trajectory: JerkProfile | None,
        pacer: _Pacer,
        batch: int,
    ) -> Trace:
        self._link.timeout_s = self._options.current.lockstep_timeout_s
        deadline = time.monotonic() + self._link.timeout_s
        while self._loop_pub.get_subscription_count() == 0 or self._control_sub.get_publisher_count() == 0:
            if time.monotonic() > deadline:
                raise GraphError(
                    "lockstep: the controller node is not connected (/stage/loop_sample, /controller/control)"
                )
            time.sleep(0.01)
        buf: list[list[float]] = [[], [], [], []]
        ts = self._testbed.stage.ts_s

        def on_sample(k: int, r: float, y: float, e: float, f: float) -> None:
            if self._stop.is_set():
                raise _DeactivatedError(k)
            for b, v in zip(buf, (r, y, e, f), strict=True):
                b.append(v)
            if len(buf[0]) >= batch:
                self._publish_telemetry(experiment_id, k + 1 - len(buf[0]), ts, *buf)
                for b in buf:
                    b.clear()
            pacer.wait(k)

        trace = run_lockstep(
            self._testbed,
            self._link,
            experiment_id=experiment_id,
            kind=kind,
            u_aux_m=u_aux_m,
            duration_s=duration_s,
            reference=reference,
            trajectory=trajectory,
            on_sample=on_sample,
        )
        if buf[0]:
            self._publish_telemetry(experiment_id, len(trace) - len(buf[0]), ts, *buf)
        return trace

    def _on_control(self, m: ControlSample) -> None:
        self._link.on_control(int(m.experiment_id), int(m.index), float(m.u_fb_n))

    def _send_sample(self, experiment_id: int, index: int, e_m: float, r_m: float) -> None:
        self._loop_pub.publish(LoopSample(experiment_id=experiment_id, index=index, e_m=e_m, r_m=r_m))

    def _publish_telemetry(self, experiment_id: int, first: int, ts_s: float, r: Any, y: Any, e: Any, f: Any) -> None:
        if self._telemetry_pub.get_subscription_count() == 0:
            return
        self._telemetry_sent += 1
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

    def _on_run_experiment(self, req: RunExperiment.Request, resp: RunExperiment.Response) -> RunExperiment.Response:
        try:
            ran = self._experiment(req)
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
        """The batch's experiments in order, until one is refused or aborts; ``u_aux_from`` takes an earlier one's
        error."""
        items = list(req.experiments)
        if not 1 <= len(items) <= MAX_BATCH:
            resp.success, resp.message = False, f"experiments: {len(items)} given, must be 1..{MAX_BATCH}"
            return resp
        for k, item in enumerate(items):  # a bad field anywhere refuses the whole batch before any runs
            try:
                stage_request.check_item(
                    item,
                    k,
                    max_duration_s=self._options.current.max_duration_s,
                    ts_s=self._testbed.stage.ts_s,
                    samples=lambda d, t: self._testbed.time_grid(d, t).size,
                )
            except IftRosError as exc:
                resp.success = False
                resp.message = f"experiment {item.experiment_id} ({item.kind}) refused (batch item {k}): {exc}"
                self.get_logger().warning(resp.message + "; nothing ran")
                return resp
        ran: list[_Ran] = []
        published: dict[str, int] = {}
        resp.success, resp.message = True, f"{len(items)} experiments"
        for k, item in enumerate(items):
            what = f"experiment {item.experiment_id} ({item.kind})"
            try:
                u_aux = stage_request.batch_u_aux(item, k, [r.trace.e_m for r in ran])
                ran.append(self._experiment(item, u_aux_m=u_aux))
            except IftRosError as exc:
                resp.success, resp.message = False, f"{what} refused: {exc}"
                self.get_logger().warning(resp.message)
                break
            for topic, n in ran[-1].published.items():
                published[topic] = published.get(topic, 0) + n
            if not ran[-1].trace.ok:
                resp.success, resp.message = False, f"{what} {ran[-1].outcome}"
                break
        resp.traces = [r.msg for r in ran]
        resp.wall_time_s = [r.wall_s for r in ran]
        convert.set_published(resp, published)
        return resp

    def _experiment(self, req: stage_request.Request, *, u_aux_m: Any = None) -> _Ran:
        """Run the experiment ``req`` asks for (``u_aux_m``: its auxiliary input, given here instead of in
        ``req``), publish its whole trace for a listener, and log it; returns what its answer needs.

        Raises
        ------
        IftRosError
            When it is refused (bad request, safe state, no controller realisation in time).
        """
        a = stage_request.asked(req, ts_s=self._testbed.stage.ts_s, u_aux_m=u_aux_m)
        trace, wall, n_telemetry = self.run(
            experiment_id=a.experiment_id,
            kind=a.kind,
            u_aux_m=a.u_aux_m,
            duration_s=a.duration_s,
            reference=a.reference,
            controller_version=a.controller_version,
            trajectory=a.trajectory,
        )
        stamp = now_stamp(self)
        published = {self._telemetry_pub.topic_name: n_telemetry, self._trace_pub.topic_name: 0}
        whole = None
        if self._trace_pub.get_subscription_count():  # an FRF trace is 16 MB: serialise it only for a listener
            whole = convert.trace_to_msg(trace, stamp=stamp)
            self._trace_pub.publish(whole)
            published[self._trace_pub.topic_name] = 1
        if whole is None or a.signals != TRACE_SIGNALS:  # the request may ask for fewer signals than the topic carries
            whole = convert.trace_to_msg(trace, stamp=stamp, signals=a.signals)
        rtf = len(trace) * trace.ts_s / wall if wall > 0 else math.inf
        self.last_real_time_factor = rtf
        if trace.ok:
            outcome = f"{len(trace)} samples"
        elif self._fault:
            outcome = f"aborted: {trace.message}; the stage is in its safe state until /stage/reset"
        else:
            outcome = f"aborted: {trace.message}"
        self._last_experiment = f"{trace.experiment_id} ({trace.kind}): {outcome}"
        self._log.info(
            f"experiment {trace.experiment_id} ({trace.kind}, {self._options.current.loop_mode}): {len(trace)} "
            f"samples in "
            f"{wall:.3f} s, real-time factor {rtf:.3g}, controller v{trace.controller_version}"
            + ("" if trace.ok else f", ABORTED: {trace.message}")
        )
        return _Ran(trace, whole, wall, rtf, published, outcome)

    def _on_reset(self, _req: ResetStage.Request, resp: ResetStage.Response) -> ResetStage.Response:
        with self._cond:
            self._fresh_testbed()
            cleared, self._fault = self._fault, ""
        resp.success = True
        resp.message = f"stage reset (controller realisation {self._version or 'none'})" + (
            f"; left the safe state ({cleared})" if cleared else ""
        )
        self.get_logger().info(resp.message)
        return resp


def main(args: Sequence[str] | None = None) -> int:
    """Run the ``/stage`` node until Ctrl-C or SIGTERM."""
    return run_nodes([StageNode], args)


if __name__ == "__main__":
    raise SystemExit(main())

"""The stage without ROS: its testbed, the controller realisation loaded, its lifecycle and safe states, and its
experiments, run one at a time, with the interlocks that trip it.

:class:`StageRunner` is what the ``/stage`` node (:mod:`ift_ros.ros.nodes.stage`) keeps and does behind its
services and lifecycle transitions: it refuses an experiment when the stage is not active or is in its safe state,
waits for the controller version it names, runs it through the run loop
(:class:`~ift_ros.core.emulate.stage_loop.StageLoop`: embedded, or lockstep through the node's link), and trips the
safe state when the interlocks abort it. What a request asks and its answer carries is
:mod:`~ift_ros.ros.nodes.stage_experiments`'. No rclpy here: the node hands it its options, its interlock
parameters, its log, its heartbeat, what sends telemetry and what runs a lockstep experiment; a test its own.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Mapping
from dataclasses import replace
from typing import Any, Protocol

from ift_ros.core.emulate.stage_loop import LoopRun, OnSample, Publish, StageLoop, StoppedError
from ift_ros.core.emulate.testbed import SimulatedTestbed
from ift_ros.core.emulate.trace import Trace
from ift_ros.core.model.controllers import ControllerRealisation
from ift_ros.core.model.trajectories import JerkProfile
from ift_ros.core.scenario import Scenario
from ift_ros.errors import ExperimentAbortedError
from ift_ros.ros.errors import GraphError
from ift_ros.ros.nodes import stage_request
from ift_ros.ros.nodes.options import StageOptions

DEACTIVATE_WAIT_S = 10.0
"""How long a stop waits for the experiment in flight to stop (at its next telemetry batch), s."""


class Log(Protocol):
    """Where the runner's log lines go (a node's logger)."""

    def debug(self, message: str) -> Any: ...
    def info(self, message: str) -> Any: ...
    def warning(self, message: str) -> Any: ...
    def error(self, message: str) -> Any: ...


Lockstep = Callable[..., Trace]
"""``lockstep(testbed, on_sample, **experiment) -> Trace``: one experiment with the feedback from the controller
node (``experiment``: the arguments of :meth:`SimulatedTestbed.run`), ``on_sample`` called after each sample."""


class StageRunner:
    """The stage's state and its experiments, one at a time (see the module docstring).

    Parameters
    ----------
    scenario : Scenario
        The testbed's (its interlocks are the machine's limits).
    options : callable
        The stage's options in force (read once per experiment).
    interlocks : callable
        The interlock limits asked for, field of :class:`~ift_ros.core.emulate.simulate.Interlocks` -> value
        (tightening the machine's, never raising them).
    log : Log
    busy, idle : callable
        The heartbeat's: ``busy(state, for_s)`` while an experiment runs, ``idle()`` after.
    publish : callable
        Sends one telemetry batch (:data:`~ift_ros.core.emulate.stage_loop.Publish`).
    lockstep : callable
        Runs a lockstep experiment (:data:`Lockstep`).
    name : str
        The stage's node name, in the refusal of an inactive stage.
    """

    def __init__(
        self,
        scenario: Scenario,
        *,
        options: Callable[[], StageOptions],
        interlocks: Callable[[], Mapping[str, float]],
        log: Log,
        busy: Callable[[str, float], None],
        idle: Callable[[], None],
        publish: Publish,
        lockstep: Lockstep,
        name: str,
    ) -> None:
        self.scenario = scenario
        self.machine_limits = scenario.stage.interlocks
        self._options, self._interlocks, self._log = options, interlocks, log
        self._busy, self._idle, self._lockstep, self._name = busy, idle, lockstep, name
        self.testbed: SimulatedTestbed = scenario.testbed()
        self.apply_interlocks()
        self.fault = ""  # why the stage is in its safe state ("" = it is not)
        # load the compiled loop now (numba's cache), not in the first experiment: a target boots before it serves
        scenario.testbed().run(experiment_id=0, kind="warm-up", duration_s=10 * self.testbed.stage.ts_s)
        self.version = 0  # no realisation from the controller yet
        self.cond = threading.Condition()  # held by the experiment running
        self.stop = threading.Event()  # set by a stop: the experiment in flight stops
        self.state = "unconfigured"  # the lifecycle state experiments are judged by
        self.trips = 0
        self.missed = 0
        self._loop = StageLoop(publish, self.stop, lambda: self.state)

    def options(self) -> StageOptions:
        """The stage's options in force."""
        return self._options()

    # -- lifecycle ------------------------------------------------------------------------------------------
    def configure(self) -> None:
        """A fresh testbed; inactive."""
        with self.cond:
            self.fresh_testbed()
            self.state = "inactive"

    def activate(self) -> None:
        """Experiments allowed."""
        self.stop.clear()
        self.state = "active"

    def stopping(self, new_state: str) -> None:
        """Refuse new experiments (``new_state``), stop the one in flight and wait for it, bounded."""
        self.state = new_state
        self.stop.set()
        # held by the experiment in flight until it has stopped; one waiting for its controller version releases it
        # while it waits, and gives up when notified
        if self.cond.acquire(timeout=DEACTIVATE_WAIT_S):
            self.cond.notify_all()
            self.cond.release()
        else:
            self._log.error(f"{new_state}: the experiment in flight did not stop within {DEACTIVATE_WAIT_S} s")
        self._log.info(f"{new_state}: experiments refused")

    def reset(self) -> str:
        """A fresh testbed, out of the safe state; returns the fault it cleared ("" when none)."""
        with self.cond:
            self.fresh_testbed()
            cleared, self.fault = self.fault, ""
        return cleared

    def fresh_testbed(self) -> None:
        """A fresh testbed with the controller in force and the interlocks set (with ``cond`` held)."""
        fresh = self.scenario.testbed()
        if self.version:
            fresh.apply(self.testbed.controller, self.testbed.realisation)
        self.testbed = fresh
        self.apply_interlocks()

    def apply_interlocks(self) -> None:
        """Put the interlock limits asked for into the testbed (called with the testbed idle)."""
        limits = self.machine_limits.tightened(dict(self._interlocks()))
        self.testbed.stage = replace(self.testbed.stage, interlocks=limits)

    # -- controller -----------------------------------------------------------------------------------------
    def load(self, real: ControllerRealisation, version: int) -> None:
        """Load realisation ``version`` for the experiments to come (after the one running); an older version
        than the one loaded, or the same again (a restarted controller), is logged and kept out.

        Raises
        ------
        GraphError
            If its sampling period is not the stage's.
        """
        if abs(real.ts_s - self.testbed.stage.ts_s) > 1e-15:
            raise GraphError(f"realisation ts_s={real.ts_s} differs from the stage's {self.testbed.stage.ts_s}")
        if self.version and version < self.version:  # a controller restarted without its last accepted set
            self._log.error(
                f"ignored controller realisation {version}: older than the loaded {self.version} (a restarted "
                f"/controller that lost its set?); keeping {self.version}"
            )
            return
        if self.version and version == self.version:  # a restarted controller, restored: the one loaded
            self._log.info(f"controller realisation {version} again: the one loaded, kept")
            return
        with self.cond:  # waits for a running experiment: a realisation changes between experiments only
            self.testbed.apply(real.params, real)
            self.version = version
            self.cond.notify_all()
        self._log.debug(f"loaded controller realisation {version}")

    def runs_inline(self, controller_version: int) -> bool:
        """Whether an experiment can run in the caller's thread (the executor's): unpaced and embedded
        (milliseconds; an FRF tens), ``controller_version`` already loaded (waiting for one needs the executor),
        and no other experiment running."""
        options = self._options()
        if options.loop_mode != "embedded" or options.real_time_factor != 0.0:
            return False
        if not (self.version > 0 and controller_version <= self.version):
            return False
        if not self.cond.acquire(blocking=False):  # another experiment runs in a worker: wait there, not here
            return False
        self.cond.release()
        return True

    def _wait_version(self, version: int) -> None:
        """With ``cond`` held: wait until realisation ``version`` (0: any) is loaded."""
        timeout = self._options().controller_timeout_s
        if not self.cond.wait_for(lambda: self.version >= max(version, 1) or self.stop.is_set(), timeout):
            raise GraphError(
                f"controller realisation {version or 'any'} not received within {timeout:g} s "
                f"(loaded: {self.version or 'none'}); is /controller running?"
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
        """Run one experiment; returns the trace, the wall-clock time it took (s) and how many telemetry
        messages it published. ``trajectory``: the reference (an experiment request's), None: the scenario's.

        Raises
        ------
        IftRosError
            Bad input (``InvalidParameterError``), missing controller (``GraphError``), refused or aborted
            (``ExperimentAbortedError``: not active, safe state, lockstep timeout, stopped).
        """
        max_duration_s = self._options().max_duration_s
        stage_request.check_kind_and_duration(kind, 0.0 if duration_s is None else duration_s, max_duration_s)
        with self.cond:
            self._check_active()
            if self.fault:
                raise ExperimentAbortedError(
                    f"the stage is in its safe state ({self.fault}); call /stage/reset (ResetStage) first"
                )
            self._wait_version(controller_version)
            self._check_active()
            self.apply_interlocks()
            self._busy(f"experiment:{experiment_id}", self.expected_s(duration_s, trajectory))
            try:
                return self._run_locked(experiment_id, kind, u_aux_m, duration_s, reference, trajectory)
            finally:
                self._idle()

    def expected_s(self, duration_s: float | None, trajectory: JerkProfile | None = None) -> float:
        """About how long an experiment of ``duration_s`` (None: the trajectory's) takes here, s: its length over
        the real-time factor when paced, plus a margin (unpaced, milliseconds to tens of them; lockstep, a sample
        per round trip). What the heartbeats say, so that a supervisor takes a long experiment for busy."""
        length = self.testbed.time_grid(duration_s, trajectory).size * self.testbed.stage.ts_s
        options = self._options()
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
        """:meth:`run`'s experiment, with ``cond`` held and the request checked."""
        options = self._options()  # one set of values for the whole experiment
        rtf, batch = options.real_time_factor, options.telemetry_batch
        experiment = {
            "experiment_id": experiment_id,
            "kind": kind,
            "u_aux_m": u_aux_m,
            "duration_s": duration_s,
            "reference": reference,
            "trajectory": trajectory,
        }
        done: LoopRun
        if options.loop_mode == "lockstep":

            def lockstep(on_sample: OnSample) -> Trace:
                return self._lockstep(self.testbed, on_sample, **experiment)

            try:
                done = self._loop.stepped(
                    lockstep, experiment_id=experiment_id, ts_s=self.testbed.stage.ts_s, rtf=rtf, batch=batch
                )
            except ExperimentAbortedError as exc:  # the controller stopped answering: trip, like a servo
                self._trip(f"experiment {experiment_id} ({kind}) aborted: {exc}")
                raise
            except StoppedError as exc:
                raise ExperimentAbortedError(
                    f"experiment {experiment_id} ({kind}) stopped: the stage was deactivated at sample {exc}"
                ) from None
        else:
            done = self._loop.embedded(self.testbed, **experiment, rtf=rtf, batch=batch)
        self.missed += done.missed
        if not done.trace.ok and not done.stopped:
            self._trip(f"experiment {experiment_id} ({kind}) aborted: {done.trace.message}")
        return replace(done.trace, controller_version=self.version), done.wall_s, done.telemetry

    def _check_active(self) -> None:
        """Refuse an experiment unless the stage is active (with ``cond`` held)."""
        if self.state != "active":
            raise ExperimentAbortedError(
                f"the stage is {self.state}, not active: experiments run only when it is active "
                f"(ros2 lifecycle set {self._name} activate)"
            )

    def _trip(self, reason: str) -> None:
        """Enter the safe state (with ``cond`` held): no experiment runs until :meth:`reset`."""
        self.fault = reason
        self.trips += 1
        self._log.error(f"INTERLOCK: {reason}; safe state until /stage/reset")

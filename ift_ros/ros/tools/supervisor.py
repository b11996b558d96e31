"""The launcher's supervisor: it probes every node it started and tells a deaf node from a busy one.

A node can go deaf for good while it still beats: a Fast DDS deadlock stops every receive thread of its process
(``docs/fastdds_deadlock.md``), and only a restart recovers it. So, like systemd's watchdog or a liveness probe,
the supervisor calls each node's ``get_parameters`` (a cheap call its executor answers) every ``probe_period_s``,
one call in flight per node, through a client made anew when two periods pass without an answer (DDS here has
lost answers to one client for seconds while a new one was answered). A node is **deaf** when it beats
(:class:`~ift_ros.ros.runtime.liveness.Peer`) but has answered no probe for ``deaf_after_s`` while it is not busy:
its heartbeats say what it does (:class:`~ift_ros.ros.runtime.liveness.Beat`), and a node busy with work of a known
length (the stage in an experiment: its length over the real-time factor) gets that long more. A node that stops
beating is not deaf (below).

A node that stops beating *and* answering is dead, busy or hung, and its process tells which (given the pids,
:mod:`~ift_ros.ros.tools.hung`): ended (the launcher's to see), using CPU time (busy: said once, left running), or
alive without progress for ``deaf_after_s`` (hung: stopped with SIGSTOP, or no CPU time), which the launcher restarts
as it restarts a deaf node.

Each deaf, hung or busy node instance yields one :class:`Verdict` of each kind; the launcher logs it with the node's
state, has the process write its threads' stacks to the graph's log (``kill -USR1``, faulthandler; not a stopped
process, which runs no handler) and restarts it (not a busy one). The supervisor's own node is the launcher's probe
node; its executor runs in a thread of its own.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from rcl_interfaces.srv import GetParameters
from rclpy.executors import ExternalShutdownException, ShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import String

from ift_ros.ros.runtime.liveness import ALIVE_TIMEOUT_S, ALIVE_TOPIC, Beat, parse_beat
from ift_ros.ros.runtime.qos import ALIVE, STREAM
from ift_ros.ros.tools.hung import BUSY, HUNG, ProcessVerdict, ProcessWatch, judge, read_proc

PROBE_PERIOD_S = 1.0
"""Default of ``probe_period_s``: one probe per node per this, s (its cost: see docs/supervision.md)."""

DEAF_AFTER_S = 10.0
"""Default of ``deaf_after_s``: a beating, not busy node that answered no probe for this long is deaf, s. Far above
the slowest probe answer measured (docs/supervision.md: on an idle graph, and through the fault and deaf-node tests
under scripts/stress with a busy loop); lost answers are made up by the client made anew every two periods."""

PROBE_RENEW = 2
"""Periods a probe may stay unanswered before it is dropped and sent again through a new client."""

DEAF = "deaf"
"""The verdict on a node that beats and answers no probe."""

EVENTS_TOPIC = "supervisor/events"
"""Where the supervisor says what it did (``std_msgs/String``, under the graph's namespace): the recorder records
it into the bag of a campaign that was running."""


@dataclass(frozen=True)
class Verdict:
    """A node found deaf, hung or busy.

    Attributes
    ----------
    child : str
        The launcher's child (process) that holds it.
    node : str
        The node's full name.
    beat : Beat
        Its last heartbeat (instance, state).
    silent_s : float
        Seconds since its last answer (or since it was first heard; hung or busy: or since its last beat), s.
    probes : int
        Probes sent to this instance that were not answered.
    process : ProcessVerdict or None
        What its process does, for a node that stopped beating (None: deaf, it beats).
    """

    child: str
    node: str
    beat: Beat
    silent_s: float
    probes: int
    process: ProcessVerdict | None = None

    @property
    def kind(self) -> str:
        """``deaf``, ``hung`` or ``busy``."""
        return DEAF if self.process is None else self.process.kind

    @property
    def restarts(self) -> bool:
        """Whether the launcher restarts the node for it (deaf or hung, not busy)."""
        return self.kind != BUSY

    def describe(self) -> str:
        """One line for the log."""
        p = self.process
        if p is None:
            return (
                f"{self.node} is deaf: it beats (instance {self.beat.instance}, state {self.beat.state}) but answered "
                f"no probe for {self.silent_s:.1f} s ({self.probes} probes)"
            )
        last = f"last state {self.beat.state}" if self.beat.instance else "none heard since the supervision began"
        silent = f"no heartbeat and no answer for {self.silent_s:.1f} s ({last})"
        if p.kind == HUNG:
            return f"{self.node} is hung: {p.cause}; {silent}"
        return f"{self.node} is busy: {silent}, but {p.cause}; left running"


@dataclass
class _Watched:
    child: str
    node: str
    client: Any
    instance: str = ""
    beat: Beat = field(default_factory=lambda: Beat(""))
    heard_s: float = 0.0
    """When its last beat came (monotonic)."""
    ok_s: float = 0.0
    """When this instance last answered a probe, or was first heard."""
    busy_until_s: float = 0.0
    probe: Any = None
    sent_s: float = 0.0
    unanswered: int = 0
    judged: set[str] = field(default_factory=set)
    """The verdicts given on this instance (each kind once)."""


class Supervisor:
    """Probes the nodes ``nodes`` (launcher child -> the full names of its nodes) from ``node``.

    Parameters
    ----------
    node : rclpy.node.Node
        The launcher's probe node (spun here, in a thread of its own, from :meth:`start` to :meth:`stop`).
    nodes : mapping of str to sequence of str
        Which nodes each child process holds (``{"stage": ["/stage"]}``; single process: all of them).
    namespace : str
        The graph's namespace, for :data:`EVENTS_TOPIC`.
    probe_period_s, deaf_after_s : float
        See :data:`PROBE_PERIOD_S`, :data:`DEAF_AFTER_S`; ``deaf_after_s`` is also the bound of a hung node.
    pid_of : callable, optional
        The pid of the process a child runs now (None: none runs): with it, a node that stops beating is judged by
        its process (hung or busy, :mod:`~ift_ros.ros.tools.hung`); without, it is left to the launcher's exit
        codes.
    """

    def __init__(
        self,
        node: Node,
        nodes: Mapping[str, Sequence[str]],
        *,
        namespace: str = "/",
        probe_period_s: float = PROBE_PERIOD_S,
        deaf_after_s: float = DEAF_AFTER_S,
        pid_of: Callable[[str], int | None] | None = None,
    ) -> None:
        if not probe_period_s > 0.0 or not deaf_after_s > probe_period_s:
            raise ValueError(
                f"probe_period_s={probe_period_s!r}, deaf_after_s={deaf_after_s!r}: need 0 < probe_period_s < "
                "deaf_after_s"
            )
        self._node = node
        self.probe_period_s = probe_period_s
        self.deaf_after_s = deaf_after_s
        self._lock = threading.RLock()
        self._verdicts: list[Verdict] = []
        self._watched: list[_Watched] = []
        self._pid_of = pid_of
        self._processes: dict[str, ProcessWatch] = {}  # child -> its process's readings
        self.answered = 0
        """Probes answered."""
        self.latency_max_s = 0.0
        """The longest a probe took to be answered, s."""
        self.renewed = 0
        """Probe clients made anew (an answer that did not come within :data:`PROBE_RENEW` periods)."""
        for child, names in nodes.items():
            for name in names:
                w = _Watched(child, name, node.create_client(GetParameters, f"{name}/get_parameters"))
                node.create_subscription(String, f"{name}/{ALIVE_TOPIC}", self._beat_callback(w), ALIVE)
                self._watched.append(w)
        ns = namespace.rstrip("/")
        self._events = node.create_publisher(String, f"{ns}/{EVENTS_TOPIC}", STREAM)
        self._timer = node.create_timer(probe_period_s, self._tick)
        self._executor = SingleThreadedExecutor(context=node.context)
        self._executor.add_node(node)
        self._thread: threading.Thread | None = None
        self._started_s = time.monotonic()
        """When the supervision began (a node never heard is silent since)."""

    def _beat_callback(self, w: _Watched) -> Any:
        def on_beat(m: String) -> None:
            now = time.monotonic()
            beat = parse_beat(m.data)
            with self._lock:
                if beat.instance != w.instance:  # a (re)started instance: judged afresh
                    self._drop_probe(w)
                    w.instance, w.ok_s, w.unanswered, w.judged, w.busy_until_s = beat.instance, now, 0, set(), 0.0
                w.beat, w.heard_s = beat, now
                if beat.busy_for_s > 0.0:
                    w.busy_until_s = max(w.busy_until_s, now + beat.busy_for_s)

        return on_beat

    def _drop_probe(self, w: _Watched) -> None:
        if w.probe is not None and not w.probe.done():
            w.client.remove_pending_request(w.probe)
        w.probe = None

    def _send(self, w: _Watched, now: float) -> None:
        future = w.client.call_async(GetParameters.Request(names=[]))
        w.probe, w.sent_s = future, now
        instance = w.instance

        def answered(f: Any) -> None:
            t = time.monotonic()
            with self._lock:
                if f is not w.probe or w.instance != instance:
                    return
                self.answered += 1
                self.latency_max_s = max(self.latency_max_s, t - w.sent_s)
                w.ok_s, w.unanswered, w.probe = t, 0, None

        future.add_done_callback(answered)

    def _read_processes(self, now: float) -> None:
        """Read every child's ``/proc/PID/stat`` (its process made anew: its readings too)."""
        if self._pid_of is None:
            return
        for child in {w.child for w in self._watched}:
            pid = self._pid_of(child)
            watch = self._processes.get(child)
            if pid is None:
                self._processes.pop(child, None)
                continue
            if watch is None or watch.pid != pid:
                watch = self._processes[child] = ProcessWatch(pid, self.deaf_after_s)
            watch.add(read_proc(pid, now))

    def _judge_silent(self, w: _Watched, now: float) -> None:
        """A node that stopped beating, or was never heard: hung or busy, by its process (dead is the launcher's to
        see). One never heard is silent since the supervision began, and only judged hung (a node still starting
        uses CPU time)."""
        watch = self._processes.get(w.child)
        if watch is None:
            return
        silent = now - (max(w.heard_s, w.ok_s) if w.instance else self._started_s)
        verdict = judge(watch, silent_s=silent, bound_s=self.deaf_after_s)
        if verdict is None or verdict.kind in w.judged or HUNG in w.judged or DEAF in w.judged:
            return
        if not w.instance and verdict.kind != HUNG:
            return
        w.judged.add(verdict.kind)
        unanswered = w.unanswered + (w.probe is not None)
        self._verdicts.append(Verdict(w.child, w.node, w.beat, silent, unanswered, verdict))

    def _tick(self) -> None:
        now = time.monotonic()
        with self._lock:
            self._read_processes(now)
            for w in self._watched:
                if not w.instance or now - w.heard_s > ALIVE_TIMEOUT_S:
                    self._judge_silent(w, now)  # not heard yet, or not beating
                    continue
                if w.probe is not None and now - w.sent_s >= PROBE_RENEW * self.probe_period_s:
                    self._drop_probe(w)  # its answer may be one DDS lost: ask again, through a new client
                    w.unanswered += 1
                    self._node.destroy_client(w.client)
                    w.client = self._node.create_client(GetParameters, f"{w.node}/get_parameters")
                    self.renewed += 1
                if w.probe is None and w.client.service_is_ready():
                    self._send(w, now)
                silent = now - max(w.ok_s, w.busy_until_s)
                if not w.judged & {DEAF, HUNG} and silent > self.deaf_after_s:
                    w.judged.add(DEAF)
                    unanswered = w.unanswered + (w.probe is not None)
                    self._verdicts.append(Verdict(w.child, w.node, w.beat, now - w.ok_s, unanswered))

    def verdicts(self) -> list[Verdict]:
        """The deaf, hung and busy nodes found since the last call (each instance once per kind; none after it was
        found deaf or hung)."""
        with self._lock:
            out, self._verdicts = self._verdicts, []
        return out

    def say(self, line: str) -> None:
        """Publish ``line`` on :data:`EVENTS_TOPIC` (recorded into the bag of a campaign that runs)."""
        self._events.publish(String(data=line))

    def summary(self) -> str:
        """What the probes did, for the launcher's last line."""
        return (
            f"probes answered {self.answered}, the slowest in {self.latency_max_s * 1e3:.0f} ms, "
            f"clients made anew {self.renewed}"
        )

    def start(self) -> None:
        """Spin the probe node in a thread of its own."""
        self._started_s = time.monotonic()
        self._thread = threading.Thread(target=self._spin, daemon=True, name="supervisor")
        self._thread.start()

    def _spin(self) -> None:
        with contextlib.suppress(ExternalShutdownException, ShutdownException):
            self._executor.spin()

    def stop(self) -> None:
        """Stop probing (the node stays, the launcher's)."""
        self._timer.cancel()
        self._executor.shutdown(timeout_sec=1.0)
        if self._thread is not None:
            self._thread.join(2.0)

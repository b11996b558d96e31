# mypy: disallow-untyped-calls=False
"""What every node shares: QoS profiles, bounded waits, the worker-thread pattern, and the process entry point.

How the nodes stay responsive (and why the helpers here look as they do):

* Each process spins a ``SingleThreadedExecutor``: it only dispatches, so its latency stays low (with rclpy's
  ``MultiThreadedExecutor`` about one service response in a hundred came 100-500 ms late here).
* A service that takes long (an experiment, a sequence, a campaign) is an ``async`` callback that runs the work
  in a worker thread (:func:`threaded`) and awaits it; the executor keeps serving everything else meanwhile.
* The worker calls other services with ``call_async`` and waits on a ``threading.Event`` (:func:`call`), which
  the executor thread sets when the answer arrives. Never call :func:`call` from the executor's own thread.
* Every wait is bounded; a timeout is a :class:`~ift_ros.ros.errors.GraphError` naming what did not answer.
* A node that dies is noticed within about :data:`ALIVE_TIMEOUT_S`, not after DDS's 20 s participant lease: every
  node sends a heartbeat on ``~/alive`` naming its process instance (:func:`announce_alive`), and a caller
  (:class:`Peer`) gives up as soon as the instance it called stops beating, whatever the call's timeout. (DDS
  liveliness was tried first: Fast DDS miscounts it when a dead writer leaves discovery, 20 s after a restart.)
* No request can kill a node: :func:`threaded` and :func:`guarded` turn an unexpected exception in a service
  handler into a ``success: false`` answer (and an error in the log) instead of an executor crash.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Awaitable, Callable, Sequence
from typing import Any, TypeVar

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.callback_groups import CallbackGroup
from rclpy.client import Client
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from rclpy.utilities import try_shutdown
from std_msgs.msg import String

from ift_ros.errors import IftRosError
from ift_ros.ros.errors import GraphError

LATCHED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
"""Latched: a late subscriber gets the last message (controller params and realisation, the FRF)."""

STREAM = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""Traces and progress."""

TELEMETRY = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""Telemetry batches: a whole experiment's batches can leave at once (real_time_factor 0), so the writer keeps
enough history (1000 x ~32 kB) for a slower reliable reader, such as the recorder, to catch up without a loss."""

LOCKSTEP = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=16,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""The per-sample exchange of lockstep mode (one sample in flight; retransmitted on a lost reply)."""

ALIVE_PERIOD_S = 0.2
"""Heartbeat period of ``~/alive``, s."""

ALIVE_TIMEOUT_S = 1.5
"""A node whose heartbeat has not been heard for this long is taken as gone, s."""

ALIVE_SETTLE_S = 0.3
"""A newly heard instance (a restarted node) is called only this long after its first heartbeat, so that its
services are matched too (a request sent before its reader matched would be lost), s."""

ALIVE = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)
"""``~/alive``: heartbeats, best effort (a lost one is made up by the next)."""

ALIVE_TOPIC = "alive"

T = TypeVar("T")

PARENT_PID_ENV = "IFT_ROS_PARENT_PID"
"""Set by the launcher: a node process whose parent dies shuts itself down (no orphan survives a killed launcher)."""


def wait_for_service(client: Client, timeout_s: float, *, poll_s: float = 0.01) -> None:
    """Wait until ``client``'s server is discovered (rclpy's own wait polls every 0.25 s).

    Raises
    ------
    GraphError
        After ``timeout_s`` seconds.
    """
    deadline = time.monotonic() + timeout_s
    while not client.service_is_ready():
        if time.monotonic() > deadline or not client.context.ok():
            raise GraphError(f"service {client.service_name} is not available (waited {timeout_s:g} s)")
        time.sleep(poll_s)


INSTANCE = f"{os.getpid()}-{time.time_ns()}"
"""This process's instance id, carried by its heartbeats (a restarted node has another)."""


def announce_alive(node: Node) -> Any:
    """Send a heartbeat naming this process instance on ``~/alive`` every :data:`ALIVE_PERIOD_S`, from a thread of
    its own (so a busy executor does not look dead); peers holding a :class:`Peer` learn when it stops.

    Call it last in a node's constructor, after its services exist. Returns the publisher.
    """
    pub = node.create_publisher(String, f"~/{ALIVE_TOPIC}", ALIVE)
    beat = String(data=INSTANCE)
    context = node.context

    def run() -> None:
        while context.ok():
            try:
                pub.publish(beat)
            except Exception:  # the node or context is going away
                return
            time.sleep(ALIVE_PERIOD_S)

    threading.Thread(target=run, daemon=True, name=f"{node.get_name()}-alive").start()
    return pub


class Peer:
    """Whether the node ``name`` (e.g. ``"stage"``) is there, from the heartbeats on its ``~/alive``.

    Each process instance of that node is tracked apart: :meth:`current` is the one heard last, and
    :meth:`stale` says whether a given instance has stopped beating (it died; a restarted node is another
    instance). ``gone`` is true when no instance has been heard for :data:`ALIVE_TIMEOUT_S` after one was.
    Before any heartbeat was heard nothing is known: then only the caller's timeout applies.

    Parameters
    ----------
    node : rclpy.node.Node
        The node that watches (its executor delivers the heartbeats).
    name : str
        The watched node's name, relative (``stage``) or absolute (``/stage``).
    callback_group : CallbackGroup, optional
        For the subscription; the group of the clients that wait on this peer.
    """

    def __init__(self, node: Node, name: str, *, callback_group: CallbackGroup | None = None) -> None:
        self.name = name.strip("/")
        self._heard: dict[str, float] = {}
        self._first: dict[str, float] = {}
        self._latest = ""
        self._sub = node.create_subscription(
            String, f"{name}/{ALIVE_TOPIC}", self._on_beat, ALIVE, callback_group=callback_group
        )

    def _on_beat(self, m: String) -> None:
        now = time.monotonic()
        self._heard[m.data] = now
        self._first.setdefault(m.data, now)
        self._latest = m.data

    @property
    def known(self) -> bool:
        """True once any instance of the node was heard."""
        return bool(self._latest)

    def settled(self) -> bool:
        """True when an instance is beating and was first heard at least :data:`ALIVE_SETTLE_S` ago."""
        inst = self.current()
        return bool(inst) and time.monotonic() - self._first[inst] >= ALIVE_SETTLE_S

    def current(self) -> str:
        """The instance heard last if it is still beating, else ""."""
        return self._latest if self._latest and not self.stale(self._latest) else ""

    def stale(self, instance: str) -> bool:
        """True when ``instance`` was heard and has not been for :data:`ALIVE_TIMEOUT_S`."""
        t = self._heard.get(instance)
        return t is not None and time.monotonic() - t > ALIVE_TIMEOUT_S

    @property
    def alive(self) -> bool:
        """True while some instance of the node is beating."""
        return bool(self.current())

    @property
    def gone(self) -> bool:
        """True when the node was heard and no instance of it is beating now."""
        return bool(self._latest) and not self.current()

    def destroy(self, node: Node) -> None:
        """Stop watching (``node`` is the one passed to the constructor)."""
        node.destroy_subscription(self._sub)


PEER_POLL_S = 0.05


def wait_future(future: Future, timeout_s: float, what: str, *, peer: Peer | None = None) -> Any:
    """Block this thread until ``future`` is done (another executor thread completes it) and return its result.

    Raises
    ------
    GraphError
        After ``timeout_s`` seconds, at once when ``peer`` (the server) goes away, or if the future holds an
        exception.
    """
    done = threading.Event()
    future.add_done_callback(lambda _f: done.set())
    deadline = time.monotonic() + timeout_s
    instance = peer.current() if peer is not None else ""
    while not done.wait(min(PEER_POLL_S, max(deadline - time.monotonic(), 0.0))):
        if peer is not None and not instance:  # not heard when the call began: watch the first instance heard
            instance = peer.current()
        if peer is not None and (peer.gone or (instance and peer.stale(instance))):
            raise GraphError(f"{what}: /{peer.name} went away while the call was pending (its process ended)")
        if time.monotonic() >= deadline:
            raise GraphError(f"{what}: no answer within {timeout_s:g} s")
    exc = future.exception()
    if exc is not None:
        raise GraphError(f"{what}: {exc}") from exc
    result = future.result()
    if result is None:
        raise GraphError(f"{what}: empty answer (shutting down?)")
    return result


def call(
    client: Client,
    request: Any,
    timeout_s: float,
    *,
    discovery_timeout_s: float | None = None,
    peer: Peer | None = None,
) -> Any:
    """Call a service from inside a callback (or any thread but the executor's): bounded, never spinning.

    With ``peer`` (the serving node), a server known to be gone is not called at all, a just restarted one only once
    it has settled (:data:`ALIVE_SETTLE_S`), and one that dies while the call is pending ends the wait at once (DDS
    discovery alone would show a dead server for ~20 s, and a request sent to it would be lost).
    """
    discovery = timeout_s if discovery_timeout_s is None else discovery_timeout_s
    if peer is not None and peer.known:
        deadline = time.monotonic() + min(discovery, ALIVE_SETTLE_S + 0.5)
        while not peer.settled() and not peer.gone and time.monotonic() < deadline:
            time.sleep(0.01)
        if peer.gone:
            raise GraphError(
                f"call to {client.service_name}: /{peer.name} is gone (its process ended; not restarted yet)"
            )
    wait_for_service(client, discovery)
    future = client.call_async(request)
    try:
        return wait_future(future, timeout_s, f"call to {client.service_name}", peer=peer)
    except GraphError:
        client.remove_pending_request(future)
        raise


async def offload(node: Node, work: Callable[[], T]) -> T:
    """Run ``work()`` in a new worker thread and await its result (inside an ``async`` callback of ``node``).

    The worker wakes ``node``'s executor when it is done, so the awaiting callback resumes at once.
    """
    future: Future = Future()
    executor = node.executor

    def run() -> None:
        try:
            future.set_result(work())
        except BaseException as exc:  # handed to the awaiting callback
            future.set_exception(exc)
        finally:
            if executor is not None:
                executor.wake()

    threading.Thread(target=run, daemon=True, name=f"{node.get_name()}-worker").start()
    result: T = await future
    return result


def _internal_error(node: Node, handler: Callable[[Any, Any], Any], response: Any, exc: BaseException) -> Any:
    """Answer ``response`` with ``success: false`` naming an exception nobody expected (and log its traceback)."""
    name = getattr(handler, "__name__", "handler")
    node.get_logger().error(f"{name}: internal error {exc!r}\n{traceback.format_exc()}")
    if hasattr(response, "success"):
        response.success = False
    if hasattr(response, "message"):
        response.message = f"internal error in {node.get_name()}: {exc!r} (the node keeps serving)"
    return response


def guarded(node: Node, handler: Callable[[Any, Any], Any]) -> Callable[[Any, Any], Any]:
    """A service callback that runs ``handler(request, response)`` in the executor thread; an unexpected exception
    is answered ``success: false`` instead of ending the executor (and with it the node)."""

    def callback(request: Any, response: Any) -> Any:
        try:
            return handler(request, response)
        except Exception as exc:
            return _internal_error(node, handler, response, exc)

    return callback


def threaded(node: Node, handler: Callable[[Any, Any], Any]) -> Callable[[Any, Any], Awaitable[Any]]:
    """A service callback that runs the blocking ``handler(request, response)`` in a worker thread; an unexpected
    exception is answered ``success: false`` (see :func:`guarded`)."""

    async def callback(request: Any, response: Any) -> Any:
        try:
            return await offload(node, lambda: handler(request, response))
        except Exception as exc:
            return _internal_error(node, handler, response, exc)

    return callback


def declare_bounded(
    node: Node, name: str, default: float, description: str, lo: float, hi: float, *, read_only: bool = False
) -> Any:
    """Declare a number parameter with its description (units) and inclusive range ``[lo, hi]``, which rclpy
    enforces on every set: an integer range when ``default`` is an ``int``, a floating-point one otherwise.
    Returns the value in force (an override from the command line, or ``default``)."""
    d = ParameterDescriptor(description=description, read_only=read_only)
    if isinstance(default, int) and not isinstance(default, bool):
        d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
    else:
        d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
    return node.declare_parameter(name, default, d).value


def now_stamp(node: Node) -> Any:
    """The node clock's current time as a ``builtin_interfaces/Time``."""
    return node.get_clock().now().to_msg()


def _watch_parent(parent_pid: int, poll_s: float = 0.5) -> None:
    while True:
        time.sleep(poll_s)
        if os.getppid() != parent_pid:
            os.kill(os.getpid(), signal.SIGINT)  # rclpy's handler shuts the context down; main() then ends
            return


def start_parent_watchdog() -> None:
    """If started by the launcher, end this process with SIGINT when the launcher is gone."""
    pid = os.environ.get(PARENT_PID_ENV)
    if pid and pid.isdigit() and os.getppid() == int(pid):
        threading.Thread(target=_watch_parent, args=(int(pid),), daemon=True, name="parent-watchdog").start()


def run_nodes(factories: Sequence[Callable[[], Node]], args: Sequence[str] | None = None) -> int:
    """Entry point of a node process: init, build the nodes, spin them in one executor, shut down cleanly.

    rclpy's own handlers turn SIGINT and SIGTERM into a context shutdown, which ends ``spin``.

    Returns 0 on a normal shutdown (Ctrl-C, SIGTERM, the launcher's SIGINT) and 2 when a node cannot be built
    (bad scenario, bad parameter override); the reason is logged, not a traceback.
    """
    rclpy.init(args=list(args) if args is not None else sys.argv)
    start_parent_watchdog()
    nodes: list[Node] = []
    executor = SingleThreadedExecutor()
    code = 0
    try:
        for make in factories:
            nodes.append(make())
        for node in nodes:
            executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except IftRosError as exc:
        get_logger("ift_ros").error(f"cannot start: {exc}")
        code = 2
    finally:
        executor.shutdown(timeout_sec=2.0)
        for node in nodes:
            node.destroy_node()
        try_shutdown()
    return code

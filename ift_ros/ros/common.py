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
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from collections.abc import Awaitable, Callable, Sequence
from typing import Any, TypeVar

import rclpy
from rclpy.client import Client
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from rclpy.utilities import try_shutdown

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


def wait_future(future: Future, timeout_s: float, what: str) -> Any:
    """Block this thread until ``future`` is done (another executor thread completes it) and return its result.

    Raises
    ------
    GraphError
        After ``timeout_s`` seconds, or if the future holds an exception.
    """
    done = threading.Event()
    future.add_done_callback(lambda _f: done.set())
    if not done.wait(timeout_s):
        raise GraphError(f"{what}: no answer within {timeout_s:g} s")
    exc = future.exception()
    if exc is not None:
        raise GraphError(f"{what}: {exc}") from exc
    result = future.result()
    if result is None:
        raise GraphError(f"{what}: empty answer (shutting down?)")
    return result


def call(client: Client, request: Any, timeout_s: float, *, discovery_timeout_s: float | None = None) -> Any:
    """Call a service from inside a callback (or any thread but the executor's): bounded, never spinning."""
    wait_for_service(client, timeout_s if discovery_timeout_s is None else discovery_timeout_s)
    future = client.call_async(request)
    try:
        return wait_future(future, timeout_s, f"call to {client.service_name}")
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


def threaded(node: Node, handler: Callable[[Any, Any], Any]) -> Callable[[Any, Any], Awaitable[Any]]:
    """A service callback that runs the blocking ``handler(request, response)`` in a worker thread."""

    async def callback(request: Any, response: Any) -> Any:
        return await offload(node, lambda: handler(request, response))

    return callback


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

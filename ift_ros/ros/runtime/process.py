"""A node process: init, build the nodes, spin them in one executor, shut down cleanly; never outlive the launcher."""

from __future__ import annotations

import faulthandler
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence

import rclpy
from rclpy.context import Context
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.utilities import get_default_context, try_shutdown

from ift_ros.errors import IftRosError, is_interrupt
from ift_ros.ros.runtime.deaf import arm, block_deaf_signal
from ift_ros.ros.runtime.serve import shutdown_pool

SHUTDOWN_BOUND_S = 6.0
"""How long a node process may take to shut down once its spin has ended, s: past it, the stacks of its threads are
written to stderr (what held it up) and the process exits with code 1. Below the launcher's escalation to SIGKILL
(twice its ``stop_timeout_s``), so the stacks reach its log."""

DUMP_SIGNAL = signal.SIGUSR1
"""``kill -USR1 PID`` writes the stacks of every thread of a node process (or the launcher) to its stderr, and it
goes on: for a process that looks stuck (the tests send it before they kill a graph that did not stop)."""

WAKE_POLL_S = 0.1
"""How often a node process looks whether its context was shut down without its executor being woken, s
(:class:`ShutdownWaker`): the longest a SIGINT or SIGTERM can wait to end the spin."""

PARENT_PID_ENV = "IFT_ROS_PARENT_PID"
"""Set by the launcher: a node process whose parent dies shuts itself down (no orphan survives a killed launcher)."""


def _watch_parent(parent_pid: int, poll_s: float = 0.5) -> None:
    while True:
        time.sleep(poll_s)
        if os.getppid() != parent_pid:
            os.kill(os.getpid(), signal.SIGINT)  # rclpy's handler shuts the context down; main() then ends
            return


def start_parent_watchdog() -> None:
    """If started by the launcher, end this process with SIGINT when the launcher is gone; if the launcher is gone
    already (it died while this process started, which then belongs to init), end it now.

    Raises
    ------
    SystemExit
        The orphan's end, naming the launcher's pid (a stage left so would run unmanaged, unconfigured, and answer
        another graph's requests on a domain the tests hand out again).
    """
    pid = os.environ.get(PARENT_PID_ENV)
    if not (pid and pid.isdigit()):
        return
    if os.getppid() == int(pid):
        threading.Thread(target=_watch_parent, args=(int(pid),), daemon=True, name="parent-watchdog").start()
    elif not _alive(int(pid)):
        raise SystemExit(f"the process that started this one ({PARENT_PID_ENV}={pid}) is gone: not starting")


def _alive(pid: int) -> bool:
    """Whether a process ``pid`` exists (signal 0)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class ShutdownWaker:
    """Wakes ``executor`` once ``context`` is shut down, which rclpy's own signal handling can leave asleep.

    rclpy turns SIGINT and SIGTERM into two steps on a thread of its own: it triggers the executors' guard
    conditions, then shuts the contexts down, and nothing wakes an executor at the second step. An executor that
    wakes at the first, finds its context still up and waits again sleeps through the shutdown: the signal is lost.
    Python's own KeyboardInterrupt covers SIGINT only where its handler is installed (not in a process started with
    SIGINT ignored, such as a shell's background job) and never covers SIGTERM; this thread covers both, looking
    every ``poll_s``.
    """

    def __init__(self, executor: Executor, context: Context, poll_s: float = WAKE_POLL_S) -> None:
        self._executor, self._context, self._poll_s = executor, context, poll_s
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._watch, daemon=True, name="shutdown-waker")
        self._thread.start()

    def _watch(self) -> None:
        while not self._done.wait(self._poll_s):
            if not self._context.ok():
                self._executor.wake()
                return

    def stop(self) -> None:
        """End the watch (before the executor is shut down, so it never wakes one that is gone)."""
        self._done.set()
        self._thread.join()


def dump_stacks_on_signal() -> None:
    """``kill -USR1`` this process to get its threads' stacks on stderr (:data:`DUMP_SIGNAL`)."""
    faulthandler.register(DUMP_SIGNAL, all_threads=True, chain=False)


def bound_exit(bound_s: float) -> None:
    """From now on, the process has ``bound_s`` to end: then its threads' stacks go to stderr and it exits with
    code 1. faulthandler's watchdog is a C thread: it fires even when Python code no longer runs (a thread pool
    joined at exit, a lock that is never released)."""
    faulthandler.dump_traceback_later(bound_s, exit=True)


def cancel_bound_exit() -> None:
    """The step that :func:`bound_exit` bounded has ended in time: no exit."""
    faulthandler.cancel_dump_traceback_later()


def run_nodes(
    factories: Sequence[Callable[[], Node]],
    args: Sequence[str] | None = None,
    *,
    shutdown_bound_s: float = SHUTDOWN_BOUND_S,
) -> int:
    """Entry point of a node process: init, build the nodes, spin them in one executor, shut down cleanly.

    rclpy's own handlers turn SIGINT and SIGTERM into a context shutdown, which ends ``spin`` (:class:`ShutdownWaker`
    makes sure it does). The shutdown that follows is bounded by ``shutdown_bound_s`` (:func:`bound_exit`);
    ``kill -USR1`` dumps the threads' stacks at any time (:func:`dump_stacks_on_signal`). In tests, ``kill -USR2`` can
    make the process deaf (:mod:`~ift_ros.ros.runtime.deaf`).

    Returns 0 on a normal shutdown (Ctrl-C, SIGTERM, the launcher's SIGINT) and 2 when a node cannot be built
    (bad scenario, bad parameter override); the reason is logged, not a traceback.
    """
    block_deaf_signal()  # tests only (IFT_ROS_TEST_DEAF_SIGNAL): before rclpy starts its threads
    rclpy.init(args=list(args) if args is not None else sys.argv)
    start_parent_watchdog()
    dump_stacks_on_signal()
    nodes: list[Node] = []
    executor = SingleThreadedExecutor()
    code = 0
    try:
        for make in factories:
            nodes.append(make())
        for node in nodes:
            executor.add_node(node)
        if nodes:
            arm(nodes[0])
        waker = ShutdownWaker(executor, get_default_context())
        try:
            executor.spin()
        finally:
            waker.stop()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except IftRosError as exc:
        get_logger("ift_ros").error(f"cannot start: {exc}")
        code = 2
    except Exception as exc:
        if not is_interrupt(exc):  # a Ctrl-C that rclpy's C++ layer turned into another error is a Ctrl-C
            raise
    finally:
        bound_exit(shutdown_bound_s)
        executor.shutdown(timeout_sec=2.0)
        for node in nodes:
            shutdown_pool(node)
            node.destroy_node()
        try_shutdown()
    return code

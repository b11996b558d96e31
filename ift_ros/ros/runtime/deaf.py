"""A test-only switch that makes a node process deaf: its executor stops taking requests, its heartbeats go on.

This is what a node looks like after the Fast DDS deadlock of ``docs/fastdds_deadlock.md`` (it answers no call
while its peers still hear it beat), made on demand so that recovery from it is tested every run. A node process
started with ``IFT_ROS_TEST_DEAF_SIGNAL=1`` in its environment (:data:`DEAF_ENV`) turns deaf when it receives
``SIGUSR2`` (:data:`DEAF_SIGNAL`): a thread waiting for that signal triggers a guard condition whose callback
blocks the executor thread for good. The worker threads and the heartbeat thread go on. Without the variable
nothing is installed, and ``SIGUSR2`` keeps its default action.

The signal is taken through Python's wakeup file descriptor (:func:`block_deaf_signal`, in the main thread, before
rclpy starts): the C-level handler writes the signal's number into a pipe at once, whichever thread it lands on, and
a thread reading the pipe acts. A Python-level handler alone would run only when the main thread next returns from
its wait in the executor, which it need not do; and blocking the signal does not reach the threads NumPy's BLAS
starts at import.
"""

from __future__ import annotations

import os
import signal
import threading

from rclpy.node import Node

DEAF_ENV = "IFT_ROS_TEST_DEAF_SIGNAL"
"""``1`` in a node process's environment arms the switch (tests only)."""

DEAF_SIGNAL = signal.SIGUSR2
"""``kill -USR2 PID`` makes an armed node process deaf."""

DEAF_LINE = "deaf (test switch): the executor takes no more requests"
"""What the process logs when it turns deaf."""


def armed() -> bool:
    """Whether this process was started with the switch (:data:`DEAF_ENV`)."""
    return os.environ.get(DEAF_ENV, "") == "1"


_PIPE: tuple[int, int] | None = None


def block_deaf_signal() -> None:
    """With the switch armed, route :data:`DEAF_SIGNAL` to a pipe that :func:`arm`'s thread reads (call it in the
    main thread, first); nothing otherwise."""
    global _PIPE
    if not armed() or _PIPE is not None:
        return
    r, w = os.pipe()
    os.set_blocking(w, False)
    signal.signal(DEAF_SIGNAL, lambda *_: None)  # a handler, so that the signal is not fatal and is written to w
    signal.set_wakeup_fd(w)
    _PIPE = (r, w)


def arm(node: Node) -> None:
    """With the switch armed, make ``node``'s executor deaf once :data:`DEAF_SIGNAL` arrives (``node`` spun by the
    executor to block: in a process of several nodes one blocks them all); nothing otherwise."""
    if not armed() or _PIPE is None:
        return
    forever = threading.Event()
    logger = node.get_logger()

    def block() -> None:
        logger.warning(DEAF_LINE)
        forever.wait()

    guard = node.create_guard_condition(block)
    r = _PIPE[0]

    def wait() -> None:
        while DEAF_SIGNAL.value not in os.read(r, 64):  # the numbers of the signals caught since the last read
            pass
        guard.trigger()

    threading.Thread(target=wait, daemon=True, name="deaf-switch").start()

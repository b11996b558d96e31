"""A test-only switch that makes a node process deaf: its executor stops taking requests, its heartbeats go on.

This is what a node looks like after the Fast DDS deadlock of ``docs/fastdds_deadlock.md`` (it answers no call
while its peers still hear it beat), made on demand so that recovery from it is tested every run. A node process
started with ``IFT_ROS_TEST_DEAF_SIGNAL=1`` in its environment (:data:`DEAF_ENV`) turns deaf when it receives
``SIGUSR2`` (:data:`DEAF_SIGNAL`): a thread waiting for that signal triggers a guard condition whose callback
blocks the executor thread for good. The worker threads and the heartbeat thread go on. Without the variable
nothing is installed, and ``SIGUSR2`` keeps its default action.

The signal is blocked in every thread of the process (:func:`block_deaf_signal`, before rclpy starts its threads)
and taken by one thread with ``sigwait``: a Python-level handler would run only when the main thread next returns
from its wait in the executor, which it need not do.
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


def block_deaf_signal() -> None:
    """With the switch armed, block :data:`DEAF_SIGNAL` in the calling thread and so in every thread it starts
    (call it first, before ``rclpy.init``); nothing otherwise."""
    if armed():
        signal.pthread_sigmask(signal.SIG_BLOCK, {DEAF_SIGNAL})


def arm(node: Node) -> None:
    """With the switch armed, make ``node``'s executor deaf once :data:`DEAF_SIGNAL` arrives (``node`` spun by the
    executor to block: in a process of several nodes one blocks them all); nothing otherwise."""
    if not armed():
        return
    forever = threading.Event()
    logger = node.get_logger()

    def block() -> None:
        logger.warning(DEAF_LINE)
        forever.wait()

    guard = node.create_guard_condition(block)

    def wait() -> None:
        signal.sigwait({DEAF_SIGNAL})
        guard.trigger()

    threading.Thread(target=wait, daemon=True, name="deaf-switch").start()

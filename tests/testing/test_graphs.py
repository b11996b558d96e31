"""InProcessGraph closes while one of its nodes' callbacks runs: the callback ends, the spin thread ends, and only
then does the executor shut down (rclpy 7.1.6's ``Executor.shutdown`` destroys the guard condition that a handler in
flight still triggers)."""

from __future__ import annotations

import threading
import time
from typing import Any

import pytest

pytestmark = pytest.mark.ros


def test_closing_while_a_callback_runs_lets_it_finish_and_the_spin_thread_end_cleanly(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from rclpy.node import Node

    from ift_ros.testing.domains import fresh_domain_id
    from ift_ros.testing.graphs import InProcessGraph

    started, finished = threading.Event(), threading.Event()
    raised: list[Any] = []
    monkeypatch.setattr(threading, "excepthook", raised.append)

    class Busy(Node):
        def __init__(self, **kwargs: Any) -> None:
            super().__init__("busy", **kwargs)
            self.create_timer(0.01, self.work)

        def work(self) -> None:
            if started.is_set():
                return
            started.set()
            time.sleep(0.5)  # still running when the graph is closed
            finished.set()

    g = InProcessGraph(fresh_domain_id(), [Busy])
    spinning_at_shutdown: list[bool] = []
    shutdown = g.executor.shutdown

    def watched_shutdown(*args: Any, **kwargs: Any) -> bool:
        spinning_at_shutdown.append(g._thread.is_alive())
        return shutdown(*args, **kwargs)

    monkeypatch.setattr(g.executor, "shutdown", watched_shutdown)
    assert started.wait(10.0)
    g.close()
    assert finished.is_set()  # close waited for it
    assert spinning_at_shutdown == [False]
    assert raised == [], [r.exc_value for r in raised]

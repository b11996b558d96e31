"""A stop asked for by SIGINT or SIGTERM, safe to set from a signal handler; light enough to import first.

``scripts/launch.py`` installs it before it imports anything else: a Ctrl-C while the launcher still imports or
starts its nodes is kept and acted on once it can be, instead of raising ``KeyboardInterrupt`` in the middle of an
import (where a library's bare ``except:`` may swallow it, leaving a launcher that runs on after its Ctrl-C).
"""

from __future__ import annotations

import signal
import time
from collections.abc import Callable
from typing import Any

STOP_POLL_S = 0.02
"""How often the launcher's waits look at a stop request (:class:`StopRequest`), s."""


class StopRequest:
    """A stop asked for by SIGINT or SIGTERM: a plain flag that the signal handler sets.

    Why not a ``threading.Event``: its ``set`` takes a lock, and Python's signal documentation warns that locks in
    a signal handler can deadlock. The handler runs in the main thread, which may hold that very lock inside
    ``Event.wait``; the launcher then hangs without stopping its nodes. Waits here sleep in short slices
    (:data:`STOP_POLL_S`) and look at the flag, so the handler takes no lock.
    """

    def __init__(self) -> None:
        self._set = False

    def set(self) -> None:
        """Ask for the stop (safe in a signal handler: one assignment, no lock)."""
        self._set = True

    def is_set(self) -> bool:
        return self._set

    def wait(self, timeout_s: float) -> bool:
        """Sleep until the stop is asked for or ``timeout_s`` has passed; returns whether it was asked for."""
        deadline = time.monotonic() + timeout_s
        while not self._set:
            left = deadline - time.monotonic()
            if left <= 0.0:
                return False
            time.sleep(min(left, STOP_POLL_S))
        return True


STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def on_stop_signals(stop: StopRequest) -> Callable[[], None]:
    """Make SIGINT and SIGTERM set ``stop`` (in the main thread); returns a function that puts the previous
    handlers back."""
    previous: dict[int, Any] = {s: signal.signal(s, lambda *_: stop.set()) for s in STOP_SIGNALS}

    def restore() -> None:
        for s, h in previous.items():
            signal.signal(s, h)

    return restore

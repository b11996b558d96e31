"""Libraries a node's first request needs, imported in the background once the node is up.

A node module imports no heavy library (its start stays light: ``tests/ros/nodes/test_start_up_imports.py``), so
the first request that needs one would pay its import: about 1 s of CPU for ``scipy.signal`` on an idle 2-core
machine, several seconds on a loaded one. The controller's gate needs it on the first set a campaign applies, an
answer the tuner waits for within ``apply_timeout_s`` (10 s). :func:`start_preload` imports such libraries in a
daemon thread after the node is built, while the node already answers; a request that needs one meanwhile waits on
Python's import lock, as it would have imported it itself.
"""

from __future__ import annotations

import importlib
import threading
from collections.abc import Sequence


def start_preload(modules: Sequence[str]) -> threading.Thread:
    """Import ``modules`` (dotted names) in a daemon thread; returns the thread (started).

    An import that fails is left for the request that needs the module to raise, where it is reported.
    """

    def run() -> None:
        for name in modules:
            try:
                importlib.import_module(name)
            except Exception:  # the request that needs it raises it where it is reported
                continue

    thread = threading.Thread(target=run, daemon=True, name="preload")
    thread.start()
    return thread

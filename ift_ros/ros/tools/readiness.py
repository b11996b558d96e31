"""When a launched graph counts as ready, and what is said of its peers: the started nodes' services visible from
the launcher's probe node, the managed nodes brought from unconfigured to active, and the peers started elsewhere
named while they are missing and when they come or go."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

from ift_ros.ros.names import qualified
from ift_ros.ros.tools.stop_request import StopRequest

LIFECYCLE_BRING_UP = ("configure", "activate")
"""The transitions that bring a managed node from unconfigured to active (``lifecycle_msgs/msg/Transition`` labels)."""
LIFECYCLE_CALL_S = 30.0
"""Bound of one lifecycle transition call (a configure builds the testbed), s."""

READY_LINE = "graph ready in"
PEERS_LINE = "peers up:"
PEER_REPORT_S = 5.0
"""While peers are missing, the launcher names them this often, s."""


def wait_for_services(
    node: Any,
    services: Sequence[str],
    *,
    dead: Callable[[], list[str]],
    timeout_s: float,
    started_s: float,
    cancel: StopRequest | threading.Event | None = None,
) -> None:
    """Wait until every one of ``services`` (full names) is visible from ``node``, at most ``timeout_s`` from
    ``started_s`` (monotonic, s).

    Raises
    ------
    RuntimeError
        If a child dies first (``dead()`` names it), the services are not all visible in time, or ``cancel`` is set
        meanwhile (Ctrl-C while the nodes wait for a discovery that does not come).
    """
    while True:
        seen = {name for name, _ in node.get_service_names_and_types()}
        missing = [s for s in services if s not in seen]
        if not missing:
            return
        if dead():
            raise RuntimeError(f"{', '.join(dead())} exited during start-up")
        if time.monotonic() - started_s > timeout_s:
            raise RuntimeError(f"graph not ready after {timeout_s:g} s; missing {missing}")
        if cancel is not None and cancel.wait(0.02):
            raise RuntimeError(f"stopped during start-up; missing {missing}")
        time.sleep(0.0 if cancel is not None else 0.02)


def bring_up(node: Any, full_name: str, say: Callable[[str], None]) -> None:
    """Take the managed node ``full_name`` from unconfigured to active through its ``change_state`` service, called
    from ``node``; says how long it took.

    Raises
    ------
    RuntimeError
        If a transition is refused or not answered within :data:`LIFECYCLE_CALL_S`.
    """
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState
    from rclpy.executors import SingleThreadedExecutor

    client = node.create_client(ChangeState, f"{full_name}/change_state")
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    t0 = time.monotonic()
    try:
        if not client.wait_for_service(timeout_sec=LIFECYCLE_CALL_S):
            raise RuntimeError(f"{full_name}/change_state not available")
        for label in LIFECYCLE_BRING_UP:
            future = client.call_async(ChangeState.Request(transition=Transition(label=label)))
            executor.spin_until_future_complete(future, timeout_sec=LIFECYCLE_CALL_S)
            if not future.done():
                raise RuntimeError(f"{full_name}: {label} not answered within {LIFECYCLE_CALL_S:g} s")
            if not future.result().success:
                raise RuntimeError(f"{full_name}: {label} refused (see its log)")
    finally:
        executor.remove_node(node)
        executor.shutdown(timeout_sec=1.0)
        node.destroy_client(client)
    say(f"{full_name}: {', '.join(LIFECYCLE_BRING_UP)}: active in {1e3 * (time.monotonic() - t0):.0f} ms")


def missing_peers(node: Any, peers: Sequence[str]) -> list[str]:
    """The ``peers`` (full names) not on the graph as ``node`` sees it now."""
    seen = {qualified(ns, name) for name, ns in node.get_node_names_and_namespaces()}
    return [p for p in peers if p not in seen]


class PeerReport:
    """What a launcher says of its peers (full names) as it checks which are missing.

    The first check names the missing ones; later ones say which came and which went, name the missing ones again
    every :data:`PEER_REPORT_S` (and whenever one went), and say :data:`PEERS_LINE` once all are up.

    Parameters
    ----------
    peers : sequence of str
    say : callable
        ``say(line)``: one line of the launcher's log.
    """

    def __init__(self, peers: Sequence[str], say: Callable[[str], None]) -> None:
        self.peers = tuple(peers)
        self._say = say
        self._missing: list[str] = []
        self._checked = False
        self._told_s = 0.0

    def update(self, missing: list[str], *, now_s: float, started_s: float) -> None:
        """Say what changed since the last check, ``missing`` the peers missing now; ``now_s`` and ``started_s`` (when
        the launcher started its children) monotonic, s."""
        came = [p for p in self._missing if p not in missing]
        went = [p for p in missing if p not in self._missing]
        if self._checked and came and missing:  # all up: said once below
            self._say(f"peer{'s' if len(came) > 1 else ''} {', '.join(came)} up")
        if self._checked and went:
            self._say(f"peer{'s' if len(went) > 1 else ''} {', '.join(went)} gone")
        if missing and (not self._checked or went or now_s - self._told_s >= PEER_REPORT_S):
            self._say(f"waiting for peers: {', '.join(missing)} missing (started by another launcher)")
            self._told_s = now_s
        if not missing and (self._missing or not self._checked):
            self._say(f"{PEERS_LINE} {', '.join(self.peers)} ({now_s - started_s:.2f} s after start)")
        self._missing, self._checked = missing, True

"""A client's wait for the graph's stage to be active (``stage/get_state``, ``stage/transition_event``) before it
sends a campaign: a graph just launched activates its stage last, and the tuner refuses a campaign while its stage
is not active."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, Protocol

from ift_ros.ros.errors import GraphError
from ift_ros.ros.names import qualified
from ift_ros.ros.runtime import Peer

STAGE_VISIBLE_S = 5.0
"""How long the client looks for the stage's ``get_state`` once the tuner's action is there (s): on one host a
graph's services appear within a second of each other; a stage on another host behind discovery this client does
not share stays unseen, and the tuner, which sees it, judges it before it claims anything."""

STAGE_RECHECK_S = 0.5
"""While the stage is not active, how often its state is asked for again, s (a ``stage/transition_event`` to active
ends the wait at once; the event sent before this client's reader matched is lost, the next ask finds it)."""


class StageLink(Protocol):
    """What the wait needs of a client (:class:`~ift_ros.ros.tools.client.GraphClient`)."""

    node: Any
    namespace: str

    def call(
        self,
        srv_type: Any,
        name: str,
        request: Any,
        timeout_s: float,
        *,
        discovery_timeout_s: float = 30.0,
        peer: Peer | None = None,
    ) -> Any: ...

    def spin_until(self, done: Callable[[], bool], timeout_s: float) -> bool: ...


def wait_for_stage(client: StageLink, timeout_s: float) -> float:
    """Wait until the stage's lifecycle state is ``active``; returns how long it waited, s (see
    :meth:`GraphClient.wait_for_stage <ift_ros.ros.tools.client.GraphClient.wait_for_stage>`).

    Raises
    ------
    GraphError
        If the stage, once seen, is not active within ``timeout_s``, naming its state.
    """
    from lifecycle_msgs.msg import TransitionEvent
    from lifecycle_msgs.srv import GetState

    t0 = time.monotonic()
    deadline = t0 + timeout_s
    activated: list[bool] = []
    told = False  # the log says once that this client waits

    def on_event(m: TransitionEvent) -> None:
        if m.goal_state.label == "active":
            activated.append(True)

    sub = client.node.create_subscription(TransitionEvent, "stage/transition_event", on_event, 10)
    stage = qualified(client.namespace, "stage")
    try:
        while True:
            left = max(deadline - time.monotonic(), 0.0)
            try:
                ans = client.call(
                    GetState,
                    "stage/get_state",
                    GetState.Request(),
                    max(left, 1.0),
                    discovery_timeout_s=left if told else min(left, STAGE_VISIBLE_S),
                )
            except GraphError:
                if told:
                    raise
                client.node.get_logger().info(
                    f"{stage} is not visible from here within {STAGE_VISIBLE_S:g} s: the tuner judges its state"
                )
                return time.monotonic() - t0
            state = str(ans.current_state.label)
            if state == "active":
                return time.monotonic() - t0
            left = deadline - time.monotonic()
            if not told:
                client.node.get_logger().info(f"{stage} is {state}: waiting for it to be active ({left:.1f} s left)")
                told = True
            if left <= 0.0:
                raise GraphError(
                    f"{stage} is {state}, not active, after {timeout_s:g} s (a launcher activates it once the "
                    f"graph is up; else `ros2 lifecycle set {stage} activate`)"
                )
            client.spin_until(lambda: bool(activated), min(STAGE_RECHECK_S, left))
            activated.clear()
    finally:
        client.node.destroy_subscription(sub)

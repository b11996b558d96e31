"""An accepted ``/tuner/campaign`` goal followed from a client: its result waited for (asked for again when late)
and its cancel (sent again when its answer is late), every wait bounded and spun in the calling thread."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, Protocol

from action_msgs.msg import GoalStatus

from ift_ros.ros.runtime import Peer
from ift_ros.ros.runtime.peer_watch import PeerWatch

ENDED_STATUSES = (GoalStatus.STATUS_SUCCEEDED, GoalStatus.STATUS_ABORTED, GoalStatus.STATUS_CANCELED)

RESULT_RETRY_S = 1.0
"""A goal whose status says it ended and whose result has not come this long after is asked for its result again,
s (the action server keeps results; DDS here lost service answers between live nodes, see
:mod:`ift_ros.ros.runtime.serve`). Also how long a goal's or a cancel's answer is waited for before the action's
status topic is asked instead (a goal it lists was accepted; a cancel is sent again until the status shows it)."""


class GoalLink(Protocol):
    """What a goal needs of its client (:class:`~ift_ros.ros.tools.client.GraphClient`): its node and its waits."""

    node: Any

    def spin_until(self, done: Callable[[], bool], timeout_s: float) -> bool: ...

    def wait_for(
        self, future: Any, timeout_s: float, *, what: str = "the answer", watch: PeerWatch | None = None
    ) -> bool: ...


class CampaignGoal:
    """An accepted ``/tuner/campaign`` goal: wait for its result, or cancel it (bounded waits, in this thread)."""

    def __init__(self, client: GoalLink, handle: Any, tuner: Peer, watch: PeerWatch) -> None:
        self._client = client
        self._handle = handle
        self._result = handle.get_result_async()
        self.tuner = tuner
        self._watch = watch  # one watch over every slice of the wait: the instance that runs the goal
        self._ended_at: float | None = None  # when the goal's status said it ended, with no result here yet
        self.result_requests = 1
        """``get_result`` requests sent (more than one: an answer was late or lost, see :meth:`wait`)."""
        self.cancel_requests = 0
        """Cancel requests sent (more than one: an answer was late or lost, see :meth:`cancel`)."""

    @property
    def done(self) -> bool:
        return bool(self._result.done())

    def wait(self, timeout_s: float) -> Any | None:
        """Spin until the result is there or ``timeout_s``; returns it (``ift_ros_msgs/action/Tune`` result) or None.

        Called in slices until it returns the result: when the goal's status has said it ended for
        :data:`RESULT_RETRY_S` and no result came, the result is asked for again.

        Raises
        ------
        GraphError
            If the tuner dies meanwhile ("/tuner went away").
        """
        if self._client.wait_for(self._result, timeout_s, what="campaign /tuner/campaign", watch=self._watch):
            return self._result.result().result
        if self._handle.status in ENDED_STATUSES:  # ended, but its result is late or lost (DDS here loses answers)
            now = time.monotonic()
            self._ended_at = self._ended_at or now
            if now - self._ended_at >= RESULT_RETRY_S:  # ask again: the action server keeps the result
                self._result = self._handle.get_result_async()
                self.result_requests += 1
                self._ended_at = now
        return None

    def cancel(self, timeout_s: float = 10.0) -> bool:
        """Ask the tuner to cancel; returns whether it accepted (it stops once the call in flight has ended).

        A cancel whose answer has not come within :data:`RESULT_RETRY_S` is sent again (cancelling twice is
        harmless), until it is answered or the goal's status shows it canceling or ended."""
        deadline = time.monotonic() + timeout_s
        shown = (GoalStatus.STATUS_CANCELING, *ENDED_STATUSES)
        while time.monotonic() < deadline:
            fut = self._handle.cancel_goal_async()
            self.cancel_requests += 1
            wait = min(RESULT_RETRY_S, max(deadline - time.monotonic(), 0.0))

            def over(f: Any = fut) -> bool:
                return bool(f.done()) or self._handle.status in shown

            if self._client.spin_until(over, wait):
                if fut.done():
                    return bool(fut.result().goals_canceling) or self._handle.status in shown
                return True
        return False

    def close(self) -> None:
        self.tuner.destroy(self._client.node)

"""A campaign sent from a client to the ``/tuner/campaign`` action: the action found, the stage waited for, the goal
sent, and its answer waited for; an answer lost on the way (DDS here loses answers) is made up from the action's
status topic (accepted) or the tuner's heartbeat (rejected)."""

from __future__ import annotations

import time
import uuid
import weakref
from collections.abc import Callable, Sequence
from typing import Any, Protocol

from action_msgs.msg import GoalStatus, GoalStatusArray
from ift_ros_msgs.msg import TuningProgress
from ift_ros_msgs.srv import Tune
from rclpy.qos import qos_profile_action_status_default
from unique_identifier_msgs.msg import UUID  # type: ignore[import-untyped]

from ift_ros.ros import convert
from ift_ros.ros.errors import GraphError
from ift_ros.ros.names import qualified
from ift_ros.ros.runtime import Peer
from ift_ros.ros.runtime.liveness import IDLE
from ift_ros.ros.runtime.peer_watch import PeerWatch
from ift_ros.ros.tools.campaign_goal import RESULT_RETRY_S, CampaignGoal, GoalLink

STATUS_TOPIC = "tuner/campaign/_action/status"
"""The campaign action's goal statuses (latched, published by the server on every change)."""


class CampaignLink(GoalLink, Protocol):
    """What a campaign's sending needs of its client (:class:`~ift_ros.ros.tools.client.GraphClient`)."""

    namespace: str
    domain_id: int

    def wait_for_stage(self, timeout_s: float) -> float: ...


class CampaignSender:
    """Sends campaigns to the ``/tuner/campaign`` action of ``client``'s graph (one action client, made on the first
    campaign and kept)."""

    def __init__(self, client: CampaignLink) -> None:
        self._client = client
        self._action: Any = None
        self.goal_answers_lost = 0
        """Campaign goals whose answer did not come, found accepted from the action's status or rejected."""

    def send(
        self,
        request: Tune.Request,
        *,
        on_feedback: Callable[[TuningProgress], None] | None = None,
        discovery_timeout_s: float = 30.0,
        timeout_s: float = 10.0,
        needs_stage: bool = True,
    ) -> CampaignGoal:
        """:meth:`GraphClient.send_campaign <ift_ros.ros.tools.client.GraphClient.send_campaign>` (the same
        arguments, the same errors)."""
        from ift_ros_msgs.action import Tune as TuneAction
        from rclpy.action.client import ActionClient

        client = self._client
        t0 = time.monotonic()
        goal = convert.copy_fields(request, TuneAction.Goal())
        action = self._action
        if action is None:
            action = self._action = ActionClient(client.node, TuneAction, "tuner/campaign")
        if not client.spin_until(action.server_is_ready, discovery_timeout_s):
            raise GraphError(
                f"action {qualified(client.namespace, 'tuner/campaign')} not found on domain {client.domain_id} "
                f"within {discovery_timeout_s:g} s"
            )
        if needs_stage:  # a graph still coming up activates its stage last
            client.wait_for_stage(max(discovery_timeout_s - (time.monotonic() - t0), 0.0))

        def feedback(m: Any) -> None:
            if on_feedback is not None:
                on_feedback(m.feedback.progress)

        # the tuner instance the goal goes to, known before it is sent: if it dies and the launcher restarts it,
        # the wait for the result must end, not follow the new instance (which knows nothing of this goal)
        tuner = Peer(client.node, "tuner")
        statuses: dict[bytes, int] = {}
        heard: list[bool] = []  # whether a status message came (the latched one, or one since): the topic works

        def on_status(m: GoalStatusArray) -> None:
            heard[:] = [True]
            for st in m.status_list:
                statuses[bytes(st.goal_info.goal_id.uuid)] = int(st.status)

        status_sub = client.node.create_subscription(
            GoalStatusArray, qualified(client.namespace, STATUS_TOPIC), on_status, qos_profile_action_status_default
        )
        try:
            client.spin_until(lambda: tuner.known, min(timeout_s, 5.0))
            watch = PeerWatch(tuner)
            goal_id = UUID(uuid=list(uuid.uuid4().bytes))
            key = bytes(goal_id.uuid)
            busy = tuner.beat.state if tuner.beat.state != IDLE else ""  # the tuner must reject the goal
            sent = action.send_goal_async(goal, feedback_callback=feedback, goal_uuid=goal_id)
            handle = self._goal_answer(
                action, sent, goal_id, lambda: statuses.get(key, 0), tuner, timeout_s, busy=busy, heard=heard
            )
        except BaseException:
            tuner.destroy(client.node)
            raise
        finally:
            client.node.destroy_subscription(status_sub)
        if not handle.accepted:
            tuner.destroy(client.node)
            raise GraphError(
                "the tuner rejected the campaign: one is running (one at a time; "
                "`ros2 service call /tuner/cancel std_srvs/srv/Trigger` cancels it)"
            )
        return CampaignGoal(client, handle, tuner, watch)

    def _goal_answer(
        self,
        action: Any,
        sent: Any,
        goal_id: Any,
        status: Callable[[], int],
        tuner: Peer,
        timeout_s: float,
        *,
        busy: str = "",
        heard: Sequence[bool] = (),
    ) -> Any:
        """The goal handle of ``sent`` (a goal request): its answer, or, when that is late by
        :data:`~ift_ros.ros.tools.campaign_goal.RESULT_RETRY_S`, a handle made from the action's status topic once
        it lists the goal (the goal was accepted and its answer lost on the way: DDS here loses answers).

        A rejection's answer can be lost too, and a rejected goal is never listed. When the tuner said it was in
        ``busy`` (a campaign) as the goal was sent, and twice ``RESULT_RETRY_S`` later the status topic
        (``heard`` from: its latched message or a newer one) still does not list the goal while the tuner still
        says it is busy, the goal was rejected: one campaign at a time."""
        client = self._client
        deadline = time.monotonic() + timeout_s
        late_at = time.monotonic() + RESULT_RETRY_S
        what = qualified(client.namespace, "tuner/campaign")
        while not sent.done():
            if time.monotonic() >= deadline:
                state = tuner.beat.state
                busy = f" (the tuner says it is in {state}: it would reject the goal)" if state != IDLE else ""
                raise GraphError(f"{what} did not answer the goal within {timeout_s:g} s{busy}")
            client.spin_until(sent.done, min(0.1, max(deadline - time.monotonic(), 0.0)))
            if (
                busy
                and not sent.done()
                and time.monotonic() >= late_at + RESULT_RETRY_S
                and any(heard)
                and status() == 0
                and tuner.beat.state != IDLE
            ):
                client.node.get_logger().warning(
                    f"{what}: the answer to the goal did not come; the tuner was in {busy} and the status does not "
                    "list the goal: it was rejected"
                )
                rejected = _settle_lost_answer(action, goal_id, accepted=False)
                self.goal_answers_lost += 1
                return rejected
            if not sent.done() and time.monotonic() >= late_at and status() >= GoalStatus.STATUS_ACCEPTED:
                # Accepted, its answer lost: a handle of our own, and the late answer (if it comes) is ignored
                handle = _settle_lost_answer(action, goal_id, accepted=True)
                client.node.get_logger().warning(
                    f"{what}: the answer to the goal did not come; its status says it was accepted"
                )
                self.goal_answers_lost += 1
                return handle
        return sent.result()


def _settle_lost_answer(action: Any, goal_id: Any, *, accepted: bool) -> Any:
    """Settle, in the action client ``action``, the goal ``goal_id`` whose answer was lost: its pending request
    dropped (so that its late answer, if it comes, is ignored) and, when ``accepted``, a goal handle registered for
    it as its answer would have (so that the status topic updates it); returns that handle, or a :class:`_Rejected`.
    """
    from ift_ros_msgs.action import Tune as TuneAction
    from rclpy.action.client import ClientGoalHandle

    # rclpy has no public call to drop a pending goal request or adopt a goal: its private tables, edited here only
    for seq, gid in list(action._goal_sequence_number_to_goal_id.items()):
        if bytes(gid.uuid) == bytes(goal_id.uuid):
            action._goal_sequence_number_to_goal_id.pop(seq, None)
            action._pending_goal_requests.pop(seq, None)
    if not accepted:
        return _Rejected()
    handle = ClientGoalHandle(action, goal_id, TuneAction.Impl.SendGoalService.Response(accepted=True))
    action._goal_handles[bytes(goal_id.uuid)] = weakref.ref(handle)
    return handle


class _Rejected:
    """A goal found rejected after its answer was lost (:meth:`CampaignSender._goal_answer`)."""

    accepted = False

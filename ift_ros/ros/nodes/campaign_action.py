"""The tuner's ``/tuner/campaign`` action (``ift_ros_msgs/action/Tune``) and ``/tuner/cancel`` service.

ROS 2's way to run long work with feedback and a cancel: the goal carries what ``/tuner/tune`` takes, feedback
is each iteration's ``TuningProgress``, the result is what ``/tuner/tune`` answers plus how the campaign ended
(``state``: done, failed, cancelled). As in ros2/examples' single-goal server, one goal runs at a time: a goal sent
while a campaign runs (started by either) is rejected, and the reason is logged (an action's goal response
carries none; ``ift-ros tune`` names the running campaign itself).

A cancel (the action's, or ``/tuner/cancel`` for a campaign started through the service) takes effect once the
call in flight has ended, an experiment, an IFT triple or the FRF: an experiment is never cut short, because the
stage would be left mid-trajectory and the data of a partial IFT triple are worthless. The iteration that call
belonged to is dropped, nothing more is applied (the controller keeps its last accepted set), no final
experiment runs, and the bag is closed with the final progress state ``cancelled``, so ``ift-ros retune``
reproduces the iterations that ran.

The goal runs in the tuner's worker pool (:func:`~ift_ros.ros.runtime.offload`), so the node's executor keeps
serving the cancel, the busy answers and the parameters meanwhile.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

from ift_ros_msgs.action import Tune as TuneAction
from ift_ros_msgs.msg import TuningProgress
from ift_ros_msgs.srv import Tune
from rclpy.action.server import ActionServer, CancelResponse, GoalResponse, ServerGoalHandle
from rclpy.callback_groups import CallbackGroup
from rclpy.node import Node
from std_srvs.srv import Trigger

from ift_ros.ros import convert
from ift_ros.ros.runtime import guarded, offload


class CampaignRunner(Protocol):
    """What the action needs of the tuner node."""

    @property
    def running(self) -> str: ...

    def run_request(
        self, req: Tune.Request, resp: Tune.Response, *, feedback: Callable[[TuningProgress], None] | None = None
    ) -> tuple[str, Tune.Response]: ...

    def cancel(self) -> str: ...


class CampaignAction:
    """Serves ``~/campaign`` and ``~/cancel`` for ``node``, which runs the campaigns (:class:`CampaignRunner`)."""

    def __init__(self, node: Node, *, callback_group: CallbackGroup) -> None:
        self._node = node
        self._runner: CampaignRunner = node  # type: ignore[assignment]
        self._server = ActionServer(
            node,
            TuneAction,
            "~/campaign",
            execute_callback=self._execute,
            goal_callback=self._on_goal,
            cancel_callback=self._on_cancel,
            callback_group=callback_group,
        )
        node.create_service(Trigger, "~/cancel", guarded(node, self._on_cancel_service), callback_group=callback_group)

    def _on_goal(self, goal: Any) -> GoalResponse:
        running = self._runner.running
        if running:
            self._node.get_logger().warning(
                f"goal rejected: campaign {running} is running (one at a time; cancel it with /tuner/cancel)"
            )
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def _on_cancel(self, goal_handle: ServerGoalHandle) -> CancelResponse:
        self._runner.cancel()
        return CancelResponse.ACCEPT

    def _on_cancel_service(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        campaign = self._runner.cancel()
        response.success = bool(campaign)
        response.message = (
            f"cancelling campaign {campaign}: it stops once the call in flight has ended"
            if campaign
            else "no campaign is running"
        )
        return response

    async def _execute(self, goal_handle: ServerGoalHandle) -> Any:
        req = convert.copy_fields(goal_handle.request, Tune.Request())  # the goal has the request's fields

        def feedback(m: TuningProgress) -> None:
            goal_handle.publish_feedback(TuneAction.Feedback(progress=m))

        try:
            state, resp = await offload(
                self._node, lambda: self._runner.run_request(req, Tune.Response(), feedback=feedback)
            )
        except Exception as exc:  # no goal may kill the node
            self._node.get_logger().error(f"campaign goal: internal error {exc!r}")
            state, resp = "failed", Tune.Response(success=False, message=f"internal error in the tuner: {exc!r}")
        if state == "done":
            goal_handle.succeed()
        elif state == "cancelled" and goal_handle.is_cancel_requested:
            goal_handle.canceled()
        else:  # failed, or cancelled through /tuner/cancel (the goal itself was never asked to cancel)
            goal_handle.abort()
        return convert.copy_fields(resp, TuneAction.Result(state=state))  # the result: the answer and its state

    def destroy(self) -> None:
        self._server.destroy()

"""No answer lost for good: a campaign goal whose answer is lost (accepted or rejected), and a cancel whose answer
is lost, do not leave ``GraphClient`` (and so ``ift-ros tune``) waiting for its bound. The loss is made at the
client: the answer's pending request is dropped as it is sent, so when the answer comes the action client ignores
it, as if DDS had lost it on the way."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from contextlib import suppress
from typing import Any

import pytest

pytestmark = pytest.mark.ros

from ift_ros_msgs.action import Tune as TuneAction  # noqa: E402
from rclpy.action.client import ActionClient, ClientGoalHandle  # noqa: E402
from rclpy.action.server import ActionServer, CancelResponse, GoalResponse  # noqa: E402

from ift_ros.ros.errors import GraphError  # noqa: E402
from ift_ros.ros.runtime import Peer  # noqa: E402
from ift_ros.ros.tools.client import RESULT_RETRY_S, GraphClient, tune_request  # noqa: E402

BOUND_S = 10.0
"""The client's bound of a goal's answer, and of a cancel's (its defaults)."""


class FakeTuner:
    """A ``/tuner`` with the campaign action (a goal runs until cancelled, or ``run_s``; one at a time, as the
    tuner's: a goal while one runs is rejected) and heartbeats that say ``campaign:fake`` while one runs."""

    def __init__(self, domain_id: int, run_s: float = 30.0) -> None:
        import rclpy
        from rclpy.callback_groups import ReentrantCallbackGroup
        from rclpy.context import Context
        from rclpy.executors import MultiThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        from ift_ros.ros.runtime import announce_alive

        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("tuner", context=self.context)
        self.run_s = run_s
        self.cancelled = threading.Event()
        self.running = threading.Event()
        self.server = ActionServer(
            self.node,
            TuneAction,
            "~/campaign",
            execute_callback=self._execute,
            goal_callback=lambda _g: GoalResponse.REJECT if self.running.is_set() else GoalResponse.ACCEPT,
            cancel_callback=lambda _h: CancelResponse.ACCEPT,
            callback_group=ReentrantCallbackGroup(),
        )
        self.heart = announce_alive(self.node)
        self.executor = MultiThreadedExecutor(num_threads=3, context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        from rclpy.executors import ExternalShutdownException

        with suppress(ExternalShutdownException):
            self.executor.spin()

    def _execute(self, handle: Any) -> Any:
        self.running.set()
        self.heart.busy("campaign:fake")
        try:
            return self._run(handle)
        finally:
            self.heart.idle()
            self.running.clear()

    def _run(self, handle: Any) -> Any:
        deadline = time.monotonic() + self.run_s
        while not handle.is_cancel_requested and time.monotonic() < deadline:
            time.sleep(0.02)  # in a thread of the executor's: its other callbacks (the cancel) go on
        if handle.is_cancel_requested:
            self.cancelled.set()
            handle.canceled()
            return TuneAction.Result(state="cancelled", success=False, message="cancelled")
        handle.succeed()
        return TuneAction.Result(state="done", success=True, message="done")

    def close(self) -> None:
        import rclpy

        self.executor.shutdown(timeout_sec=2.0)
        self.server.destroy()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)
        self.thread.join(5.0)


@pytest.fixture
def tuner(domain_id: int) -> Iterator[FakeTuner]:
    t = FakeTuner(domain_id, run_s=1.0)
    try:
        yield t
    finally:
        t.close()


def _lose_goal_answers(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Every goal's answer is lost: the action client forgets the request as it is sent."""
    lost: list[int] = []
    send = ActionClient.send_goal_async

    def send_and_lose(self: ActionClient, goal: Any, feedback_callback: Any = None, goal_uuid: Any = None) -> Any:
        future = send(self, goal, feedback_callback=feedback_callback, goal_uuid=goal_uuid)
        for seq, f in list(self._pending_goal_requests.items()):
            if f is future:
                del self._pending_goal_requests[seq]  # the answer, when it comes, matches nothing: lost
                self._goal_sequence_number_to_goal_id.pop(seq, None)
                lost.append(seq)
        return future

    monkeypatch.setattr(ActionClient, "send_goal_async", send_and_lose)
    return lost


def _lose_first_handle_answer(monkeypatch: pytest.MonkeyPatch, method: str, pending: str) -> list[int]:
    """The answer to the first request a goal handle sends through ``method`` (``cancel_goal_async``,
    ``get_result_async``) is lost: the action client forgets it from its ``pending`` requests as it is sent."""
    dropped: list[int] = []
    call = getattr(ClientGoalHandle, method)

    def call_and_lose(self: ClientGoalHandle) -> Any:
        future = call(self)
        if not dropped:
            requests = getattr(self._action_client, pending)
            for seq, f in list(requests.items()):
                if f is future:
                    del requests[seq]
                    dropped.append(seq)
        return future

    monkeypatch.setattr(ClientGoalHandle, method, call_and_lose)
    return dropped


def test_a_lost_goal_answer_is_made_up_from_the_status(
    tuner: FakeTuner, domain_id: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    lost = _lose_goal_answers(monkeypatch)
    with GraphClient(domain_id=domain_id) as client:
        t0 = time.monotonic()
        goal = client.send_campaign(
            tune_request(mode="feedforward", iterations=1), timeout_s=BOUND_S, needs_stage=False
        )
        took = time.monotonic() - t0
        try:
            result = None
            deadline = time.monotonic() + 30.0
            while result is None and time.monotonic() < deadline:
                result = goal.wait(0.5)
        finally:
            goal.close()
    print(f"\nlost goal answer: the goal handle after {took:.2f} s (bound {BOUND_S:g} s)")
    assert lost and client.goal_answers_lost == 1
    assert took < BOUND_S / 2, took  # not the bound: the status said accepted
    assert result is not None and result.state == "done"


def test_a_lost_rejection_is_found_from_the_status_and_the_tuners_beat(
    domain_id: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A goal sent while a campaign runs is rejected; its answer lost, the client finds the rejection (the tuner
    says it is busy, the status never lists the goal) instead of waiting for its bound."""
    tuner = FakeTuner(domain_id, run_s=30.0)
    try:
        with GraphClient(domain_id=domain_id) as client:
            first = client.send_campaign(
                tune_request(mode="feedforward", iterations=1), timeout_s=BOUND_S, needs_stage=False
            )
            peer = Peer(client.node, "tuner")
            busy = client.spin_until(lambda: peer.beat.state.startswith("campaign:"), 10.0)
            assert busy, "the tuner never said it was busy"
            lost = _lose_goal_answers(monkeypatch)
            t0 = time.monotonic()
            with pytest.raises(GraphError, match="the tuner rejected the campaign: one is running"):
                client.send_campaign(
                    tune_request(mode="feedforward", iterations=1), timeout_s=BOUND_S, needs_stage=False
                )
            took = time.monotonic() - t0
            first.cancel()
            first.close()
    finally:
        tuner.close()
    print(f"\nlost rejection: found after {took:.2f} s (bound {BOUND_S:g} s)")
    assert lost and client.goal_answers_lost == 1
    assert 2 * RESULT_RETRY_S <= took < BOUND_S / 2, took


def test_a_lost_cancel_answer_is_sent_again(domain_id: int, monkeypatch: pytest.MonkeyPatch) -> None:
    tuner = FakeTuner(domain_id, run_s=60.0)
    dropped = _lose_first_handle_answer(monkeypatch, "cancel_goal_async", "_pending_cancel_requests")
    try:
        with GraphClient(domain_id=domain_id) as client:
            goal = client.send_campaign(tune_request(mode="feedforward", iterations=1), needs_stage=False)
            try:
                t0 = time.monotonic()
                accepted = goal.cancel(BOUND_S)
                took = time.monotonic() - t0
                result = None
                deadline = time.monotonic() + 30.0
                while result is None and time.monotonic() < deadline:
                    result = goal.wait(0.5)
            finally:
                goal.close()
    finally:
        tuner.close()
    print(f"\nlost cancel answer: cancel accepted after {took:.2f} s, {goal.cancel_requests} requests")
    assert dropped and accepted and tuner.cancelled.is_set()
    assert took < RESULT_RETRY_S + 3.0 < BOUND_S, took
    assert result is not None and result.state == "cancelled"


def test_an_adopted_goal_follows_the_status_and_asks_again_for_a_lost_result(
    domain_id: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A goal whose answer is lost is adopted from the status; the adopted handle follows the status as the one an
    answer makes would, so when the answer to its result request is lost as well, the result is asked for again
    once the status says the goal ended."""
    tuner = FakeTuner(domain_id, run_s=3.0)  # ends well after the goal is adopted (RESULT_RETRY_S)
    lost = _lose_goal_answers(monkeypatch)
    dropped = _lose_first_handle_answer(monkeypatch, "get_result_async", "_pending_result_requests")
    try:
        with GraphClient(domain_id=domain_id) as client:
            goal = client.send_campaign(
                tune_request(mode="feedforward", iterations=1), timeout_s=BOUND_S, needs_stage=False
            )
            try:
                result = None
                deadline = time.monotonic() + 20.0
                while result is None and time.monotonic() < deadline:
                    result = goal.wait(0.5)
            finally:
                goal.close()
    finally:
        tuner.close()
    print(f"\nlost goal and result answers: {goal.result_requests} result requests")
    assert lost and dropped and client.goal_answers_lost == 1
    assert result is not None and result.state == "done"
    assert goal.result_requests == 2

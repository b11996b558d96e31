"""Calls that survive a lost answer: ``Caller.call(resend=True)`` sends its request again while the answer is late,
and a server with a :class:`~ift_ros.ros.runtime.serve.CallMemo` runs the work once per ``call_id``.

The losses are made here by dropping answers in the server (``Service.send_response``), as DDS did between two
live nodes after a third was SIGKILLed (see ``ift_ros.ros.runtime.serve``)."""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import pytest
from ift_ros_msgs.srv import RunExperiment
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node

from ift_ros.ros.errors import GraphError
from ift_ros.ros.runtime import Caller, CallMemo, threaded
from ift_ros.ros.runtime.calls import RESEND_S
from tests.ros.runtime.pair import server_and_caller

pytestmark = pytest.mark.ros


@dataclass
class Server:
    """What the test server did: the requests its handler ran, the answers it sent and the ones it dropped."""

    memo: CallMemo
    ran: list[int] = field(default_factory=list)
    sent: list[Any] = field(default_factory=list)
    drop_answers: int = 0
    """Answers still to drop (each dropped answer counts down)."""

    work_s: float = 0.0
    answer_bytes: int = 0
    """How large the memo takes each answer to be (0: a repeat of an answered call gets the answer again at once)."""


@pytest.fixture
def served() -> Iterator[tuple[Caller, Any, Server]]:
    def setup(node: Node) -> Server:
        server = Server(memo=CallMemo(node, size=lambda _answer: server.answer_bytes))

        def handle(req: RunExperiment.Request, resp: RunExperiment.Response) -> RunExperiment.Response:
            server.ran.append(int(req.experiment_id))
            time.sleep(server.work_s)
            resp.success, resp.message = True, f"experiment {req.experiment_id} run {len(server.ran)}"
            return resp

        srv = node.create_service(  # reentrant, as the nodes' are: a repeat is taken while the first call runs
            RunExperiment,
            "~/run",
            threaded(node, handle, memo=server.memo),
            callback_group=ReentrantCallbackGroup(),
        )
        send = srv.send_response

        def lossy_send(response: Any, header: Any) -> None:
            if server.drop_answers > 0 and not response.pending:
                server.drop_answers -= 1
                return
            server.sent.append(response)
            send(response, header)

        srv.send_response = lossy_send  # type: ignore[method-assign]
        return server

    with server_and_caller(setup) as (server, caller, _):
        yield caller, caller.client(RunExperiment, "/server/run"), server


def test_a_lost_answer_is_asked_for_again_and_the_work_runs_once(served: Any) -> None:
    caller, srv, server = served
    server.drop_answers = 2  # the first answer and the one to the first repeat are lost
    t0 = time.monotonic()
    ans = caller.call(srv, RunExperiment.Request(experiment_id=7), 30.0, resend=True)
    took = time.monotonic() - t0
    assert ans.success and not ans.pending and ans.message == "experiment 7 run 1"
    assert server.ran == [7]  # run once; the repeats got its answer
    assert server.memo.repeats >= 2 and caller.resent >= 2
    assert took < 3 * RESEND_S + 5.0, took  # not the 30 s timeout


def test_a_client_whose_answers_stop_coming_is_replaced(served: Any) -> None:
    """As seen in the graph: the requests of one client reach the server, every answer to it is lost."""
    caller, srv, server = served
    assert caller.call(srv, RunExperiment.Request(experiment_id=1), 10.0, resend=True).success

    def deaf(sequence: int) -> Any:  # rclpy's executor drops an answer whose request it cannot find
        raise KeyError(sequence)

    srv.get_pending_request = deaf
    ans = caller.call(srv, RunExperiment.Request(experiment_id=2), 30.0, resend=True)
    assert ans.success and ans.message == "experiment 2 run 2"
    assert server.ran == [1, 2] and caller.renewed == 1 and server.memo.repeats >= 2
    assert caller.call(srv, RunExperiment.Request(experiment_id=3), 10.0, resend=True).success  # the new one stays
    assert caller.renewed == 1


def test_a_repeat_of_a_call_still_running_is_answered_pending_and_not_run_again(served: Any) -> None:
    caller, srv, server = served
    server.work_s = 2.5 * RESEND_S
    ans = caller.call(srv, RunExperiment.Request(experiment_id=8), 30.0, resend=True)
    assert ans.success and not ans.pending and ans.message == "experiment 8 run 1"
    assert server.ran == [8]
    pending = [a for a in server.sent if a.pending]
    assert len(pending) >= 1 and all(not a.success and "is running" in a.message for a in pending)


def test_a_repeat_while_a_large_answer_may_still_be_crossing_is_answered_pending_then_the_answer_again(
    served: Any,
) -> None:
    """An answer of 1.25 MB is given 2.5 s to cross (the slowest link, 4 Mbit/s): repeats within that get a small
    ``pending``, not the megabytes again behind the first copy; a repeat after it gets the answer again."""
    caller, srv, server = served
    server.answer_bytes = 1_250_000
    server.drop_answers = 1  # the first answer is lost
    t0 = time.monotonic()
    ans = caller.call(srv, RunExperiment.Request(experiment_id=5), 30.0, resend=True)
    took = time.monotonic() - t0
    assert ans.success and not ans.pending and ans.message == "experiment 5 run 1"
    assert server.ran == [5]
    on_its_way = [a for a in server.sent if a.pending and "on its way" in a.message]
    assert len(on_its_way) >= 1 and all(not a.success for a in on_its_way)
    assert 2.5 <= took < 2.5 + 2 * RESEND_S + 3.0, took


def test_requests_without_a_call_id_all_run(served: Any) -> None:
    caller, srv, server = served
    for _ in range(2):
        assert caller.call(srv, RunExperiment.Request(experiment_id=9), 10.0).success
    assert server.ran == [9, 9] and server.memo.repeats == 0


def test_a_call_that_does_not_resend_waits_out_a_lost_answer(served: Any) -> None:
    caller, srv, server = served
    server.drop_answers = 1
    with pytest.raises(GraphError, match=r"no answer within 1\.5 s"):
        caller.call(srv, RunExperiment.Request(experiment_id=10, call_id="once"), 1.5)
    assert server.ran == [10] and caller.resent == 0

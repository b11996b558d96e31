"""ift_ros.ros.runtime.calls: a Caller's answers are taken by the waiting thread, restarts are waited for (bounded,
named), a peer that dies mid-call ends the wait at once, and every wait is bounded and named."""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Iterator
from typing import Any

import pytest
import rclpy
from ift_ros_msgs.srv import RunExperiment
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import String
from std_srvs.srv import Trigger

from ift_ros.ros.errors import GraphError
from ift_ros.ros.runtime import ALIVE, ALIVE_TIMEOUT_S, Caller, CallMemo, Peer, threaded
from ift_ros.ros.runtime.calls import LOSS_CONFIRM_S
from ift_ros.testing.domains import fresh_domain_id

pytestmark = pytest.mark.ros


class CallPair:
    """A server node with a ``Trigger`` service that answers after ``delay_s``, heartbeats we control, and a
    client node with a :class:`Peer` of the server, each spun by an executor thread of its own (like two node
    processes)."""

    def __init__(self) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=fresh_domain_id(), signal_handler_options=SignalHandlerOptions.NO)
        self.server = rclpy.create_node("server", context=self.context)
        self.delay_s = 0.0
        self.served_in: list[int] = []
        self.server.create_service(Trigger, "~/ask", self._answer)
        self.ran: list[int] = []
        self.mute = False  # True: the server sends no answer to ~/run
        run = self.server.create_service(
            RunExperiment,
            "~/run",
            threaded(self.server, self._run, memo=CallMemo(self.server)),
            callback_group=ReentrantCallbackGroup(),
        )
        send = run.send_response
        run.send_response = lambda resp, header: None if self.mute else send(resp, header)  # type: ignore[assignment, method-assign]
        self.beats = self.server.create_publisher(String, "~/alive", ALIVE)
        self.instance = "first"
        self.beating = threading.Event()
        self.beating.set()
        self.me = rclpy.create_node("me", context=self.context)
        self.peer = Peer(self.me, "server")
        self.executors = [SingleThreadedExecutor(context=self.context) for _ in range(2)]
        self.executors[0].add_node(self.server)
        self.executors[1].add_node(self.me)
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=self._spin, args=(e,), daemon=True) for e in self.executors]
        self._threads.append(threading.Thread(target=self._beat))
        for t in self._threads:
            t.start()
        self.caller = Caller(self.me, restart_wait_s=5.0)
        self.client = self.caller.client(Trigger, "server/ask")
        self.run = self.caller.client(RunExperiment, "server/run")
        assert self.caller.spin_until(self.client.service_is_ready, 10.0)
        assert self.caller.spin_until(self.run.service_is_ready, 10.0)
        assert self.peer.wait_back(10.0)

    def _run(self, req: Any, resp: Any) -> Any:
        self.ran.append(int(req.experiment_id))
        resp.success, resp.message = True, self.instance
        return resp

    def _answer(self, _req: Any, resp: Any) -> Any:
        if self.delay_s:
            self._stop.wait(self.delay_s)
        resp.success, resp.message = True, self.instance
        return resp

    @staticmethod
    def _spin(executor: SingleThreadedExecutor) -> None:
        with contextlib.suppress(ExternalShutdownException):
            executor.spin()

    def _beat(self) -> None:
        while not self._stop.wait(0.05):
            if self.beating.is_set():
                self.beats.publish(String(data=self.instance))

    def close(self) -> None:
        self._stop.set()
        time.sleep(0.1)  # a delayed answer in flight is sent before its service goes
        for e in self.executors:
            e.shutdown(timeout_sec=2.0)
        self.caller.destroy()
        self.server.destroy_node()
        self.me.destroy_node()
        rclpy.shutdown(context=self.context)
        for t in self._threads:
            t.join(5.0)


@pytest.fixture
def pair() -> Iterator[CallPair]:
    r = CallPair()
    try:
        yield r
    finally:
        r.close()


def test_the_waiting_thread_takes_the_answer_itself(pair: CallPair) -> None:
    delivered: list[int] = []
    future = pair.client.call_async(Trigger.Request())
    future.add_done_callback(lambda _f: delivered.append(threading.get_ident()))
    assert pair.caller.spin_until(future.done, 10.0)
    assert pair.caller.spin_until(lambda: bool(delivered), 5.0)  # its callbacks run on the caller's executor...
    assert delivered == [threading.get_ident()]  # ...in this thread: nothing was handed over by another
    assert pair.caller.call(pair.client, Trigger.Request(), 10.0, peer=pair.peer).message == "first"


def test_a_peer_that_is_gone_is_waited_for_until_it_is_back(pair: CallPair) -> None:
    pair.beating.clear()
    assert _wait(lambda: pair.peer.gone, ALIVE_TIMEOUT_S + 3.0)

    def restart() -> None:
        time.sleep(1.0)
        pair.instance = "second"
        pair.beating.set()

    threading.Thread(target=restart, daemon=True).start()
    t0 = time.monotonic()
    answer = pair.caller.call(pair.client, Trigger.Request(), 10.0, peer=pair.peer)
    waited = time.monotonic() - t0
    print(f"\ncall to a restarting peer answered after {waited:.2f} s (restart 1.0 s + settle)")
    assert answer.success and answer.message == "second"
    assert 1.0 <= waited < 5.0


def test_a_peer_that_does_not_come_back_is_named_within_the_bound(pair: CallPair) -> None:
    pair.beating.clear()
    assert _wait(lambda: pair.peer.gone, ALIVE_TIMEOUT_S + 3.0)
    pair.caller.restart_wait_s = 0.5
    t0 = time.monotonic()
    with pytest.raises(GraphError, match=r"/server is gone .* within 0.5 s \(peer_restart_wait_s\)"):
        pair.caller.call(pair.client, Trigger.Request(), 10.0, peer=pair.peer)
    took = time.monotonic() - t0
    print(f"\nno peer: refused after {took:.2f} s (bound 0.5 s)")
    assert 0.5 <= took < 3.0


def test_a_peer_dying_mid_call_ends_the_wait_at_once(pair: CallPair) -> None:
    pair.delay_s = 8.0

    def die() -> None:
        time.sleep(0.3)
        pair.beating.clear()

    threading.Thread(target=die, daemon=True).start()
    t0 = time.monotonic()
    with pytest.raises(GraphError, match="/server went away while the call was pending"):
        pair.caller.call(pair.client, Trigger.Request(), 30.0, peer=pair.peer)
    took = time.monotonic() - t0
    print(f"\npeer died mid-call: noticed after {took:.2f} s (heartbeat timeout {ALIVE_TIMEOUT_S} s)")
    assert took < ALIVE_TIMEOUT_S + 3.0


def test_an_unanswered_call_fails_at_its_timeout_naming_the_service(pair: CallPair) -> None:
    pair.delay_s = 3.0
    t0 = time.monotonic()
    with pytest.raises(GraphError, match=r"call to /server/ask: no answer within 0.5 s"):
        pair.caller.call(pair.client, Trigger.Request(), 0.5)
    assert time.monotonic() - t0 < 2.5


def _wait(pred: Any, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while not pred():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.02)
    return True


def test_late_beats_seen_after_a_stall_do_not_end_the_call(pair: CallPair) -> None:
    """A caller that was not scheduled for a while sees the peer's last beat as old until the beats queued meanwhile
    are delivered: that alone must not end the call (the loss is confirmed for two heartbeat periods first)."""
    pair.delay_s = 1.0
    stall_s = 0.3  # a stated stall, shorter than the two 0.2 s heartbeat periods the module promises to wait

    def stall() -> None:  # what the caller sees after a stall: the last beat long ago, for a while
        time.sleep(0.2)
        t_end = time.monotonic() + stall_s
        while time.monotonic() < t_end:
            pair.peer._heard[pair.instance] = time.monotonic() - 2 * ALIVE_TIMEOUT_S
            time.sleep(0.005)

    threading.Thread(target=stall, daemon=True).start()
    assert pair.caller.call(pair.client, Trigger.Request(), 10.0, peer=pair.peer).success


def test_a_wait_in_slices_ends_when_its_instance_dies_even_if_the_node_restarts(pair: CallPair) -> None:
    """``ift-ros tune`` waits for a campaign's result in 0.5 s slices (to stay responsive to Ctrl-C). One
    PeerWatch over all slices follows the instance the goal went to: its death ends the wait although the
    launcher's restart beats at once (a watch made per slice would follow the new instance and wait for ever;
    seen under scripts/stress)."""
    from rclpy.task import Future

    from ift_ros.ros.runtime.calls import PeerWatch

    watch = PeerWatch(pair.peer)
    assert watch.instance == "first"
    never: Future = Future()
    pair.instance = "second"  # the first instance dies and its restart beats from the next beat on
    t0 = time.monotonic()
    with pytest.raises(GraphError, match="/server went away"):
        while time.monotonic() - t0 < ALIVE_TIMEOUT_S + LOSS_CONFIRM_S + 5.0:
            pair.caller.wait_for(never, 0.5, what="the result", watch=watch)
    took = time.monotonic() - t0
    print(f"a dead instance's wait ended {took:.2f} s after it stopped beating, its restart beating meanwhile")
    assert took < ALIVE_TIMEOUT_S + LOSS_CONFIRM_S + 3.0


def test_a_late_answer_is_never_asked_of_a_restarted_instance(pair: CallPair) -> None:
    """A ``resend`` call whose peer dies without answering must fail naming it, not re-send to the launcher's
    restart, which would run the experiment again on a stage started afresh (seen under scripts/stress: a campaign
    whose stage was SIGKILLed went on with the new one)."""
    pair.mute = True  # the first instance takes the request, never answers, and dies

    def restart() -> None:
        time.sleep(0.3)
        pair.instance = "second"  # beats from the next beat on: well before the first is taken as gone
        pair.mute = False

    threading.Thread(target=restart, daemon=True).start()
    with pytest.raises(GraphError, match="/server went away"):
        pair.caller.call(pair.run, RunExperiment.Request(experiment_id=1), 20.0, peer=pair.peer, resend=True)
    assert pair.ran == [1] and pair.caller.resent == 0


def test_a_drain_with_nothing_queued_looks_once(pair: CallPair) -> None:
    """A drain stops at the first look that finds nothing ready (each look is a wait set, about 0.15 ms here),
    instead of looking DRAIN_ROUNDS times; what arrived is still delivered by a draining wait."""
    from ift_ros.ros.runtime import LATCHED
    from ift_ros.ros.runtime.calls import DRAIN_ROUNDS

    got: list[str] = []
    pubs = [pair.server.create_publisher(String, f"~/latched_{k}", LATCHED) for k in range(2)]
    for k in range(2):
        pair.caller.subscription(String, f"server/latched_{k}", lambda m: got.append(m.data), LATCHED)
    for k, pub in enumerate(pubs):
        pub.publish(String(data=f"latched {k}"))
    assert pair.caller.spin_until(lambda: len(got) == 2, 10.0, drain=True)
    looks = 0
    look = pair.caller.executor.wait_for_ready_callbacks

    def counted(*a: Any, **k: Any) -> Any:
        nonlocal looks
        looks += 1
        return look(*a, **k)

    pair.caller.executor.wait_for_ready_callbacks = counted  # type: ignore[method-assign]
    pair.caller.drain()
    assert looks == 1 < DRAIN_ROUNDS and sorted(got) == ["latched 0", "latched 1"]

"""ift_ros.ros.runtime.serve.stepped and Caller.send: a relay that yields the calls it waits for runs in the
executor thread while its answers come fast, moves to a worker when one is slow (the node keeps serving), waits
for its lock in a worker, refuses bad requests at once; several calls can be pending at a time."""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Generator, Iterator
from dataclasses import dataclass, field
from typing import Any

import pytest
import rclpy
from ift_ros_msgs.srv import RunExperiment
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from std_srvs.srv import SetBool

from ift_ros.ros.errors import GraphError
from ift_ros.ros.runtime import (
    Caller,
    PendingCall,
    serve,
    stepped,
    threaded,
)
from ift_ros.ros.runtime.serve import INLINE_WAIT_S, shutdown_pool
from ift_ros.testing.domains import fresh_domain_id

pytestmark = pytest.mark.ros


@dataclass
class Relay:
    """What the relay and the backend behind it did."""

    lock: threading.Lock = field(default_factory=threading.Lock)
    backend_got: list[int] = field(default_factory=list)
    work_s: dict[int, float] = field(default_factory=dict)
    """Backend work time per experiment id, s (0 unless given)."""
    answered: list[int] = field(default_factory=list)
    """The experiment ids the backend has done (its answer is on its way)."""
    steps_in: list[str] = field(default_factory=list)
    """The thread each step of the relay's handler ran in."""
    executor_thread: str = "relay-executor"


@contextlib.contextmanager
def _spun(node: Node, name: str) -> Iterator[None]:
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)

    def spin() -> None:
        with contextlib.suppress(ExternalShutdownException):
            executor.spin()

    thread = threading.Thread(target=spin, daemon=True, name=name)
    thread.start()
    try:
        yield
    finally:
        executor.shutdown(timeout_sec=1.0)
        shutdown_pool(node)
        node.destroy_node()


@pytest.fixture
def relay() -> Iterator[tuple[Caller, Relay]]:
    """A backend node (``/backend/run``, a RunExperiment that takes ``work_s[id]``), a relay node whose
    ``/relay/run`` (stepped) sends experiments ``id`` and ``id + 1`` to it at once and answers with both messages,
    and whose ``/relay/ping`` answers at once; the caller the test calls them with."""
    context = Context()
    rclpy.init(context=context, domain_id=fresh_domain_id(), signal_handler_options=SignalHandlerOptions.NO)
    state = Relay()
    backend = rclpy.create_node("backend", context=context)

    def work(req: RunExperiment.Request, resp: RunExperiment.Response) -> RunExperiment.Response:
        state.backend_got.append(int(req.experiment_id))
        time.sleep(state.work_s.get(int(req.experiment_id), 0.0))
        resp.success, resp.message = True, f"ran {req.experiment_id}"
        state.answered.append(int(req.experiment_id))
        return resp

    backend.create_service(RunExperiment, "~/run", threaded(backend, work), callback_group=ReentrantCallbackGroup())
    node = rclpy.create_node("relay", context=context)
    relay_caller = Caller(node)
    client = relay_caller.client(RunExperiment, "/backend/run")

    def handle(req: RunExperiment.Request, resp: RunExperiment.Response) -> Generator[PendingCall, None, Any]:
        state.steps_in.append(threading.current_thread().name)
        first = relay_caller.send(client, RunExperiment.Request(experiment_id=req.experiment_id), 10.0)
        second = relay_caller.send(client, RunExperiment.Request(experiment_id=req.experiment_id + 1), 10.0)
        yield first
        state.steps_in.append(threading.current_thread().name)
        a = relay_caller.result(first)
        if req.kind == "fail":
            raise RuntimeError("boom")
        yield second
        state.steps_in.append(threading.current_thread().name)
        b = relay_caller.result(second)
        resp.success, resp.message = True, f"{a.message}; {b.message}"
        return resp

    def check(req: RunExperiment.Request, resp: RunExperiment.Response) -> RunExperiment.Response | None:
        if req.kind == "bad":
            resp.success, resp.message = False, "refused: bad kind"
            return resp
        return None

    group = ReentrantCallbackGroup()
    node.create_service(
        RunExperiment, "~/run", stepped(node, relay_caller, handle, lock=state.lock, check=check), callback_group=group
    )

    def ping(_req: SetBool.Request, resp: SetBool.Response) -> SetBool.Response:
        resp.success = True
        return resp

    node.create_service(SetBool, "~/ping", ping, callback_group=group)
    test_node = rclpy.create_node("test", context=context)
    caller = Caller(test_node)
    try:
        with _spun(backend, "backend-executor"), _spun(node, state.executor_thread):
            yield caller, state
    finally:
        caller.destroy()
        relay_caller.destroy()
        test_node.destroy_node()
        rclpy.shutdown(context=context)


def _clients(caller: Caller) -> tuple[Any, Any]:
    return caller.client(RunExperiment, "/relay/run"), caller.client(SetBool, "/relay/ping")


def test_fast_answers_are_waited_for_in_the_executor_thread(relay: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    caller, state = relay
    monkeypatch.setattr(serve, "INLINE_WAIT_S", 30.0)  # "fast" however loaded the machine is
    run, _ = _clients(caller)
    ans = caller.call(run, RunExperiment.Request(experiment_id=10), 10.0)
    assert ans.success and ans.message == "ran 10; ran 11"
    assert state.backend_got == [10, 11]
    assert state.steps_in == [state.executor_thread] * 3


def test_a_slow_answer_moves_the_rest_to_a_worker_and_the_node_keeps_serving(relay: Any) -> None:
    caller, state = relay
    run, ping = _clients(caller)
    state.work_s[20] = 20 * INLINE_WAIT_S
    pending = caller.send(run, RunExperiment.Request(experiment_id=20), 10.0)
    t0 = time.monotonic()
    assert caller.call(ping, SetBool.Request(), 10.0).success  # answered while the relay waits for experiment 20
    assert time.monotonic() - t0 < state.work_s[20]
    ans = caller.result(pending)
    assert ans.success and ans.message == "ran 20; ran 21"
    assert state.steps_in[0] == state.executor_thread
    assert all(name.startswith("relay-worker") for name in state.steps_in[1:]), state.steps_in


def test_a_request_whose_lock_a_worker_holds_waits_in_a_worker(relay: Any) -> None:
    caller, state = relay
    run, ping = _clients(caller)
    state.lock.acquire()  # as a sequence running in a worker would
    pending = caller.send(run, RunExperiment.Request(experiment_id=30), 10.0)
    assert caller.call(ping, SetBool.Request(), 10.0).success  # the executor does not wait for the lock
    refused = caller.call(run, RunExperiment.Request(experiment_id=40, kind="bad"), 10.0)
    assert not refused.success and refused.message == "refused: bad kind"  # checked before the lock
    assert not caller.wait(pending, 0.2)
    assert state.backend_got == []  # nothing ran without the lock
    state.lock.release()
    ans = caller.result(pending)
    assert ans.success and ans.message == "ran 30; ran 31"
    assert state.steps_in and all(name.startswith("relay-worker") for name in state.steps_in)
    assert not state.lock.locked()


def test_an_unexpected_error_is_answered_and_frees_the_lock(relay: Any) -> None:
    caller, state = relay
    run, _ = _clients(caller)
    ans = caller.call(run, RunExperiment.Request(experiment_id=50, kind="fail"), 10.0)
    assert not ans.success and "internal error in relay" in ans.message and "boom" in ans.message
    assert not state.lock.locked()
    assert caller.call(run, RunExperiment.Request(experiment_id=60), 10.0).success  # and it keeps serving


def test_an_abandoned_call_drops_its_answer_and_others_stay_pending(relay: Any) -> None:
    caller, state = relay
    backend = caller.client(RunExperiment, "/backend/run")
    state.work_s[70] = 0.3
    dropped = caller.send(backend, RunExperiment.Request(experiment_id=70), 10.0)
    kept = caller.send(backend, RunExperiment.Request(experiment_id=71), 10.0)
    (future,) = dropped.futures
    caller.abandon(dropped)
    assert future not in backend._pending_requests.values()  # rclpy's client no longer awaits it
    ans = caller.result(kept)
    assert ans.success and ans.message == "ran 71"
    assert state.backend_got == [70, 71] or state.backend_got == [71, 70]
    # the backend answers 70 after 0.3 s: the answer arrives and is dropped, it completes nothing
    assert caller.spin_until(lambda: 70 in state.answered, 10.0), "the backend never answered 70"
    assert caller.call(backend, RunExperiment.Request(experiment_id=72), 10.0).success
    assert not caller.spin_until(future.done, 1.0), "the abandoned call's answer was taken"
    assert dropped.answer is None and not dropped.futures


def test_a_pending_call_ends_when_the_process_shuts_down() -> None:
    """A worker waiting for an answer when the context shuts down (Ctrl-C) stops waiting at once, not at the call's
    bound: the worker pool is joined when the process exits."""
    context = Context()
    rclpy.init(context=context, domain_id=fresh_domain_id(), signal_handler_options=SignalHandlerOptions.NO)
    server = rclpy.create_node("slow", context=context)

    def slow(req: SetBool.Request, resp: SetBool.Response) -> SetBool.Response:
        time.sleep(3.0)
        resp.success = True
        return resp

    server.create_service(SetBool, "~/run", threaded(server, slow), callback_group=ReentrantCallbackGroup())
    node = rclpy.create_node("waiter", context=context)
    caller = Caller(node)
    with _spun(server, "slow-executor"):
        pending = caller.send(caller.client(SetBool, "/slow/run"), SetBool.Request(), 60.0)
        threading.Timer(0.3, lambda: rclpy.shutdown(context=context)).start()
        t0 = time.monotonic()
        with pytest.raises((GraphError, ExternalShutdownException)):  # whichever the waiting thread sees first
            caller.result(pending)
        assert time.monotonic() - t0 < 2.5
    with contextlib.suppress(Exception):
        caller.destroy()
        node.destroy_node()

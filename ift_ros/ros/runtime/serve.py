"""How a node serves: short callbacks in its executor thread, long ones in worker threads; no request kills it.

* Each process spins one ``SingleThreadedExecutor`` (:func:`~ift_ros.ros.runtime.process.run_nodes`): it only
  dispatches, so its latency stays low (with rclpy's ``MultiThreadedExecutor`` about one service response in a
  hundred comes 100-500 ms late here; the ``EventsExecutor`` of these wheels serves no reply at all).
* A service that takes long (an experiment, a sequence, a campaign) is an ``async`` callback that hands the work
  to the node's worker pool (:func:`threaded`) and awaits it; the executor keeps serving everything else
  meanwhile, and the worker wakes it when the answer is ready. The pool's threads are kept (starting a thread per
  request blocks the executor for ~0.5 ms a call here).
* A worker that calls other nodes does so through a :class:`~ift_ros.ros.runtime.calls.Caller`.
* :func:`threaded` and :func:`guarded` turn an unexpected exception in a handler into a ``success: false``
  answer (and an error in the log) instead of an executor crash.
* A request that carries a ``call_id`` is answered once per id (:class:`CallMemo`): its caller re-sends it while the
  answer is late (:meth:`~ift_ros.ros.runtime.calls.Caller.call` with ``resend``), because DDS here can lose
  service answers between two live nodes, and every re-send for seconds, after a third node is SIGKILLed (a
  reproduction stalled 15 of 30 campaigns over shared memory, 7 of 21 over UDP alone). A repeat of a request still
  running is answered at once with ``pending: true`` (small); a repeat of one answered gets that answer again; the
  work runs once.
"""

from __future__ import annotations

import math
import threading
import time
import traceback
import weakref
from collections import OrderedDict
from collections.abc import Awaitable, Callable, Generator
from concurrent.futures import ThreadPoolExecutor
from typing import Any, TypeVar

from rclpy.node import Node
from rclpy.task import Future

from ift_ros.ros.runtime.calls import Caller
from ift_ros.ros.runtime.liveness import answer_grace_s
from ift_ros.ros.runtime.sends import PendingCall

T = TypeVar("T")

WORKERS = 4
"""Worker threads per node at most (a campaign, a busy answer, a parameter check and a reset can overlap)."""

_POOLS: weakref.WeakKeyDictionary[Node, ThreadPoolExecutor] = weakref.WeakKeyDictionary()


def worker_pool(node: Node) -> ThreadPoolExecutor:
    """The worker threads of ``node`` (made on first use, kept for the node's life)."""
    pool = _POOLS.get(node)
    if pool is None:
        pool = _POOLS[node] = ThreadPoolExecutor(max_workers=WORKERS, thread_name_prefix=f"{node.get_name()}-worker")
    return pool


def shutdown_pool(node: Node) -> None:
    """Let ``node``'s workers end (after the work they hold)."""
    pool = _POOLS.pop(node, None)
    if pool is not None:
        pool.shutdown(wait=False, cancel_futures=True)


async def offload(node: Node, work: Callable[[], T]) -> T:
    """Run ``work()`` in ``node``'s worker pool and await its result (inside an ``async`` callback of ``node``).

    The worker wakes ``node``'s executor when it is done, so the awaiting callback resumes at once.
    """
    future: Future = Future()
    executor = node.executor

    def run() -> None:
        try:
            future.set_result(work())
        except BaseException as exc:  # handed to the awaiting callback
            future.set_exception(exc)
        finally:
            if executor is not None:
                executor.wake()

    worker_pool(node).submit(run)
    result: T = await future
    return result


def _internal_error(node: Node, handler: Callable[[Any, Any], Any], response: Any, exc: BaseException) -> Any:
    """Answer ``response`` with ``success: false`` naming an exception nobody expected (and log its traceback)."""
    name = getattr(handler, "__name__", "handler")
    node.get_logger().error(f"{name}: internal error {exc!r}\n{traceback.format_exc()}")
    if hasattr(response, "success"):
        response.success = False
    if hasattr(response, "message"):
        response.message = f"internal error in {node.get_name()}: {exc!r} (the node keeps serving)"
    return response


def guarded(node: Node, handler: Callable[[Any, Any], Any]) -> Callable[[Any, Any], Any]:
    """A service callback that runs ``handler(request, response)`` in the executor thread; an unexpected exception
    is answered ``success: false`` instead of ending the executor (and with it the node)."""

    def callback(request: Any, response: Any) -> Any:
        try:
            return handler(request, response)
        except Exception as exc:
            return _internal_error(node, handler, response, exc)

    return callback


REPLAY_KEEP = 2
"""Answers a :class:`CallMemo` keeps for repeats, the newest (a caller repeats only the call it waits for; an answer
can be an FRF experiment's 4.8 MB)."""


class CallMemo:
    """The answers of one service to requests that carry a ``call_id``, so that a repeated request runs once.

    A repeat of a request still running is answered at once with ``pending: true`` (the answer follows); a repeat
    of a request already answered gets the same answer again (and a warning in the log: the first answer was lost
    on the way), unless that answer may still be on its way: with ``size``, an answer of ``n`` bytes is given
    :func:`~ift_ros.ros.runtime.liveness.answer_grace_s` ``(n)`` to cross the slowest link, and a repeat within it
    is answered ``pending: true`` (a few bytes, where the whole answer again would queue behind the first on a slow
    link). Requests with an empty ``call_id`` are not tracked. Used from the executor thread (the callbacks of
    :func:`threaded`).

    Parameters
    ----------
    node : rclpy.node.Node
        The serving node (its logger).
    keep : int
        Answered calls remembered.
    size : callable, optional
        ``answer -> bytes``: about how large an answer is on the wire.
    """

    def __init__(self, node: Node, keep: int = REPLAY_KEEP, *, size: Callable[[Any], int] | None = None) -> None:
        self._node = node
        self._keep = keep
        self._size = size
        self._running: set[str] = set()
        self._answered: OrderedDict[str, Any] = OrderedDict()
        self._in_flight_until: dict[str, float] = {}  # monotonic time until which an answer may still be crossing
        self.repeats = 0
        """Repeated requests seen (of calls running or answered)."""

    def begin(self, call_id: str, response: Any) -> Any:
        """For a request with ``call_id``: the answer to give now if it is a repeat (``response`` marked
        ``pending`` while the call runs, the first answer once it was answered), else None: the call is now
        running, and :meth:`end` gets its answer."""
        if call_id in self._answered:
            self.repeats += 1
            if time.monotonic() < self._in_flight_until.get(call_id, -math.inf):
                response.pending, response.success = True, False
                response.message = f"call {call_id} is answered; its answer is on its way"
                return response
            self._node.get_logger().warning(
                f"call {call_id} repeated after it was answered: answered again (the first answer was lost on the way)"
            )
            return self._answered[call_id]
        if call_id in self._running:
            self.repeats += 1
            response.pending, response.success = True, False
            response.message = f"call {call_id} is running; its answer follows"
            return response
        self._running.add(call_id)
        return None

    def end(self, call_id: str, answer: Any) -> None:
        """``call_id``'s answer, kept for its repeats."""
        self._running.discard(call_id)
        self._answered[call_id] = answer
        if self._size is not None:
            self._in_flight_until[call_id] = time.monotonic() + answer_grace_s(self._size(answer))
        while len(self._answered) > self._keep:
            old, _ = self._answered.popitem(last=False)
            self._in_flight_until.pop(old, None)


def threaded(
    node: Node,
    handler: Callable[[Any, Any], Any],
    *,
    inline: Callable[[Any], bool] | None = None,
    memo: CallMemo | None = None,
    announce: Callable[[Any], None] | None = None,
) -> Callable[[Any, Any], Awaitable[Any]]:
    """A service callback that runs the blocking ``handler(request, response)`` in a worker thread; an unexpected
    exception is answered ``success: false`` (see :func:`guarded`). ``announce(answer)`` runs in the executor
    thread just before each answer is sent (a node announcing a large answer in its heartbeat: only an executor
    that still serves sends one).

    ``inline(request)`` true: this request is short and needs nothing the executor delivers meanwhile, so it runs
    in the executor thread instead (the hand-off to a worker and back costs more than such a request).
    With ``memo``, a request whose ``call_id`` was seen before is answered as the first one was (:class:`CallMemo`).
    """

    async def run(request: Any, response: Any) -> Any:
        if inline is not None and inline(request):
            return handler(request, response)
        return await offload(node, lambda: handler(request, response))

    return _served(node, handler, run, memo, announce)


INLINE_WAIT_S = 0.1
"""How long a :func:`stepped` handler waits for one answer in the executor thread before the rest of it moves to a
worker, s (an unpaced experiment answers in milliseconds; this bounds how long the node's other callbacks wait)."""


def stepped(
    node: Node,
    caller: Caller,
    handler: Callable[[Any, Any], Generator[PendingCall, None, Any]],
    *,
    lock: threading.Lock,
    inline: Callable[[], bool] = lambda: True,
    check: Callable[[Any, Any], Any] | None = None,
    memo: CallMemo | None = None,
) -> Callable[[Any, Any], Awaitable[Any]]:
    """A service callback for a ``handler`` that calls other nodes: a generator function that sends its calls with
    ``caller.send``, yields each :class:`~ift_ros.ros.runtime.sends.PendingCall` it needs the answer of next, and
    returns the response. Answered as :func:`threaded` answers; ``handler`` runs holding ``lock`` (one sequence
    at a time), after ``check(request, response)``, which returns a refusal to answer at once or None.

    When ``lock`` is free and ``inline()`` says nothing will keep the first send waiting (its peer is beating and
    settled: no wait for a restart), the handler runs in the executor thread, and each yielded call is waited
    for there up to :data:`INLINE_WAIT_S`: a relay of short experiments then costs no hand-off between threads
    (to a worker and back cost about as much as a stage experiment's simulation here). The first call not
    answered by then, and the rest of the handler, move to a worker, so the node keeps serving while a long
    (paced) experiment runs. When a worker holds ``lock``, the handler waits for it in a worker. A node whose
    callbacks judge a peer's liveness must hear its beats from a thread of its own
    (:class:`~ift_ros.ros.runtime.hidden_node.ServoThread`): the executor thread may be waiting here.
    """

    def finish(steps: Generator[PendingCall, None, Any], call: PendingCall | None) -> Any:
        """The rest of the handler, in a worker, ``lock`` held: from its start (``call`` None) or from its wait
        for ``call``."""
        try:
            call = next(steps) if call is None else call
            while True:
                caller.wait(call, math.inf)
                call = steps.send(None)
        except StopIteration as stop:
            return stop.value
        finally:
            steps.close()
            lock.release()

    def locked_finish(steps: Generator[PendingCall, None, Any]) -> Any:
        lock.acquire()
        return finish(steps, None)

    async def run(request: Any, response: Any) -> Any:
        refusal = check(request, response) if check is not None else None
        if refusal is not None:
            return refusal
        steps = handler(request, response)
        if not (inline() and lock.acquire(blocking=False)):
            return await offload(node, lambda: locked_finish(steps))
        try:
            call = next(steps)
            while caller.wait(call, INLINE_WAIT_S):
                call = steps.send(None)
        except StopIteration as stop:
            lock.release()
            return stop.value
        except BaseException:
            steps.close()
            lock.release()
            raise
        return await offload(node, lambda: finish(steps, call))

    return _served(node, handler, run, memo)


def _served(
    node: Node,
    handler: Callable[..., Any],
    run: Callable[[Any, Any], Awaitable[Any]],
    memo: CallMemo | None,
    announce: Callable[[Any], None] | None = None,
) -> Callable[[Any, Any], Awaitable[Any]]:
    """The service callback of :func:`threaded` and :func:`stepped`: ``run`` guarded, behind ``memo``; ``announce``
    is given each answer (not a ``pending`` one) in the executor thread, just before it is sent."""

    async def guarded_run(request: Any, response: Any) -> Any:
        try:
            return await run(request, response)
        except Exception as exc:
            return _internal_error(node, handler, response, exc)

    def sent(answer: Any) -> Any:
        if announce is not None and not getattr(answer, "pending", False):
            announce(answer)
        return answer

    async def callback(request: Any, response: Any) -> Any:
        if memo is None or not request.call_id:
            return sent(await guarded_run(request, response))
        call_id = str(request.call_id)
        answer = memo.begin(call_id, response)
        if answer is not None:
            return sent(answer)
        answer = await guarded_run(request, response)
        memo.end(call_id, answer)
        return sent(answer)

    return callback


def now_stamp(node: Node) -> Any:
    """The node clock's current time as a ``builtin_interfaces/Time``."""
    return node.get_clock().now().to_msg()

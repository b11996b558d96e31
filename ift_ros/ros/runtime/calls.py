"""Calls from a worker thread to other nodes, answered on an executor that the waiting thread spins itself.

Why: the answer to a service call is taken by whichever executor spins the client's node. When that is the
node's main executor, the waiting worker is woken by a hand-off between threads (measured here: a stage
experiment called from the orchestrator's worker that way takes 7.6 ms, 5.8 ms when the worker spins the answer
itself). A :class:`Caller` owns a hidden node (``_<node>_calls``, no parameter services, no rosout) and a
``SingleThreadedExecutor`` of its own; its clients and subscriptions belong to that node, and the thread that
waits spins that executor until the answer is there, as rclpy's own client examples do. Nothing polls: the
executor returns as soon as the answer arrives, and between answers it wakes every :data:`PEER_POLL_S` only to
see whether the peer it waits on is still alive.

Every wait is bounded and named in its error (:class:`~ift_ros.ros.errors.GraphError`). With a
:class:`~ift_ros.ros.runtime.liveness.Peer`:

* a peer that is gone when the call starts (the launcher is restarting it) is waited for, up to ``restart_wait_s``
  (the nodes' ``peer_restart_wait_s`` parameter), then called; one that does not come back is named;
* a just restarted peer is called only once it has settled (:data:`~ift_ros.ros.runtime.liveness.ALIVE_SETTLE_S`),
  and one whose beats are late (it may have just died) only once it beats again or is known to be gone;
* a peer that dies while the call is pending ends the wait within about 2 s (its heartbeat timeout plus
  :data:`~.peer_watch.LOSS_CONFIRM_S`), not at the timeout.

A call made with ``resend`` marks its request with a ``call_id`` and sends it again every
:data:`~.sends.RESEND_S` while its answer has not come and the peer instance it went to beats (never to a restarted
one: that would run the work a second time, on a stage that started afresh). The server runs the work once,
answers a repeat of a call still running with ``pending: true`` and one of a call answered with the same answer
(:class:`~ift_ros.ros.runtime.serve.CallMemo`). Why: DDS here can lose service answers between two live nodes, and every
re-send for seconds after (see :mod:`.serve`).

Its parts: whether the peer is there and whether it died (:mod:`.peer_watch`), the requests on the way and their
repeats (:mod:`.sends`), the hidden node (:mod:`.hidden_node`); their names are importable from here as well.
"""

from __future__ import annotations

import math
import threading
import time
import uuid
from collections.abc import Callable
from typing import Any

from rclpy.client import Client
from rclpy.executors import ShutdownException, SingleThreadedExecutor, TimeoutException
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.subscription import Subscription

from ift_ros.ros.errors import GraphError
from ift_ros.ros.runtime.hidden_node import ServoThread, hidden_node
from ift_ros.ros.runtime.liveness import Peer
from ift_ros.ros.runtime.peer_watch import LOSS_CONFIRM_S, PeerWatch, silence, wait_for_peer
from ift_ros.ros.runtime.sends import RESEND_RENEW, RESEND_S, PendingCall, Sends

__all__ = [
    "DEFAULT_RESTART_WAIT_S",
    "DRAIN_ROUNDS",
    "LOSS_CONFIRM_S",
    "PEER_POLL_S",
    "RESEND_RENEW",
    "RESEND_S",
    "Caller",
    "PeerWatch",
    "PendingCall",
    "ServoThread",
    "hidden_node",
    "silence",
]

PEER_POLL_S = 0.05
"""While an answer is pending, how often the waiting thread looks at the peer's heartbeat, s."""

DRAIN_ROUNDS = 4
"""Callbacks delivered at most, without waiting, before a draining :meth:`Caller.spin_until` looks (a handful are
queued at most: its subscriptions keep the last message); it stops at the first look that finds none ready."""

DEFAULT_RESTART_WAIT_S = 10.0
"""Default of the nodes' ``peer_restart_wait_s``: how long a call waits for a peer the launcher restarts, s."""


class Caller:
    """Service calls (and waits for messages) from worker threads of ``node``, answered in the waiting thread.

    Parameters
    ----------
    node : rclpy.node.Node
        The node on whose behalf calls are made (its name, namespace and context are used).
    restart_wait_s : float
        How long a call waits for a peer that is gone when it starts, s (0: fail at once).
    suffix : str
        The hidden node is ``_<node>_<suffix>``.
    executor : SingleThreadedExecutor, optional
        Given, no hidden node is made: the caller uses ``node`` and this executor, which only the calling thread
        spins (a client program such as :class:`~ift_ros.ros.tools.client.GraphClient`).

    Notes
    -----
    One thread spins the private executor at a time (a lock); a second caller waits for it. Never call from the
    thread that spins ``node``'s own executor: use a worker (:func:`~ift_ros.ros.runtime.serve.threaded`).
    """

    def __init__(
        self,
        node: Node,
        *,
        restart_wait_s: float = DEFAULT_RESTART_WAIT_S,
        suffix: str = "calls",
        executor: SingleThreadedExecutor | None = None,
    ) -> None:
        self.restart_wait_s = restart_wait_s
        self._owns = executor is None
        if executor is None:
            self.node, self.executor = hidden_node(node, suffix)
        else:
            self.node, self.executor = node, executor
        self._lock = threading.RLock()
        self._sends = Sends(self.node, self.spin_until)
        self._pending: set[PendingCall] = set()

    @property
    def resent(self) -> int:
        """Requests sent again by ``resend`` calls (each one a request or an answer that was late or lost)."""
        return self._sends.resent

    @property
    def renewed(self) -> int:
        """Clients made anew by ``resend`` calls whose answers stopped coming (:data:`~.sends.RESEND_RENEW`)."""
        return self._sends.renewed

    # -- entities -------------------------------------------------------------------------------------------
    def client(self, srv_type: Any, name: str) -> Client:
        """A client of service ``name`` (resolved like the owner node's names) whose answers this caller takes."""
        return self.node.create_client(srv_type, name)

    def subscription(self, msg_type: Any, topic: str, callback: Callable[[Any], None], qos: QoSProfile) -> Subscription:
        """A subscription whose messages are delivered only while a thread waits in :meth:`spin_until`."""
        return self.node.create_subscription(msg_type, topic, callback, qos)

    # -- waiting --------------------------------------------------------------------------------------------
    def spin_until(
        self, done: Callable[[], bool], timeout_s: float, *, tick_s: float = PEER_POLL_S, drain: bool = False
    ) -> bool:
        """Deliver this caller's answers and messages in the calling thread until ``done()`` or ``timeout_s``;
        returns ``done()``. With ``drain``, what has already arrived is delivered before ``done`` is first asked
        (for a wait on the newest message of a topic)."""
        deadline = time.monotonic() + timeout_s
        with self._lock:
            for _ in range(DRAIN_ROUNDS if drain else 0):
                if not self._deliver_ready():
                    break
            while not done():
                left = deadline - time.monotonic()
                if left <= 0.0 or not self.node.context.ok():
                    return done()
                self.executor.spin_once(timeout_sec=min(left, tick_s))
        return True

    def _deliver_ready(self) -> bool:
        """Run one callback of this caller that is ready now, as ``spin_once(0)`` would; returns whether there was
        one. Why not ``spin_once``: it does not say, and each empty look costs a wait set (about 0.15 ms here), so a
        drain of four looks took 0.6 ms where one finds the queue empty."""
        try:
            handler, _, _ = self.executor.wait_for_ready_callbacks(timeout_sec=0.0)
        except (TimeoutException, ShutdownException):
            return False
        handler()
        exc = handler.exception()
        if exc is not None:
            raise exc
        return True

    def drain(self) -> None:
        """Deliver what has already arrived (the newest message of each subscription), without waiting."""
        self.spin_until(lambda: False, 0.0, drain=True)

    def call(
        self,
        client: Client,
        request: Any,
        timeout_s: float,
        *,
        peer: Peer | None = None,
        discovery_timeout_s: float | None = None,
        resend: bool = False,
    ) -> Any:
        """Call ``client``'s service and return the answer; the calling thread spins until it is there.

        Parameters
        ----------
        client : Client
            Made by :meth:`client`.
        request
            The request message.
        timeout_s : float
            Bound of the answer, s.
        peer : Peer, optional
            The serving node's heartbeat (see the module docstring).
        discovery_timeout_s : float, optional
            Bound of the wait for the service to be discovered, s (default ``timeout_s``).
        resend : bool
            Send the request again while its answer is late (see the module docstring). The request must have a
            ``call_id`` field, which is set here when empty, and the server must answer repeats
            (:class:`~ift_ros.ros.runtime.serve.CallMemo`).

        Raises
        ------
        GraphError
            Naming the service and what did not happen in time.
        """
        return self.result(
            self.send(client, request, timeout_s, peer=peer, discovery_timeout_s=discovery_timeout_s, resend=resend)
        )

    def send(
        self,
        client: Client,
        request: Any,
        timeout_s: float,
        *,
        peer: Peer | None = None,
        discovery_timeout_s: float | None = None,
        resend: bool = False,
    ) -> PendingCall:
        """Send the request of :meth:`call` (same arguments) and return at once; :meth:`result` waits for its
        answer. Several calls may be pending at a time (a sequence whose next request does not depend on the
        answer to the last one: the server works on it while that answer travels); each is re-sent as
        :meth:`call` would, while a thread waits in :meth:`result` for it or for another.

        Raises
        ------
        GraphError
            Naming the service, when its server is gone (and not back in time) or not discovered.
        """
        what = f"call to {client.service_name}"
        if peer is not None:
            wait_for_peer(peer, self.restart_wait_s, what)
        discovery = timeout_s if discovery_timeout_s is None else discovery_timeout_s
        with self._lock:
            if not self.spin_until(self._sends.current(client).service_is_ready, discovery):
                raise GraphError(f"{what}: service not available (waited {discovery:g} s)")
            if resend and not request.call_id:
                request.call_id = uuid.uuid4().hex
            call = PendingCall(
                what=what,
                asked=client,
                request=request,
                deadline=time.monotonic() + timeout_s,
                timeout_s=timeout_s,
                resend=resend,
                watch=PeerWatch(peer) if peer is not None else None,
            )
            self._pending.add(call)
            self._sends.send(call)
        return call

    def wait(self, call: PendingCall, timeout_s: float) -> bool:
        """Wait in this thread, at most ``timeout_s``, for ``call`` (made by :meth:`send`) to be over: answered,
        or failed (its bound passed, its peer died); returns whether it is. Re-sends it while it is late
        (``resend``). :meth:`result` then gives the answer or raises the error."""
        until = time.monotonic() + timeout_s
        with self._lock:
            try:
                while call.answer is None and call.error is None:
                    if not self.node.context.ok():  # else the loop would spin until the deadline, holding up the exit
                        raise GraphError(f"{call.what}: no answer, the process is shutting down")
                    now = time.monotonic()
                    left = call.deadline - now
                    if left <= 0.0:
                        raise GraphError(f"{call.what}: no answer within {call.timeout_s:g} s")
                    if now >= until:
                        return False
                    self._wait_any(call.futures, min(call.next_send - now, left, until - now), call.what, call.watch)
                    call.take_answer()
                    if call.answer is None and time.monotonic() >= call.next_send and call.may_resend():
                        self._sends.resend(call)
            except GraphError as exc:
                call.error = exc
            self.abandon(call)
        return True

    def result(self, call: PendingCall) -> Any:
        """Wait in this thread for the answer to ``call`` (made by :meth:`send`) and return it (see :meth:`wait`).
        Its answer, or the error that ended it, is given once: the call is then over.

        Raises
        ------
        GraphError
            Naming the service and what did not happen in time.
        """
        try:
            self.wait(call, math.inf)
        finally:
            self.abandon(call)  # also when the wait itself was interrupted
        if call.error is not None:
            raise call.error
        exc = call.answer.exception()
        if exc is not None:
            raise GraphError(f"{call.what}: {exc}") from exc
        result = call.answer.result()
        if result is None:
            raise GraphError(f"{call.what}: empty answer (shutting down?)")
        return result

    def abandon(self, call: PendingCall) -> None:
        """Stop waiting for ``call``: an answer that comes later is dropped (the server may still do the work)."""
        with self._lock:
            call.drop_sends()
            self._pending.discard(call)
            if not self._pending:  # the clients replaced meanwhile have no pending request left
                self._sends.retire()

    def _wait_any(self, futures: list[Any], timeout_s: float, what: str, watch: PeerWatch | None) -> bool:
        """Spin until one of ``futures`` is done (True) or ``timeout_s`` (False); raise if ``watch``'s peer died."""
        self.spin_until(lambda: any(f.done() for f in futures) or (watch is not None and watch.lost()), timeout_s)
        if any(f.done() for f in futures):
            return True
        if watch is not None and watch.lost():
            raise GraphError(f"{what}: /{watch.peer.name} went away while the call was pending ({silence(watch.peer)})")
        return False

    def wait_for(
        self, future: Any, timeout_s: float, *, what: str = "the answer", watch: PeerWatch | None = None
    ) -> bool:
        """Spin in this thread until ``future`` is done or ``timeout_s``; returns whether it is done.

        ``watch`` follows the node that will complete the future. A wait resumed several times (in slices, to stay
        responsive to Ctrl-C) passes the same watch each time, so that the instance it follows and the time its
        beats have been late carry over from one slice to the next.

        Raises
        ------
        GraphError
            If that node dies meanwhile (:class:`PeerWatch`).
        """
        return self._wait_any([future], timeout_s, what, watch)

    def destroy(self) -> None:
        """Destroy the hidden node and its executor (nothing when they were given)."""
        if self._owns:
            self.executor.shutdown(timeout_sec=1.0)
            self.node.destroy_node()

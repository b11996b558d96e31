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
  :data:`LOSS_CONFIRM_S`), not at the timeout.

A call made with ``resend`` marks its request with a ``call_id`` and sends it again every :data:`RESEND_S` while
its answer has not come and the peer instance it went to beats (never to a restarted one: that would run the work
a second time, on a stage that started afresh). The server runs the work once, answers a repeat of a call still
running with ``pending: true`` and one of a call answered with the same answer
(:class:`~ift_ros.ros.runtime.serve.CallMemo`). Why: DDS here can lose service answers between two live nodes, and every
re-send for seconds after (see :mod:`.serve`).
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
import uuid
from collections.abc import Callable
from typing import Any

import rclpy
from rclpy.client import Client
from rclpy.executors import ExternalShutdownException, ShutdownException, SingleThreadedExecutor, TimeoutException
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.subscription import Subscription

from ift_ros.ros.errors import GraphError
from ift_ros.ros.runtime.liveness import ALIVE_PERIOD_S, ALIVE_SETTLE_S, LINK_FLOOR_BYTES_PER_S, Peer

PEER_POLL_S = 0.05
"""While an answer is pending, how often the waiting thread looks at the peer's heartbeat, s."""

LOSS_CONFIRM_S = 2 * ALIVE_PERIOD_S
"""How long a pending call's peer must stay silent after its heartbeat timed out before the call gives up, s."""

DRAIN_ROUNDS = 4
"""Callbacks delivered at most, without waiting, before a draining :meth:`Caller.spin_until` looks (a handful are
queued at most: its subscriptions keep the last message); it stops at the first look that finds none ready."""

RESEND_RENEW = 2
"""A ``resend`` call whose last this many sends got no answer at all (not even ``pending``) makes a new client for
the service and sends through it: the answers to the old one may be the ones being lost (seen here for 15 s and
more, while the requests went through)."""

RESEND_S = 1.0
"""A ``resend`` call sends its request again each time this long has passed without its answer, s (an unpaced
experiment or IFT triple takes milliseconds; a repeat of a call still running costs one small answer)."""

DEFAULT_RESTART_WAIT_S = 10.0
"""Default of the nodes' ``peer_restart_wait_s``: how long a call waits for a peer the launcher restarts, s."""


def hidden_node(node: Node, suffix: str) -> tuple[Node, SingleThreadedExecutor]:
    """A hidden node ``_<node>_<suffix>`` beside ``node`` (same namespace and context; no parameter services, no
    rosout, no global remappings) in an executor of its own."""
    hidden = rclpy.create_node(
        f"_{node.get_name()}_{suffix}",
        namespace=node.get_namespace(),
        context=node.context,
        start_parameter_services=False,
        enable_rosout=False,
        use_global_arguments=False,
    )
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(hidden)
    return hidden, executor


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
        self.resent = 0
        """Requests sent again by ``resend`` calls (each one a request or an answer that was late or lost)."""
        self.renewed = 0
        """Clients made anew by ``resend`` calls whose answers stopped coming (:data:`RESEND_RENEW`)."""
        self._renewed: dict[Client, Client] = {}
        self._retired: list[Client] = []
        self._pending: set[PendingCall] = set()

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

    def _wait_peer(self, peer: Peer, what: str) -> None:
        """Before a call: make sure of a peer whose beats are late, wait for one that is gone (restarting) or not
        settled yet."""
        peer.wait_fresh()
        if not peer.known or peer.settled():
            return
        wait = self.restart_wait_s if peer.gone else ALIVE_SETTLE_S + 0.5
        if not peer.wait_back(wait):
            raise GraphError(
                f"{what}: /{peer.name} is gone ({silence(peer)}) and no new instance came back within {wait:g} s "
                "(peer_restart_wait_s)"
            )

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
            self._wait_peer(peer, what)
        discovery = timeout_s if discovery_timeout_s is None else discovery_timeout_s
        with self._lock:
            if not self.spin_until(self._renewed.get(client, client).service_is_ready, discovery):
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
            self._send(call)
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
                        self._resend(call)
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
            self._drop_sends(call)
            self._pending.discard(call)
            if not self._pending:  # the clients replaced meanwhile have no pending request left
                for c in self._retired:
                    self.node.destroy_client(c)
                self._retired.clear()

    @staticmethod
    def _drop_sends(call: PendingCall) -> None:
        """Drop the answers still awaited for ``call``'s sends (from its client's pending requests too)."""
        for f in call.futures:
            if not f.done():
                call.client.remove_pending_request(f)
        call.futures.clear()

    def _send(self, call: PendingCall) -> None:
        """Send ``call``'s request (again) through the client its service is called through now."""
        client = self._renewed.get(call.asked, call.asked)
        if client is not call.client:  # another call replaced it: what was pending on the old one is lost
            self._drop_sends(call)
            call.client = client
        call.futures.append(client.call_async(call.request))
        call.unanswered += 1
        call.next_send = time.monotonic() + RESEND_S if call.resend else math.inf

    def _resend(self, call: PendingCall) -> None:
        """Send a late ``call`` again, through a new client once :data:`RESEND_RENEW` sends got no answer."""
        if call.unanswered >= RESEND_RENEW:
            self.node.get_logger().warning(
                f"{call.what}: no answer to {call.unanswered} sends of call {call.request.call_id}: sending it "
                "through a new client"
            )
            self._renew(call)
        self._send(call)
        self.resent += 1

    def _renew(self, call: PendingCall) -> None:
        """A new client in place of ``call``'s, once it has matched the service (bounded by the call's deadline);
        the requests pending on the old one are dropped with it (it is destroyed once no call is pending)."""
        old = call.client
        fresh = self.client(call.asked.srv_type, call.asked.srv_name)
        self._drop_sends(call)
        if old is not call.asked:
            self._retired.append(old)
        self._renewed[call.asked] = fresh
        self.renewed += 1
        self.spin_until(fresh.service_is_ready, max(call.deadline - time.monotonic(), 0.0))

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


class PendingCall:
    """A request sent by :meth:`Caller.send` whose answer :meth:`Caller.result` waits for (the caller's own
    bookkeeping: what was sent, through which client, and when to send it again)."""

    def __init__(
        self,
        *,
        what: str,
        asked: Client,
        request: Any,
        deadline: float,
        timeout_s: float,
        resend: bool,
        watch: PeerWatch | None,
    ) -> None:
        self.what = what
        self.asked = asked
        """The client the call was made with (a replaced one is looked up by it)."""
        self.client = asked
        """The client the last send went through."""
        self.request = request
        self.deadline = deadline
        self.timeout_s = timeout_s
        self.resend = resend
        self.watch = watch
        self.futures: list[Any] = []
        """The sends whose answers are awaited."""
        self.answer: Any = None
        """The future holding the answer, once it came."""
        self.error: GraphError | None = None
        """What ended the call without an answer (its bound passed, its peer died)."""
        self.unanswered = 0
        """Sends since the last answer of any kind."""
        self.next_send = math.inf

    def take_answer(self) -> None:
        """Take the answers that came: a ``pending`` one only says the server has the call."""
        for f in [f for f in self.futures if f.done()]:
            self.futures.remove(f)
            self.unanswered = 0
            if f.exception() is not None or not getattr(f.result(), "pending", False):
                self.answer = f
                return

    def may_resend(self) -> bool:
        """Whether a send now would reach the instance the call went to (never a restarted one)."""
        return self.watch is None or self.watch.beating()


def silence(peer: Peer) -> str:
    """How long ``peer`` has been silent and what that may mean, for a message: ``no heartbeat for 2.6 s: its
    process ended, ...``, or, when its last beat announced an answer, ``... while its answer of 4.8 MB was in
    flight``."""
    age = f"no heartbeat for {peer.age_s():.1f} s"
    flight = peer.in_flight()
    if flight:
        floor_mbit = 8 * LINK_FLOOR_BYTES_PER_S / 1e6
        return f"{age} while {flight} was in flight, beyond the time it takes at {floor_mbit:g} Mbit/s"
    return f"{age}: its process ended, was stopped or is held up"


class PeerWatch:
    """Whether the instance of ``peer`` that a pending call went to has died.

    The instance is the one beating when the watch is made (or the first heard after). It is taken as gone only
    once its beats stay late for :data:`LOSS_CONFIRM_S` more as seen by the waiting loop: a process that was not
    scheduled for a while (a loaded machine) sees every beat as late when it resumes, until the beats queued
    meanwhile arrive. A restarted node is another instance: it does not revive the call the dead one held.
    """

    def __init__(self, peer: Peer) -> None:
        self.peer = peer
        self.instance = peer.current()
        self._suspect_since: float | None = None

    def beating(self) -> bool:
        """True while the instance the call went to is the one beating, and its last beat is recent (a re-send
        then reaches it; it must never reach a restarted instance, which would run the call again)."""
        return bool(self.instance) and self.peer.current() == self.instance and self.peer.fresh(self.instance)

    def lost(self) -> bool:
        if not self.instance:  # not heard when the wait began: watch the first instance heard
            self.instance = self.peer.current()
        if not (self.peer.gone or (bool(self.instance) and self.peer.stale(self.instance))):
            self._suspect_since = None
            return False
        now = time.monotonic()
        self._suspect_since = now if self._suspect_since is None else self._suspect_since
        return now - self._suspect_since >= LOSS_CONFIRM_S


class ServoThread:
    """A hidden node (``_<node>_<suffix>``) whose callbacks a thread of its own runs, like a servo task: for a
    per-sample exchange that must not wait behind the node's other callbacks, nor rebuild their wait set each
    sample (the controller's lockstep loop).

    Parameters
    ----------
    node : rclpy.node.Node
        The owner (name, namespace, context).
    suffix : str
        Of the hidden node's name.
    """

    def __init__(self, node: Node, *, suffix: str = "servo") -> None:
        self.node, self.executor = hidden_node(node, suffix)
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        """Start the thread (after the node's subscriptions exist)."""
        self._thread = threading.Thread(target=self._spin, daemon=True, name=f"{self.node.get_name()}-servo")
        self._thread.start()

    def _spin(self) -> None:
        with contextlib.suppress(ExternalShutdownException, ShutdownException):
            self.executor.spin()

    def destroy(self) -> None:
        """Stop the thread, destroy the node."""
        self.executor.shutdown(timeout_sec=1.0)
        if self._thread is not None:
            self._thread.join(2.0)
        self.node.destroy_node()

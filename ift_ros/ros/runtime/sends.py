"""A :class:`~ift_ros.ros.runtime.calls.Caller`'s requests on the way: each pending call (:class:`PendingCall`:
what was sent, through which client, when to send it again) and its sends (:class:`Sends`: the first one, the
repeats of a late ``resend`` call, and the client made anew when a service's answers stop coming).

Why a ``resend`` call is sent again, and why through a new client, is in :mod:`.calls`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

from rclpy.client import Client
from rclpy.node import Node

from ift_ros.ros.errors import GraphError
from ift_ros.ros.runtime.peer_watch import PeerWatch

RESEND_RENEW = 2
"""A ``resend`` call whose last this many sends got no answer at all (not even ``pending``) makes a new client for
the service and sends through it: the answers to the old one may be the ones being lost (seen here for 15 s and
more, while the requests went through)."""

RESEND_S = 1.0
"""A ``resend`` call sends its request again each time this long has passed without its answer, s (an unpaced
experiment or IFT triple takes milliseconds; a repeat of a call still running costs one small answer)."""


class PendingCall:
    """A request sent by :meth:`Caller.send <ift_ros.ros.runtime.calls.Caller.send>` whose answer
    :meth:`Caller.result <ift_ros.ros.runtime.calls.Caller.result>` waits for (the caller's own bookkeeping: what
    was sent, through which client, and when to send it again)."""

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

    def drop_sends(self) -> None:
        """Drop the answers still awaited for this call's sends (from its client's pending requests too)."""
        for f in self.futures:
            if not f.done():
                self.client.remove_pending_request(f)
        self.futures.clear()


class Sends:
    """The sends of one caller's calls, through the client each service is called through now.

    Parameters
    ----------
    node : rclpy.node.Node
        The node the caller's clients belong to (a new client is made on it, a replaced one destroyed).
    spin_until : callable
        The caller's ``spin_until(done, timeout_s)``: a new client is waited for until it has matched the service.

    Notes
    -----
    Called with the caller's lock held: one thread at a time.
    """

    def __init__(self, node: Node, spin_until: Callable[[Callable[[], bool], float], bool]) -> None:
        self._node = node
        self._spin_until = spin_until
        self.resent = 0
        """Requests sent again by ``resend`` calls (each one a request or an answer that was late or lost)."""
        self.renewed = 0
        """Clients made anew by ``resend`` calls whose answers stopped coming (:data:`RESEND_RENEW`)."""
        self._renewed: dict[Client, Client] = {}
        self._retired: list[Client] = []

    def current(self, client: Client) -> Client:
        """The client the service of ``client`` is called through now (``client``, or the one made in its place)."""
        return self._renewed.get(client, client)

    def send(self, call: PendingCall) -> None:
        """Send ``call``'s request (again) through the client its service is called through now."""
        client = self.current(call.asked)
        if client is not call.client:  # another call replaced it: what was pending on the old one is lost
            call.drop_sends()
            call.client = client
        call.futures.append(client.call_async(call.request))
        call.unanswered += 1
        call.next_send = time.monotonic() + RESEND_S if call.resend else math.inf

    def resend(self, call: PendingCall) -> None:
        """Send a late ``call`` again, through a new client once :data:`RESEND_RENEW` sends got no answer."""
        if call.unanswered >= RESEND_RENEW:
            self._node.get_logger().warning(
                f"{call.what}: no answer to {call.unanswered} sends of call {call.request.call_id}: sending it "
                "through a new client"
            )
            self._renew(call)
        self.send(call)
        self.resent += 1

    def _renew(self, call: PendingCall) -> None:
        """A new client in place of ``call``'s, once it has matched the service (bounded by the call's deadline);
        the requests pending on the old one are dropped with it (it is destroyed once no call is pending)."""
        old = call.client
        fresh = self._node.create_client(call.asked.srv_type, call.asked.srv_name)
        call.drop_sends()
        if old is not call.asked:
            self._retired.append(old)
        self._renewed[call.asked] = fresh
        self.renewed += 1
        self._spin_until(fresh.service_is_ready, max(call.deadline - time.monotonic(), 0.0))

    def retire(self) -> None:
        """Destroy the clients replaced meanwhile (when no call is pending: none has a request left on them)."""
        for c in self._retired:
            self._node.destroy_client(c)
        self._retired.clear()

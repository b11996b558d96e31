"""Who is there: every node beats on ``~/alive``; a :class:`Peer` follows one node's beats.

A beat also says what the node does (:class:`Heartbeat`, :func:`parse_beat`): ``idle``, ``campaign:<id>``, or
busy with work of a known length, ``experiment:<id>`` and the seconds it has left. A supervisor that probes the
node (:mod:`ift_ros.ros.tools.supervisor`) so tells a node that answers nobody because it is busy from one that is
deaf.

A node that answers with megabytes says so first (:meth:`Heartbeat.answering`): its beats then queue behind the answer
on a slow link, and a :class:`Peer` waits :data:`ALIVE_TIMEOUT_S` plus the time the answer takes at
:data:`LINK_FLOOR_BYTES_PER_S` before it takes the node for gone.

A node that dies is noticed within about :data:`ALIVE_TIMEOUT_S`, not after the DDS participant lease (5 s in the
project's Fast DDS profile, 20 s by default): every node sends a heartbeat on ``~/alive`` naming its process
instance (:func:`announce_alive`), and a caller gives up as soon as the instance it called stops beating, whatever
the call's timeout. (DDS liveliness was tried first: Fast DDS miscounts it when a dead writer leaves discovery, 20 s
after a restart.) A restarted node is another instance; :meth:`Peer.wait_back` lets a caller wait for it, bounded.
"""

from __future__ import annotations

import contextlib
import math
import os
import threading
import time
from dataclasses import dataclass
from typing import Any

from rclpy.callback_groups import CallbackGroup
from rclpy.node import Node
from std_msgs.msg import String

from ift_ros.ros.runtime.qos import ALIVE

ALIVE_PERIOD_S = 0.2
"""Heartbeat period of ``~/alive``, s."""

ALIVE_TIMEOUT_S = 1.5
"""A node whose heartbeat has not been heard for this long is taken as gone, s."""

ALIVE_SUSPECT_S = 2.5 * ALIVE_PERIOD_S
"""A node whose last heartbeat is older than this may have just died: a call waits to know (:meth:`Peer.wait_fresh`),
s."""

ALIVE_SETTLE_S = 0.3
"""A newly heard instance (a restarted node) is called only this long after its first heartbeat, so that its
services are matched too (a request sent before its reader matched would be lost), s."""

ALIVE_TOPIC = "alive"

ANSWERING = "answering"
"""The state of a node whose answer is on its way (``answering:<what>:<bytes>``, :meth:`Heartbeat.answering`)."""

LINK_FLOOR_BYTES_PER_S = 0.5e6
"""The slowest link a campaign is promised to cross (4 Mbit/s): a node that announced an answer of ``n`` bytes is
given ``n / LINK_FLOOR_BYTES_PER_S`` seconds more before its silence counts (its beats wait behind the answer)."""


def answer_grace_s(n_bytes: int) -> float:
    """How much longer than :data:`ALIVE_TIMEOUT_S` a peer sending an answer of ``n_bytes`` may stay silent, s."""
    return max(int(n_bytes), 0) / LINK_FLOOR_BYTES_PER_S


def answering_bytes(state: str) -> int | None:
    """The bytes of the answer an ``answering:<what>:<bytes>`` state announces (None for another state)."""
    head, _, tail = state.rpartition(":")
    if not state.startswith(ANSWERING + ":") or not head:
        return None
    try:
        return max(int(tail), 0)
    except ValueError:
        return None


IDLE = "idle"
"""The state of a node that does nothing it was asked for."""

INSTANCE = f"{os.getpid()}-{time.time_ns()}"
"""This process's instance id, carried by its heartbeats (a restarted node has another)."""


@dataclass(frozen=True)
class Beat:
    """One heartbeat, parsed (:func:`parse_beat`).

    Attributes
    ----------
    instance : str
        The process instance that beat (:data:`INSTANCE` of that process).
    state : str
        What it does: :data:`IDLE`, ``campaign:<id>``, ``experiment:<id>`` ...
    busy_for_s : float
        Seconds the work of ``state`` has left as the node estimates it (0: no bound, e.g. idle or a campaign,
        whose executor keeps serving).
    """

    instance: str
    state: str = IDLE
    busy_for_s: float = 0.0


def parse_beat(data: str) -> Beat:
    """A beat's text (``"<instance> <state> [<busy_for_s>]"``, or the bare instance) as a :class:`Beat`; a field
    that does not parse is left at its default."""
    parts = data.split()
    if not parts:
        return Beat("")
    busy = 0.0
    if len(parts) > 2:
        try:
            busy = float(parts[2])
        except ValueError:
            busy = 0.0
        busy = busy if math.isfinite(busy) and busy > 0.0 else 0.0
    return Beat(parts[0], parts[1] if len(parts) > 1 else IDLE, busy)


class Heartbeat:
    """The heartbeats of one node (:func:`announce_alive`) and the state they carry.

    :meth:`busy` and :meth:`idle` may be called from any thread; the next beat carries the change.
    """

    def __init__(self, publisher: Any) -> None:
        self.publisher = publisher
        self._state = IDLE
        self._until: float | None = None
        self._then_idle = False  # the state ends with its time (an answer's grace)
        self._lock = threading.Lock()

    def busy(self, state: str, for_s: float = 0.0) -> None:
        """The node is now doing ``state`` (no spaces), for about ``for_s`` seconds (0: no bound)."""
        with self._lock:
            self._state = "_".join(state.split()) or IDLE
            self._until = time.monotonic() + for_s if for_s > 0.0 else None
            self._then_idle = False

    def idle(self) -> None:
        """The node has ended what it was doing."""
        self.busy(IDLE)

    def answering(self, what: str, n_bytes: int) -> None:
        """The node is about to send an answer of ``n_bytes`` for ``what`` (no spaces): say so in a beat sent now,
        ahead of the answer, so that a peer whose next beats queue behind it on a slow link waits for them
        (:data:`LINK_FLOOR_BYTES_PER_S`). The state lasts as long as that grace, then the node is idle again."""
        grace = answer_grace_s(n_bytes)
        with self._lock:
            self._state = f"{ANSWERING}:{'_'.join(what.split()) or 'call'}:{int(n_bytes)}"
            self._until = time.monotonic() + grace
            self._then_idle = True
        with contextlib.suppress(Exception):  # the node or context is going away
            self.publisher.publish(String(data=self.text()))

    @property
    def state(self) -> str:
        return self._state

    def text(self) -> str:
        """The beat to send now."""
        with self._lock:
            if self._then_idle and self._until is not None and time.monotonic() >= self._until:
                self._state, self._until, self._then_idle = IDLE, None, False
            state, until = self._state, self._until
        if until is None:
            return f"{INSTANCE} {state}"
        return f"{INSTANCE} {state} {max(until - time.monotonic(), 0.0):.2f}"


def _why_late(gap_s: float, publish_s: float) -> str:
    """Why a heartbeat came ``gap_s`` after the last one, its publish having taken ``publish_s``: the sending (the
    middleware waited for room on a busy link) or this process (not scheduled, or its thread held)."""
    if publish_s > 0.5 * gap_s:
        return f"sending it took {publish_s:.2f} s: the link is busy, this process was not held up"
    return "this process was held up"


def announce_alive(node: Node) -> Heartbeat:
    """Send a heartbeat naming this process instance and what the node does on ``~/alive`` every
    :data:`ALIVE_PERIOD_S`, from a thread of its own (so a busy executor does not look dead); peers holding a
    :class:`Peer` learn when it stops.

    Call it last in a node's constructor, after its services exist. Returns the node's :class:`Heartbeat`.
    """
    pub = node.create_publisher(String, f"~/{ALIVE_TOPIC}", ALIVE)
    heart = Heartbeat(pub)
    context = node.context
    logger = node.get_logger()

    def run() -> None:
        last = time.monotonic()
        while context.ok():
            sent = time.monotonic()
            try:
                pub.publish(String(data=heart.text()))
            except Exception:  # the node or context is going away
                return
            now = time.monotonic()
            if now - last > ALIVE_SUSPECT_S:  # peers may take this process for dead: say so, with the gap and why
                logger.warning(f"heartbeat {now - last:.2f} s after the last one ({_why_late(now - last, now - sent)})")
            last = now
            time.sleep(ALIVE_PERIOD_S)

    threading.Thread(target=run, daemon=True, name=f"{node.get_name()}-alive").start()
    return heart


class Peer:
    """Whether the node ``name`` (e.g. ``"stage"``) is there, from the heartbeats on its ``~/alive``.

    Each process instance of that node is tracked apart: :meth:`current` is the one heard last, and
    :meth:`stale` says whether a given instance has stopped beating (it died; a restarted node is another
    instance). ``gone`` is true when no instance has been heard for :data:`ALIVE_TIMEOUT_S` after one was.
    Before any heartbeat was heard nothing is known: then only the caller's timeout applies.

    The beats are delivered by the executor of ``node``; the other methods may be called from any thread.

    Parameters
    ----------
    node : rclpy.node.Node
        The node that watches (its executor delivers the heartbeats).
    name : str
        The watched node's name, relative (``stage``) or absolute (``/stage``).
    callback_group : CallbackGroup, optional
        For the subscription.
    """

    def __init__(self, node: Node, name: str, *, callback_group: CallbackGroup | None = None) -> None:
        self.name = name.strip("/")
        self._heard: dict[str, float] = {}
        self._grace: dict[str, float] = {}  # an instance's extra silence allowed while its answer is in flight, s
        self._first: dict[str, float] = {}
        self._latest = ""
        self.beat = Beat("")
        """The last beat heard (its state)."""
        self._changed = threading.Condition()
        self._sub = node.create_subscription(
            String, f"{name}/{ALIVE_TOPIC}", self._on_beat, ALIVE, callback_group=callback_group
        )

    def _on_beat(self, m: String) -> None:
        now = time.monotonic()
        beat = parse_beat(m.data)
        self._heard[beat.instance] = now
        answering = answering_bytes(beat.state) is not None
        self._grace[beat.instance] = beat.busy_for_s if answering else 0.0
        self._first.setdefault(beat.instance, now)
        self._latest = beat.instance
        self.beat = beat
        with self._changed:
            self._changed.notify_all()

    @property
    def known(self) -> bool:
        """True once any instance of the node was heard."""
        return bool(self._latest)

    def settled(self) -> bool:
        """True when an instance is beating and was first heard at least :data:`ALIVE_SETTLE_S` ago."""
        inst = self.current()
        return bool(inst) and time.monotonic() - self._first[inst] >= ALIVE_SETTLE_S

    def current(self) -> str:
        """The instance heard last if it is still beating, else ""."""
        latest = self._latest
        return latest if latest and not self.stale(latest) else ""

    def stale(self, instance: str) -> bool:
        """True when ``instance`` was heard and has not been for :data:`ALIVE_TIMEOUT_S` (plus the grace of an
        answer its last beat announced, :meth:`Heartbeat.answering`)."""
        t = self._heard.get(instance)
        return t is not None and time.monotonic() - t > ALIVE_TIMEOUT_S + self._grace.get(instance, 0.0)

    def in_flight(self) -> str:
        """What the instance heard last announced it is sending (``"its answer of 4.8 MB"``), "" when nothing."""
        n = answering_bytes(self.beat.state)
        return "" if n is None else f"its answer of {n / 1e6:.1f} MB"

    def heard(self, instance: str) -> bool:
        """True once ``instance`` has beaten."""
        return instance in self._heard

    def fresh(self, instance: str) -> bool:
        """True when ``instance`` beat within the last :data:`ALIVE_SUSPECT_S`."""
        t = self._heard.get(instance)
        return t is not None and time.monotonic() - t <= ALIVE_SUSPECT_S

    @property
    def alive(self) -> bool:
        """True while some instance of the node is beating."""
        return bool(self.current())

    @property
    def gone(self) -> bool:
        """True when the node was heard and no instance of it is beating now."""
        return bool(self._latest) and not self.current()

    def age_s(self) -> float:
        """Seconds since the instance heard last beat (inf before any beat)."""
        t = self._heard.get(self._latest)
        return math.inf if t is None else time.monotonic() - t

    def ready(self) -> bool:
        """True when a call to the node would be sent at once: an instance is beating, its last beat is recent
        (:data:`ALIVE_SUSPECT_S`) and it has settled (nothing for :meth:`wait_fresh` or :meth:`wait_back` to do)."""
        return self.known and self.age_s() <= ALIVE_SUSPECT_S and self.settled()

    def wait_fresh(self) -> None:
        """If the last beat is older than :data:`ALIVE_SUSPECT_S` (the node may have just died), block until it
        beats again or is taken as gone, at most :data:`ALIVE_TIMEOUT_S`. A call then goes to a live instance, or
        waits for a restarted one, instead of being sent to a dead one and lost."""
        if not self.known or self.age_s() <= ALIVE_SUSPECT_S:
            return
        deadline = time.monotonic() + ALIVE_TIMEOUT_S
        with self._changed:
            while self.age_s() > ALIVE_SUSPECT_S and not self.gone and time.monotonic() < deadline:
                self._changed.wait(ALIVE_PERIOD_S)

    def wait_back(self, timeout_s: float) -> bool:
        """Block until an instance is beating and has settled (:meth:`settled`), at most ``timeout_s`` seconds;
        returns whether one has. Woken by the first beat of a new instance, then sleeps out its settle time."""
        deadline = time.monotonic() + timeout_s
        while not self.settled():
            left = deadline - time.monotonic()
            if left <= 0.0:
                return False
            inst = self.current()
            if inst:  # beating, not settled yet: the rest of its settle time
                time.sleep(min(left, max(ALIVE_SETTLE_S - (time.monotonic() - self._first[inst]), 0.0) + 1e-3))
            else:
                with self._changed:
                    self._changed.wait(min(left, ALIVE_PERIOD_S))
        return True

    def destroy(self, node: Node) -> None:
        """Stop watching (``node`` is the one passed to the constructor)."""
        node.destroy_subscription(self._sub)

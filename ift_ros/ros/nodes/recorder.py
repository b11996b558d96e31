"""The ``/recorder`` node: records every topic of the graph into rosbag2-layout MCAP bags, one bag per campaign.

It discovers topics continuously and subscribes to each with ``raw=True``, so messages arrive as the CDR bytes
DDS delivered and are written without being decoded (:class:`~ift_ros.bag.writer.BagWriter`). A recorder under a
namespace (``/x/recorder``, see :mod:`ift_ros.ros.names`) records only the topics under it, so two graphs on one
domain each get bags of their own graph. Subscriptions copy
their publishers' reliability and durability; the last message of every latched (transient-local) topic is
kept, so a bag opened later still starts with the controller, its realisation and the FRF in force.

Services: ``/recorder/start`` (``ift_ros_msgs/srv/StartBag``) opens a bag, ``/recorder/stop`` (``StopBag``)
closes it and returns per-topic counts. Bag names are confined to ``bags_dir`` (a plain name: letters, digits,
``_ . -``); a bag elsewhere needs an explicit absolute ``path``. A bag started with an ``owner`` (the tuner names
itself) is closed properly if the owner dies before stopping it (its ``~/alive`` liveliness is lost), so a killed
tuner leaves a whole bag and the recorder free for the next campaign. The nodes' ``~/alive`` heartbeats are not
recorded. Writing happens in a worker thread fed by a
queue, so the executor only copies bytes; messages that arrive while the queue is full are counted as dropped.
"""

from __future__ import annotations

import functools
import importlib
import queue
import re
import threading
import time
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ift_ros.bag.writer import BagWriter, qos_profile
from ift_ros.errors import BagError, IftRosError, InvalidParameterError
from ift_ros.ros.names import GRAPH_NODES, qualified, under
from ift_ros.ros.nodes.health import recorder_health
from ift_ros.ros.nodes.options import RecorderOptions
from ift_ros.ros.nodes.recorder_arrivals import Arrivals, shortfall
from ift_ros.ros.runtime import (
    ALIVE_TOPIC,
    DIAGNOSTICS_TOPIC,
    CallMemo,
    Diagnostics,
    Peer,
    announce_alive,
    run_nodes,
    threaded,
)
from ift_ros.ros.runtime.options import declare_options
from ift_ros.ros.runtime.peer_watch import PeerWatch

MATCH_SETTLE_S = 0.5
"""A bag opens no sooner than this after a subscription it records was made (s): the publisher's side of the match
must have caught up too, and the recorder cannot see it."""
DISCOVER_WAITING_S = 0.05
"""While a bag waits to open, the graph is searched for new topics this often (s)."""


def not_recorded(namespace: str) -> list[str]:
    """Default ``exclude`` of the recorder in ``namespace``: the log, and its graph's ``~/alive`` heartbeats and
    ``diagnostics`` (health for a monitor, not campaign data)."""
    return [
        "/rosout",
        qualified(namespace, DIAGNOSTICS_TOPIC),
        *(qualified(namespace, f"{n}/{ALIVE_TOPIC}") for n in GRAPH_NODES),
    ]


NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,99}$")
_REPO = Path(__file__).resolve().parents[3]
DEFAULT_BAGS_DIR = _REPO / "bags" if (_REPO / "pyproject.toml").is_file() else Path.cwd() / "bags"
"""The repository's ``bags/`` in a source checkout, else ``./bags``."""


def bag_directory(bags_dir: Path, name: str, path: str) -> Path:
    """Where a bag goes: ``path`` when given explicitly (absolute), else ``bags_dir/name`` with a plain name.

    Raises
    ------
    BagError
        For a name with separators or ``..``, a relative explicit path, or an existing non-empty directory.
    """
    if path:
        p = Path(path)
        if not p.is_absolute():
            raise BagError(f"path={path!r}: an explicit bag path must be absolute")
    else:
        if not NAME_RE.match(name) or ".." in name:
            raise BagError(f"name={name!r}: a bag name is letters, digits and _ . - (at most 100), no path")
        p = bags_dir / name
    if p.exists() and any(p.iterdir()):
        raise BagError(f"bag directory {p} exists and is not empty")
    return p


def _msg_class(msgtype: str) -> Any:
    pkg, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def _qos_name(policy: Any) -> str:
    return str(policy.name).lower()


class RecorderNode(Node):
    """Records the graph's topics into one bag at a time."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("recorder", **kwargs)
        self._options = declare_options(
            self,
            RecorderOptions,
            defaults={"bags_dir": str(DEFAULT_BAGS_DIR), "exclude": not_recorded(self.get_namespace())},
        )
        start = self._options.current
        self._arrivals = Arrivals()
        self._lock = threading.Lock()
        self._discover_lock = threading.Lock()  # the discovery timer and a starting bag both discover
        self._subs: dict[str, tuple[Any, str, list[dict[str, Any]], bool]] = {}
        self._created: dict[str, float] = {}  # when each subscription was made (time.monotonic)
        self._latched: dict[str, tuple[int, bytes]] = {}
        self._writer: BagWriter | None = None
        self._owner: Peer | None = None  # who started the bag being recorded
        self._owner_watch: PeerWatch | None = None  # whether the instance of it that started the bag died
        self._peers: dict[str, Peer] = {}  # one heartbeat watch per owner name, kept (a handful at most)
        self._stop_lock = threading.Lock()  # one start or stop at a time (service calls, or the owner's death)
        self._queue: queue.Queue[tuple[str, int, bytes] | None] = queue.Queue(maxsize=start.queue_size)
        self.received = self._arrivals.received
        self.dropped = 0
        self._thread = threading.Thread(target=self._drain, daemon=True, name="recorder-writer")
        self._thread.start()
        from ift_ros_msgs.srv import StartBag, StopBag

        group = ReentrantCallbackGroup()  # stopping waits for messages, which must keep arriving meanwhile
        self._group = group
        # threaded: opening waits for subscriptions to match, which needs the executor to keep spinning
        # a start or stop is run once per call_id: the tuner sends it again while its answer is late (see CallMemo)
        self.create_service(
            StartBag, "~/start", threaded(self, self._on_start, memo=CallMemo(self)), callback_group=group
        )
        self.create_service(StopBag, "~/stop", threaded(self, self._on_stop, memo=CallMemo(self)), callback_group=group)
        self.create_timer(start.discovery_period_s, self._discover)
        self.create_timer(0.1, self._watch_owner, callback_group=group)
        self._discover()
        self._alive = announce_alive(self)
        self.diagnostics = Diagnostics(self, lambda: recorder_health(self))
        self.get_logger().info(f"ready: bags under {start.bags_dir} (idle until /recorder/start)")

    def _watch_owner(self) -> None:
        """Close the bag, in a worker thread, when the node that started it has died."""
        owner = self._owner
        if owner is None or self._writer is None:
            return
        watch = self._owner_watch
        # lost: its beats stayed late for a while as this timer sees them (PeerWatch); a recorder that was not
        # scheduled for a while (a loaded machine) sees every beat as late until the queued ones are taken. The likely
        # cause of a bag closed mid-campaign in 2 of 11 runs of tests/ros/test_namespaces.py at load 5-6 on 2 cores
        # (no log kept), when one stale look sufficed
        if watch is None or not watch.lost():
            return
        self._owner = None
        self.get_logger().warning(f"/{owner.name}, which started {self._writer.directory}, is gone: closing the bag")
        threading.Thread(target=self._stop_quietly, daemon=True, name="recorder-orphan-stop").start()

    def _stop_quietly(self) -> None:
        try:
            self.stop_bag()
        except (IftRosError, OSError) as exc:
            self.get_logger().error(f"could not close the bag: {exc}")

    # -- discovery ------------------------------------------------------------------------------------------
    def _discover(self) -> None:
        with self._discover_lock:
            self._discover_locked()

    def _unmatched(self, expect: Sequence[tuple[str, str]] = ()) -> list[str]:
        """What keeps a bag from opening: topics whose subscription has not matched every publisher the graph
        shows yet (once matched, a latched topic's last value is on its way), or was created less than
        :data:`MATCH_SETTLE_S` ago, and the expected ``(topic, node)`` publishers not discovered yet.

        Matching is learnt on each side separately, and a publisher that has not yet learnt of a new subscription
        does not send to it (seen in CI: a bag opened right after its /stage/trace subscription was made missed
        the FRF trace published next). And a node that started a moment ago may not be discovered at all: its
        topics are then missing here, not unmatched (seen under scripts/stress: a bag opened 0.6 s after the
        controller came up had no subscription to its topics, and missed its parameter sets)."""
        now = time.monotonic()
        waiting = [
            topic
            for topic, (sub, _, _, _) in list(self._subs.items())
            if sub is not None
            and (
                sub.get_publisher_count() < len(self.get_publishers_info_by_topic(topic))
                or now - self._created.get(topic, 0.0) < MATCH_SETTLE_S
            )
        ]
        exclude = set(self._options.current.exclude)
        for topic, node in expect:
            if topic in exclude:
                continue
            if topic not in self._subs or node not in {_full_name(i) for i in self.get_publishers_info_by_topic(topic)}:
                waiting.append(f"{topic} from {node}")
        return waiting

    def _discover_locked(self) -> None:
        exclude = set(self._options.current.exclude)
        namespace = self.get_namespace()
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subs or topic in exclude or len(types) != 1 or _hidden(topic):
                continue
            if not under(namespace, topic):  # another graph's (a namespaced recorder records its graph only)
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue  # subscribers only: nothing to record yet
            try:
                cls = _msg_class(types[0])
            except (ImportError, AttributeError, ValueError):
                self.get_logger().warning(f"not recording {topic}: type {types[0]} is not installed")
                self._subs[topic] = (None, types[0], [], False)
                continue
            reliable = all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
            latched = all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
            qos = QoSProfile(
                history=HistoryPolicy.KEEP_LAST,
                depth=1 if latched else 1000,
                reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
            )
            offered = [
                qos_profile(
                    reliability=_qos_name(i.qos_profile.reliability),
                    durability=_qos_name(i.qos_profile.durability),
                    history=_qos_name(i.qos_profile.history),
                    depth=int(i.qos_profile.depth),
                )
                for i in infos
            ]
            sub = self.create_subscription(cls, topic, functools.partial(self._on_message, topic), qos, raw=True)
            self._subs[topic] = (sub, types[0], offered, latched)
            self._created[topic] = time.monotonic()

    # -- data path ------------------------------------------------------------------------------------------
    def _on_message(self, topic: str, data: bytes) -> None:
        t_ns = time.time_ns()
        self._arrivals.heard(topic)
        if self._subs[topic][3]:
            self._latched[topic] = (t_ns, data)
        if self._writer is not None:
            self._arrivals.recorded(topic)
            try:
                self._queue.put_nowait((topic, t_ns, data))
            except queue.Full:
                self.dropped += 1

    def _drain(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                self._queue.task_done()
                return
            topic, t_ns, data = item
            with self._lock:
                w = self._writer
                if w is not None:
                    self._ensure_topic(w, topic)
                    w.write(topic, t_ns, data)
            self._queue.task_done()

    def _ensure_topic(self, w: BagWriter, topic: str) -> None:
        if topic not in w.topics:
            _, msgtype, offered, _ = self._subs[topic]
            w.add_topic(topic, msgtype, offered)

    # -- services -------------------------------------------------------------------------------------------
    def start_bag(
        self, name: str = "", path: str = "", owner: str = "", expect: Sequence[tuple[str, str]] = ()
    ) -> tuple[BagWriter, list[str]]:
        """Open a bag (closing none: a bag must be stopped first).

        With ``owner`` (a node name such as ``/tuner``), the bag is closed when that node dies. ``expect`` names
        ``(topic, node)`` publishers (node: full name, ``/controller``) the bag must hold from its first message on:
        it opens once each is discovered and matched, or after ``match_timeout_s`` with what has.

        Returns
        -------
        writer, unmatched
            The open bag's writer, and what had not matched when it opened (empty: everything had).
        """
        with self._stop_lock:
            return self._start_bag(name, path, owner, expect)

    def _start_bag(
        self, name: str, path: str, owner: str, expect: Sequence[tuple[str, str]]
    ) -> tuple[BagWriter, list[str]]:
        if self._writer is not None:
            raise BagError(f"already recording into {self._writer.directory}; stop it first")
        name = name or datetime.now(UTC).strftime("ift_%Y%m%d_%H%M%S_%f")
        directory = bag_directory(Path(self._options.current.bags_dir), name, path)
        # Every topic's subscription must have matched its publishers before the bag opens: on a loaded machine DDS
        # can take seconds to match an endpoint, and a latched value (the controller in force) that is replaced
        # before the match is never delivered at all (bounded by match_timeout_s; what is left is logged).
        self._discover()
        deadline = time.monotonic() + self._options.current.match_timeout_s
        discovered_at = time.monotonic()
        while (unmatched := self._unmatched(expect)) and time.monotonic() < deadline:
            time.sleep(0.01)
            if time.monotonic() - discovered_at >= DISCOVER_WAITING_S:  # an expected topic may have appeared
                self._discover()
                discovered_at = time.monotonic()
        if unmatched:
            self.get_logger().warning(f"opening {directory} before these topics matched: {', '.join(unmatched)}")
        options = self._options.current
        w = BagWriter(directory, compression=options.compression, flush_interval_s=options.flush_interval_s)
        with self._lock:
            for topic, (t_ns, data) in sorted(self._latched.items()):
                self._ensure_topic(w, topic)
                w.write(topic, t_ns, data)
            self._arrivals.opened()
            self._writer = w
        if owner:
            self._owner = self._peers.get(owner) or Peer(self, owner, callback_group=self._group)
            self._peers[owner] = self._owner
            self._owner_watch = PeerWatch(self._owner)
        self.get_logger().info(f"recording into {directory}" + (f" for {owner}" if owner else ""))
        return w, unmatched

    def stop_bag(
        self, expect: dict[str, int] | None = None
    ) -> tuple[BagWriter, dict[str, int], dict[str, tuple[int, int]]]:
        """Close the open bag once what was published has arrived, the graph has gone quiet, and everything
        queued is written.

        A campaign's last messages (the final experiment's telemetry and trace, the last progress) may still be
        in flight when the tuner asks to stop, and a loaded machine can hold them back for a while. ``expect``
        (topic -> messages published since the bag opened, as the publishers reported them) is waited for; then
        ``quiet_s`` without a message. Both are bounded by ``quiet_timeout_s``, after which the bag is closed
        with what it has.

        Returns
        -------
        writer, counts, missing
            The closed writer, its per-topic message counts, and the expected topics that fell short:
            topic -> (received, expected); empty when the bag is complete.
        """
        expect = dict(expect or {})
        with self._stop_lock:
            if self._writer is None:
                raise BagError("no bag is being recorded")
            options = self._options.current
            missing, account = self._arrivals.settle(expect, quiet_s=options.quiet_s, timeout_s=options.quiet_timeout_s)
            if account:  # say what held the bag open
                self.get_logger().info(account)
            self._queue.join()
            with self._lock:
                w, self._writer = self._writer, None
                w.close()
            self._owner = None
        counts = {t: info.message_count for t, info in w.topics.items()}
        self.get_logger().info(f"closed {w.directory}: {sum(counts.values())} messages on {len(counts)} topics")
        if missing:
            self.get_logger().warning(f"{w.directory} is incomplete: {shortfall(missing)}")
        return w, counts, missing

    def _on_start(self, request: Any, response: Any) -> Any:
        try:
            expect = _pairs(request.expect_topics, request.expect_nodes)
            w, unmatched = self.start_bag(request.name, request.path, request.owner, expect)
        except (IftRosError, OSError) as exc:
            response.success, response.message = False, str(exc)
            return response
        response.success, response.bag_path, response.unmatched = True, str(w.directory), unmatched
        response.message = "recording" + (f"; opened before these matched: {', '.join(unmatched)}" if unmatched else "")
        return response

    def _on_stop(self, request: Any, response: Any) -> Any:
        try:
            expect = _expectation(request.expect_topics, request.expect_counts)
            w, counts, missing = self.stop_bag(expect)
        except (IftRosError, OSError) as exc:
            response.success, response.message = False, str(exc)
            return response
        response.success, response.complete = True, not missing
        response.message = f"{sum(counts.values())} messages on {len(counts)} topics, {self.dropped} dropped" + (
            f"; short of what was published: {shortfall(missing)}" if missing else ""
        )
        response.bag_path = str(w.directory)
        response.topics = list(counts)
        response.message_counts = [int(c) for c in counts.values()]
        response.total_messages = int(sum(counts.values()))
        return response

    def destroy_node(self) -> None:
        if self._writer is not None:
            try:
                self.stop_bag()
            except (IftRosError, OSError) as exc:
                self.get_logger().error(f"could not close the bag: {exc}")
        self._queue.put(None)
        super().destroy_node()


def _hidden(topic: str) -> bool:
    """A hidden topic (a name part starting with ``_``, such as an action's ``_action/feedback``): not recorded, as
    ``ros2 bag record`` does not by default (``/tuner/progress`` carries what the campaign action's feedback does)."""
    return any(part.startswith("_") for part in topic.split("/"))


def _full_name(info: Any) -> str:
    """A publisher's node as a full name (``/ns/node``), from rclpy's ``TopicEndpointInfo``."""
    return f"{info.node_namespace.rstrip('/')}/{info.node_name}"


def _pairs(topics: Sequence[str], nodes: Sequence[str]) -> list[tuple[str, str]]:
    """A StartBag request's ``expect_topics``/``expect_nodes`` as ``(topic, node)`` pairs (validated)."""
    if len(topics) != len(nodes):
        raise InvalidParameterError(
            "expect_nodes", len(nodes), f"must have one node per expect_topics entry ({len(topics)})"
        )
    for field, names in (("expect_topics", topics), ("expect_nodes", nodes)):
        bad = [str(n) for n in names if not str(n).startswith("/")]
        if bad:
            raise InvalidParameterError(field, bad, "must be absolute names (start with '/')")
    return list(zip(topics, nodes, strict=True))


def _expectation(topics: Sequence[str], counts: Sequence[int]) -> dict[str, int]:
    """A StopBag request's ``expect_topics``/``expect_counts`` as topic -> count (validated)."""
    if len(topics) != len(counts):
        raise InvalidParameterError(
            "expect_counts", len(counts), f"must have one count per expect_topics entry ({len(topics)})"
        )
    expect: dict[str, int] = {}
    for t, n in zip(topics, counts, strict=True):
        if not str(t).startswith("/"):
            raise InvalidParameterError("expect_topics", str(t), "must be absolute topic names (start with '/')")
        expect[str(t)] = expect.get(str(t), 0) + int(n)
    return expect


def main(args: Sequence[str] | None = None) -> int:
    return run_nodes([RecorderNode], args)


if __name__ == "__main__":
    raise SystemExit(main())

"""CallMemo a bag: publish its topics with their recorded timing and QoS, as serialized bytes (no decoding).

``ift-ros replay BAG [--rate R] [--topics /a /b] [--start-offset S] [--loop] [--namespace NS]``. Latched topics are
re-published transient-local, so a late subscriber still gets the last controller realisation or FRF. Topics go
out as recorded (a bag of the graph ``/x`` publishes ``/x/stage/trace``); ``--namespace NS`` publishes the graph's
topics under ``NS`` instead (``/x/stage/trace`` -> ``/NS/stage/trace``; ``/`` strips the recorded namespace), to feed
another graph or a tool that listens there.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import rclpy
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import try_shutdown

from ift_ros.bag.reader import BagScan, scan_bag
from ift_ros.errors import BagError, IftRosError, is_interrupt
from ift_ros.ros.names import namespace_of, normalize_namespace, qualified, relative_to


@dataclass(frozen=True)
class ReplayOptions:
    """``rate``: time scale (2 = twice as fast, 0 = as fast as possible); ``topics``: only these (empty: all);
    ``start_offset_s``: skip the first seconds of the bag; ``loop``: start over at the end (``loops`` times,
    0 = until interrupted); ``ack_timeout_s``: at the end, how long to wait for subscribers to acknowledge;
    ``namespace``: publish the graph's topics under this namespace instead of the recorded one (None: as
    recorded)."""

    rate: float = 1.0
    topics: tuple[str, ...] = ()
    start_offset_s: float = 0.0
    loop: bool = False
    loops: int = 0
    ack_timeout_s: float = 10.0
    namespace: str | None = None

    def __post_init__(self) -> None:
        if self.namespace is not None:
            normalize_namespace(self.namespace)  # raises InvalidParameterError
        if not self.rate >= 0.0:
            raise BagError(f"rate={self.rate}: must be >= 0")
        if not 0.0 <= self.ack_timeout_s <= 600.0:
            raise BagError(f"ack_timeout_s={self.ack_timeout_s}: must lie in [0, 600] s")
        if not self.start_offset_s >= 0.0:
            raise BagError(f"start_offset_s={self.start_offset_s}: must be >= 0")


LATCHED_DEPTH, STREAM_DEPTH = 1, 100
"""CallMemo depths: a latched topic keeps its last message; a stream keeps at least 100 for a slow subscriber."""


def _qos(profiles: list[dict[str, Any]]) -> QoSProfile:
    """The replay QoS of a topic from the profiles its publishers offered when recorded. A recorded depth of 0
    means unknown (rosbag2 writes 0 for it): replay then uses :data:`LATCHED_DEPTH` or :data:`STREAM_DEPTH`."""
    first = profiles[0] if profiles else {}
    latched = first.get("durability") == "transient_local"
    recorded = int(first.get("depth", 0) or 0)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=(recorded or LATCHED_DEPTH) if latched else max(recorded, STREAM_DEPTH),
        reliability=ReliabilityPolicy.BEST_EFFORT
        if first.get("reliability") == "best_effort"
        else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def retarget(topic: str, namespace: str | None) -> str:
    """Where a recorded ``topic`` is re-published: as recorded (``namespace`` None), else under ``namespace`` in
    place of the graph namespace it was recorded in (:func:`~ift_ros.ros.names.namespace_of`); a topic of no graph
    (``/rosout``) goes under ``namespace`` whole."""
    if namespace is None:
        return topic
    recorded = namespace_of(topic)
    return qualified(namespace, relative_to(recorded, topic) if recorded else topic)


class ReplayNode(Node):
    """Publishes a scanned bag's messages."""

    def __init__(self, scan: BagScan, options: ReplayOptions, **kwargs: Any) -> None:
        super().__init__("replay", **kwargs)
        self.scan = scan
        self.options = options
        wanted = set(options.topics)
        unknown = wanted - set(scan.topics)
        if unknown:
            raise BagError(f"topics not in the bag: {sorted(unknown)}; it has {sorted(scan.topics)}")
        self.publishers_: dict[str, Any] = {}
        for topic, (msgtype, qos, _) in scan.topics.items():
            if wanted and topic not in wanted:
                continue
            pkg, kind, name = msgtype.split("/")
            cls = getattr(importlib.import_module(f"{pkg}.{kind}"), name)
            self.publishers_[topic] = self.create_publisher(cls, retarget(topic, options.namespace), _qos(qos))
        self.published = 0

    def messages(self) -> list[tuple[int, str, bytes]]:
        msgs = [(m.log_time_ns, m.topic, m.data) for m in self.scan.messages if m.topic in self.publishers_]
        if not msgs:
            return []
        t0 = min(t for t, _, _ in msgs) + int(self.options.start_offset_s * 1e9)
        return sorted((m for m in msgs if m[0] >= t0), key=lambda m: m[0])

    def play_once(self) -> int:
        """Publish every selected message at its recorded time (scaled); returns how many."""
        msgs = self.messages()
        if not msgs:
            return 0
        start_wall = time.monotonic()
        t_first = msgs[0][0]
        n = 0
        for t_ns, topic, data in msgs:
            if self.options.rate > 0.0:
                due = start_wall + (t_ns - t_first) / 1e9 / self.options.rate
                delay = due - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            self.publishers_[topic].publish(data)
            n += 1
        self.published += n
        return n

    def wait_for_delivery(self, timeout_s: float) -> bool:
        """Wait until every matched subscriber has acknowledged everything published (reliable topics), at most
        ``timeout_s`` in all: a writer destroyed earlier drops what a slow subscriber has not taken yet."""
        deadline = time.monotonic() + timeout_s
        for topic, pub in self.publishers_.items():
            left = max(deadline - time.monotonic(), 0.0)
            if not pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
                self.get_logger().warning(f"{topic}: not every subscriber acknowledged within {timeout_s:g} s")
                return False
        return True


def wait_for_subscribers(node: ReplayNode, timeout_s: float) -> None:
    """Give subscribers that are already up a moment to match the new publishers."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if all(p.get_subscription_count() > 0 for p in node.publishers_.values()):
            return
        time.sleep(0.05)


def replay(bag: Path, options: ReplayOptions, *, discovery_s: float = 2.0) -> int:
    """CallMemo ``bag`` (rclpy must not be initialised by the caller); returns the number of messages published."""
    scan = scan_bag(bag)
    rclpy.init()
    try:
        node = ReplayNode(scan, options)
        wait_for_subscribers(node, discovery_s)
        loops = 0
        while True:
            node.play_once()
            loops += 1
            if not options.loop or (options.loops and loops >= options.loops):
                break
        node.wait_for_delivery(options.ack_timeout_s)
        n = node.published
        node.destroy_node()
        return n
    finally:
        try_shutdown()


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("bag", type=Path, help="bag directory (or its .mcap file)")
    p.add_argument("--rate", type=float, default=1.0, help="time scale; 0 = as fast as possible")
    p.add_argument("--topics", nargs="*", default=[], help="only these topics")
    p.add_argument("--start-offset", type=float, default=0.0, help="skip the first seconds")
    p.add_argument("--loop", action="store_true", help="start over at the end")
    p.add_argument("--loops", type=int, default=0, help="with --loop: how many times (0 = until Ctrl-C)")
    p.add_argument(
        "--namespace",
        default=None,
        metavar="NS",
        help="publish the graph's topics under NS instead of the recorded namespace ('/': none)",
    )
    p.add_argument(
        "--wait-subscribers", type=float, default=2.0, help="wait up to this long for subscribers to match, s"
    )
    p.add_argument(
        "--ack-timeout",
        type=float,
        default=10.0,
        help="at the end, wait up to this long for subscribers to acknowledge every message (reliable topics), s",
    )


def run(ns: argparse.Namespace) -> int:
    try:
        opts = ReplayOptions(
            ns.rate, tuple(ns.topics), ns.start_offset, ns.loop, ns.loops, ns.ack_timeout, ns.namespace
        )
        n = replay(ns.bag, opts, discovery_s=ns.wait_subscribers)
    except BaseException as exc:
        if is_interrupt(exc):  # also a Ctrl-C that rclpy's C++ layer turned into another error
            return 130
        if isinstance(exc, IftRosError):
            print(f"replay: {exc}", file=sys.stderr)
            return 2
        raise
    print(f"replayed {n} messages from {ns.bag}")
    return 0


def main(args: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="ift-ros replay", description=__doc__)
    add_arguments(p)
    return run(p.parse_args(args))


if __name__ == "__main__":
    raise SystemExit(main())

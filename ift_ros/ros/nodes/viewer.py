"""The ``viewer`` node: serves the running graph live over the Foxglove WebSocket protocol (``foxglove-sdk``).

``python -m ift_ros.ros.nodes.viewer --ros-args -p port:=8765`` (``scripts/launch.py --view [PORT]`` starts it).
It subscribes to the topics of :data:`~ift_ros.ros.view.VIEWED` with ``raw=True`` and hands the CDR bytes, as DDS
delivered them, to one Foxglove channel per topic (``cdr`` messages, ``ros2msg`` schema: the complete definition
text of the installed ``.msg`` files, as in the recorder's bags), so the layout of ``share/`` works live and on a bag.

It costs the graph little and never holds a publisher back: a subscription callback only admits the message
(telemetry at most ``telemetry_hz`` per second, :class:`~ift_ros.ros.view.RateGate`) and puts it on a bounded queue
(``queue_size``); a full queue drops the message and counts it. A worker thread logs from the queue to the server,
which keeps at most ``backlog`` messages per client and drops a stalled client's oldest. A client that subscribes to a
latched topic is sent its last message again. The server listens on ``host`` (``127.0.0.1`` unless given on purpose).
Its parameters (:class:`~ift_ros.ros.nodes.options.ViewerOptions`) are read at start-up only.
"""

from __future__ import annotations

import importlib
import queue
import threading
import time
from collections.abc import Sequence
from typing import Any

import foxglove
from foxglove.websocket import ServerListener
from rclpy.node import Node

from ift_ros.bag.msgdefs import definition
from ift_ros.errors import InvalidParameterError
from ift_ros.ros.names import qualified
from ift_ros.ros.nodes.options import ViewerOptions
from ift_ros.ros.runtime import run_nodes
from ift_ros.ros.runtime.options import declare_options
from ift_ros.ros.runtime.qos import DISPLAY, LATCHED, STREAM, TRACES
from ift_ros.ros.view import VIEWED, RateGate, ViewedTopic, channel_metadata, schema_text


def _msg_class(msgtype: str) -> Any:
    pkg, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


_QOS = {"latched": LATCHED, "stream": STREAM, "traces": TRACES, "display": DISPLAY}
READY_LINE = "viewer: serving"
"""Start of the line the viewer logs once its server listens: ``viewer: serving ws://HOST:PORT (N channels)``."""


class ViewerNode(Node):
    """Serves the graph's topics over the Foxglove WebSocket protocol."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("viewer", **kwargs)
        options = declare_options(self, ViewerOptions).current  # read-only: fixed while it serves
        host, port, telemetry_hz = options.host, options.port, options.telemetry_hz
        self.received = 0
        """Messages the subscriptions delivered (the telemetry's included, shown or not)."""
        self.dropped = 0
        """Admitted messages the full queue dropped."""
        self.logged = 0
        """Messages handed to the server."""
        self._queue: queue.Queue[tuple[str, int, bytes]] = queue.Queue(maxsize=options.queue_size)
        self._stop = threading.Event()
        self._latched: dict[str, tuple[int, bytes]] = {}
        self._lock = threading.Lock()
        self._fox = foxglove.Context()
        self._channels: dict[str, Any] = {}
        self._gates: dict[str, RateGate] = {}
        self._subs: list[Any] = []
        ns = self.get_namespace()
        for t in VIEWED:
            topic = qualified(ns, t.name)
            md = definition(t.msgtype)
            self._channels[topic] = foxglove.Channel(
                topic,
                message_encoding="cdr",
                schema=foxglove.Schema(name=md.msgtype, encoding="ros2msg", data=schema_text(md.text).encode()),
                context=self._fox,
                metadata=channel_metadata(t, telemetry_hz),
            )
            if t.decimated:
                self._gates[topic] = RateGate(telemetry_hz)
            self._subs.append(
                self.create_subscription(_msg_class(t.msgtype), topic, self._receiver(topic, t), _QOS[t.qos], raw=True)
            )
        self._by_id = {ch.id(): topic for topic, ch in self._channels.items()}
        self._thread = threading.Thread(target=self._drain, daemon=True, name="viewer-log")
        self._thread.start()
        try:
            self.server = foxglove.start_server(
                name=f"ift-ros {ns}",
                host=host,
                port=port,
                context=self._fox,
                server_listener=_Resend(self),
                message_backlog_size=options.backlog,
            )
        except RuntimeError as exc:  # FoxgloveError: the port is taken, the host is not an address here
            self._stop.set()
            raise InvalidParameterError("host/port", f"{host}:{port}", f"cannot serve there: {exc}") from None
        where = f"ws://{host}:{self.server.port}"
        self.get_logger().info(f"{READY_LINE} {where} ({len(self._channels)} channels, telemetry {telemetry_hz:g}/s)")
        if host not in ("127.0.0.1", "localhost", "::1"):
            self.get_logger().warning(f"the view listens on {host}: reachable beyond this host")

    def _receiver(self, topic: str, viewed: ViewedTopic) -> Any:
        gate = self._gates.get(topic)
        latched = viewed.qos == "latched"

        def receive(data: bytes) -> None:
            self.received += 1
            if gate is not None and not gate.admit(time.monotonic()):
                return
            t_ns = time.time_ns()
            if latched:
                with self._lock:
                    self._latched[topic] = (t_ns, data)
            self._offer(topic, t_ns, data)

        return receive

    def _offer(self, topic: str, t_ns: int, data: bytes) -> None:
        try:
            self._queue.put_nowait((topic, t_ns, data))
        except queue.Full:
            self.dropped += 1

    def resend(self, channel_id: int) -> None:
        """Queue the last message of a latched channel again (a client has just subscribed to it)."""
        topic = self._by_id.get(channel_id, "")
        with self._lock:
            last = self._latched.get(topic)
        if last is not None:
            self._offer(topic, *last)

    def _drain(self) -> None:
        while not self._stop.is_set():
            try:
                topic, t_ns, data = self._queue.get(timeout=0.1)
            except queue.Empty:
                continue
            self._channels[topic].log(data, log_time=t_ns)
            self.logged += 1

    def destroy_node(self) -> None:
        shown = ", ".join(f"{t}: {g.passed} of {g.passed + g.held}" for t, g in self._gates.items())
        self.get_logger().info(
            f"viewer: {self.received} received, {self.logged} messages served, {self.dropped} dropped; shown {shown}"
        )
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.server.stop()
        super().destroy_node()


class _Resend(ServerListener):
    """Server listener: a subscription to a latched channel gets that channel's last message."""

    def __init__(self, viewer: ViewerNode) -> None:
        self._viewer = viewer

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self._viewer.resend(int(channel.id))


def main(args: Sequence[str] | None = None) -> int:
    return run_nodes([ViewerNode], args)


if __name__ == "__main__":
    raise SystemExit(main())

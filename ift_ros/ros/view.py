"""What the live view serves: the graph's topics as Foxglove channels, and how often each is shown.

Each :class:`ViewedTopic` becomes one channel of the Foxglove WebSocket server of the ``viewer`` node
(:mod:`ift_ros.ros.nodes.viewer`), named as the topic is on the graph (``/stage/trace``, ``/x/stage/trace`` under a
namespace), with the message's ROS 2 type as its schema (``ros2msg``: the complete ``.msg`` text, as the recorder's
bags hold it) and the CDR bytes DDS delivered as its messages (``cdr``). A panel made on the live view so reads a
bag's channel the same way.

The stage's telemetry (a batch per ``telemetry_batch`` loop samples, thousands per second when the stage runs as fast
as it can) is shown at most ``max_rate_hz`` batches per second per topic (:class:`RateGate`); the channel's
metadata says so. Every other topic is shown whole. Nothing here imports rclpy.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from ift_ros.errors import InvalidParameterError
from ift_ros.ros.names import qualified

QOS_NAMES = ("latched", "stream", "traces", "display")
"""The profiles of :mod:`ift_ros.ros.runtime.qos` a viewed topic's subscription takes, by name."""

TELEMETRY_HZ = 20.0
"""Default display rate of ``/stage/telemetry``, batches per second."""


@dataclass(frozen=True)
class ViewedTopic:
    """One topic of the graph the view serves.

    Attributes
    ----------
    name : str
        Relative to the graph's namespace (``stage/trace``; ``diagnostics``).
    msgtype : str
        ROS 2 message type, ``pkg/msg/Name``.
    qos : str
        The subscription's profile, one of :data:`QOS_NAMES`: the publisher's (a latched topic's last message
        reaches the view when it starts), or ``display`` (best effort) for a topic it shows a sample of.
    decimated : bool
        Shown at most the viewer's ``telemetry_hz`` messages per second (:class:`RateGate`); else every message.
    """

    name: str
    msgtype: str
    qos: str
    decimated: bool = False

    def __post_init__(self) -> None:
        if self.qos not in QOS_NAMES:
            raise InvalidParameterError("qos", self.qos, f"must be one of {QOS_NAMES}")


VIEWED = (
    ViewedTopic("stage/telemetry", "ift_ros_msgs/msg/TelemetryBatch", "display", decimated=True),
    ViewedTopic("stage/trace", "ift_ros_msgs/msg/Trace", "traces"),
    ViewedTopic("controller/params", "ift_ros_msgs/msg/ControllerParams", "latched"),
    ViewedTopic("controller/realisation", "ift_ros_msgs/msg/ControllerRealisation", "latched"),
    ViewedTopic("orchestrator/frf", "ift_ros_msgs/msg/Frf", "latched"),
    ViewedTopic("tuner/progress", "ift_ros_msgs/msg/TuningProgress", "stream"),
    ViewedTopic("tuner/sensitivity", "ift_ros_msgs/msg/SensitivityCheck", "stream"),
    ViewedTopic("tuner/campaign", "ift_ros_msgs/msg/CampaignInfo", "latched"),
    ViewedTopic("diagnostics", "diagnostic_msgs/msg/DiagnosticArray", "stream"),
)
"""The topics the view serves: the stage's telemetry and traces, the controller's applied sets, the measured FRF,
the tuner's progress, campaign and the |S| of every set it judged on the FRF, every node's health. Not served: the
lockstep exchange (one message per loop sample), the ``~/alive`` heartbeats and the log."""


def channel_topics(namespace: str) -> list[str]:
    """The absolute channel (= topic) names the view advertises for a graph in ``namespace``."""
    return [qualified(namespace, t.name) for t in VIEWED]


def channel_metadata(topic: ViewedTopic, telemetry_hz: float) -> dict[str, str]:
    """The channel's metadata: its ROS type and, for a decimated topic, the display rate."""
    meta = {"ros_type": topic.msgtype, "decimation": "none: every message"}
    if topic.decimated:
        meta["decimation"] = f"at most {telemetry_hz:g} messages/s shown, the others dropped (the bag keeps all)"
    return meta


_MSG_LINE = re.compile(r"^MSG: ([A-Za-z0-9_]+)/msg/([A-Za-z0-9_]+)$", re.MULTILINE)


def schema_text(ros2msg: str) -> str:
    """A complete ``ros2msg`` definition (:func:`ift_ros.bag.msgdefs.definition`) with each dependency's header
    written ``MSG: pkg/Name``, as the ``.msg`` fields name other packages' types (``std_msgs/Header header``).

    Foxglove resolves a field's type by the exact name in a ``MSG:`` line: with ``MSG: std_msgs/msg/Header`` it
    cannot decode a ``diagnostic_msgs/msg/DiagnosticArray``. Types of the same package, named without a package in
    the field, resolve either way.
    """
    return _MSG_LINE.sub(r"MSG: \1/\2", ros2msg)


def check_telemetry_hz(telemetry_hz: float) -> float:
    """``telemetry_hz`` if it is a rate the view can keep (finite, > 0, at most 1000 /s).

    Raises
    ------
    InvalidParameterError
        Otherwise.
    """
    if not (isinstance(telemetry_hz, float | int) and math.isfinite(telemetry_hz) and 0.0 < telemetry_hz <= 1000.0):
        raise InvalidParameterError("telemetry_hz", telemetry_hz, "must lie in (0, 1000] messages/s")
    return float(telemetry_hz)


class RateGate:
    """Lets at most ``rate_hz`` events per second through: one passes when at least ``1 / rate_hz`` s have gone
    since the last one that passed.

    Parameters
    ----------
    rate_hz : float
        Events per second, checked by :func:`check_telemetry_hz`.
    """

    def __init__(self, rate_hz: float) -> None:
        self.period_s = 1.0 / check_telemetry_hz(rate_hz)
        self._last_s = -math.inf
        self.passed = 0
        self.held = 0

    def admit(self, now_s: float) -> bool:
        """Whether the event at ``now_s`` (a monotonic clock, s) is shown; counts both outcomes."""
        if now_s - self._last_s >= self.period_s:
            self._last_s = now_s
            self.passed += 1
            return True
        self.held += 1
        return False

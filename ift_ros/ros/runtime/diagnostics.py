"""Health on ``diagnostics`` (``diagnostic_msgs/DiagnosticArray``), the convention rqt_robot_monitor and Foxglove
read: each node publishes one ``DiagnosticStatus`` about itself every :data:`DIAGNOSTICS_PERIOD_S`.

The status is named by the node's full name (``/stage``, ``/x/stage``), its ``hardware_id`` is the process
instance of the heartbeats (:data:`~ift_ros.ros.runtime.liveness.INSTANCE`), and its values are what the node's
``report()`` returns: a level (``OK``, ``WARN``, ``ERROR``), a one-line message and key-value pairs. Every node
reports at least :data:`KEYS`. The topic is relative (``/diagnostics``, or ``/NS/diagnostics`` in a namespaced
graph, as the graph's other topics), and it is published from a thread of its own, like the heartbeats, so a busy
executor does not silence it; ``report`` must therefore read only what is safe to read from another thread.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

from ift_ros.ros.runtime.liveness import INSTANCE
from ift_ros.ros.runtime.qos import STREAM

DIAGNOSTICS_TOPIC = "diagnostics"
DIAGNOSTICS_PERIOD_S = 1.0
"""How often each node publishes its status, s (diagnostic_updater's default period)."""

KEYS = ("state", "last_experiment", "interlock_trips", "missed_deadlines", "controller_version")
"""The values every node's status carries ("" or 0 where a node has nothing to say)."""

LEVELS = {"OK": DiagnosticStatus.OK, "WARN": DiagnosticStatus.WARN, "ERROR": DiagnosticStatus.ERROR}


@dataclass(frozen=True)
class Health:
    """One node's status: ``level`` one of :data:`LEVELS`, ``message`` one line, ``values`` key -> value."""

    level: str = "OK"
    message: str = ""
    values: Mapping[str, object] = field(default_factory=dict)


def status_msg(node: Node, health: Health) -> DiagnosticStatus:
    """``health`` as the node's ``DiagnosticStatus`` (every key of :data:`KEYS` present, in that order first)."""
    values = {k: health.values.get(k, "") for k in KEYS} | dict(health.values)
    return DiagnosticStatus(
        level=LEVELS[health.level],
        name=node.get_fully_qualified_name(),
        message=health.message,
        hardware_id=INSTANCE,
        values=[KeyValue(key=str(k), value=str(v)) for k, v in values.items()],
    )


class Diagnostics:
    """Publish ``report()`` on ``diagnostics`` every ``period_s`` from a thread of its own (see the module
    docstring); :meth:`publish` sends one at once (after a change worth telling, e.g. an interlock trip).

    Parameters
    ----------
    node : rclpy.node.Node
    report : callable
        ``report() -> Health``; an exception in it is published as an ``ERROR`` status naming it.
    period_s : float
    """

    def __init__(self, node: Node, report: Callable[[], Health], *, period_s: float = DIAGNOSTICS_PERIOD_S) -> None:
        self._node = node
        self._report = report
        self._pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, STREAM)
        self._lock = threading.Lock()
        self.published = 0
        context = node.context

        def run() -> None:
            while context.ok():
                try:
                    self.publish()
                except Exception:  # the node or context is going away
                    return
                time.sleep(period_s)

        threading.Thread(target=run, daemon=True, name=f"{node.get_name()}-diagnostics").start()

    def health(self) -> Health:
        """What ``report()`` says now (an ``ERROR`` naming its exception if it raises)."""
        try:
            return self._report()
        except Exception as exc:
            return Health("ERROR", f"health report failed: {exc!r}")

    def publish(self) -> None:
        """Publish the node's status now."""
        msg = DiagnosticArray(status=[status_msg(self._node, self.health())])
        msg.header.stamp = self._node.get_clock().now().to_msg()
        with self._lock:
            self._pub.publish(msg)
            self.published += 1

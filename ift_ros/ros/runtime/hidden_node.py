"""Hidden nodes beside a node, each in an executor of its own: the one a
:class:`~ift_ros.ros.runtime.calls.Caller` takes its answers on, and a :class:`ServoThread`'s.

A hidden node (``_<node>_<suffix>``) has the owner's namespace and context, no parameter services, no rosout and no
global remappings: its entities are the owner's, only spun elsewhere.
"""

from __future__ import annotations

import contextlib
import threading

import rclpy
from rclpy.executors import ExternalShutdownException, ShutdownException, SingleThreadedExecutor
from rclpy.node import Node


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

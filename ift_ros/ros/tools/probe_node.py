"""The launcher's own node on the graph's domain, from which it sees services and peers, brings the managed nodes
up and probes every node; made once, on first use, and destroyed last, once the nodes are stopped."""

from __future__ import annotations

import os
from typing import Any

from ift_ros.ros.tools.discovery import set_discovery
from ift_ros.ros.tools.launch_options import LaunchOptions

EXIT_BOUND_S = 5.0
"""How long the launcher may take to exit once its nodes are stopped, s (then its stacks go to stderr, exit 1)."""


class ProbeNode:
    """The probe node of a launch with ``options`` (its domain and discovery).

    Hidden (``_`` first), with no parameter services and no rosout.

    Why it is kept: destroying it right after readiness, while the graph's participants were still discovering one
    another, once never returned (rclpy's ``destroy_node`` on the CPU holding the GIL, in a loop of 150
    launch-then-SIGINT cycles): the launcher then runs no Python code at all, so its Ctrl-C never acts.

    Parameters
    ----------
    options : LaunchOptions

    Attributes
    ----------
    bound_close : bool
        Whether :meth:`close` is bounded by :data:`EXIT_BOUND_S` (the launcher as its own process).
    """

    def __init__(self, options: LaunchOptions) -> None:
        self._options = options
        self._node: Any = None
        self.bound_close = False

    def get(self) -> Any:
        """The node (an ``rclpy`` node in a context of its own), made on the first call."""
        if self._node is None:
            import rclpy
            from rclpy.context import Context
            from rclpy.signals import SignalHandlerOptions

            o = self._options
            set_discovery(o.discovery, o.static_peers, interface=o.interface)
            ctx = Context()
            rclpy.init(context=ctx, domain_id=o.domain_id, signal_handler_options=SignalHandlerOptions.NO)
            self._node = rclpy.create_node(
                f"_ift_ros_launch_probe_{os.getpid()}",
                context=ctx,
                start_parameter_services=False,
                enable_rosout=False,
            )
        return self._node

    def close(self) -> None:
        """Destroy the node (if made) and its context; with :attr:`bound_close` within :data:`EXIT_BOUND_S`, past which
        the process's stacks go to stderr and it exits 1 (faulthandler's watchdog: it fires while a destroy holds the
        GIL)."""
        import rclpy

        from ift_ros.ros.runtime import bound_exit, cancel_bound_exit

        node, self._node = self._node, None
        if node is not None:
            ctx = node.context
            if self.bound_close:
                bound_exit(EXIT_BOUND_S)
            node.destroy_node()
            rclpy.shutdown(context=ctx)
            if self.bound_close:
                cancel_bound_exit()

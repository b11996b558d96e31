"""A server node spun by a thread of its own and a :class:`~ift_ros.ros.runtime.Caller` on a second node, on a
fresh domain: two node processes' worth of ROS in one test process."""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Callable, Iterator
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from ift_ros.ros.runtime import Caller
from ift_ros.ros.runtime.serve import shutdown_pool
from ift_ros.testing.domains import fresh_domain_id


@contextlib.contextmanager
def server_and_caller(setup: Callable[[Node], Any]) -> Iterator[tuple[Any, Caller, threading.Thread]]:
    """Yield (what ``setup(server)`` returned, the caller, the thread that spins the server, ``server-executor``);
    ``setup`` makes the server's services before it spins."""
    context = Context()
    rclpy.init(context=context, domain_id=fresh_domain_id(), signal_handler_options=SignalHandlerOptions.NO)
    server = rclpy.create_node("server", context=context)
    made = setup(server)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(server)

    def spin() -> None:
        with contextlib.suppress(ExternalShutdownException):
            executor.spin()

    spinner = threading.Thread(target=spin, daemon=True, name="server-executor")
    spinner.start()
    client = rclpy.create_node("client", context=context)
    caller = Caller(client)
    try:
        yield made, caller, spinner
    finally:
        executor.shutdown(timeout_sec=1.0)
        shutdown_pool(server)
        caller.destroy()
        client.destroy_node()
        server.destroy_node()
        rclpy.shutdown(context=context)

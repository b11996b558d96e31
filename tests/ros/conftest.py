"""Fixtures for the ROS 2 tests: an isolated DDS graph and an rclpy context per test.

The isolation (own ``ROS_DOMAIN_ID``, discovery limited to this host) is set in the environment at import of
this conftest, i.e. before any test can call ``rclpy.init``, and is passed to ``rclpy.init`` explicitly too.
Tests that start a graph (nodes in-process or the launcher) take a fresh domain from :func:`domain_id`.
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Iterator

import pytest

from ift_ros.ros_env import ensure_ament_prefix_path

# 100..199: away from the default domain 0 that interactive sessions use; one per test process.
TEST_DOMAIN_ID = int(os.environ.get("IFT_ROS_TEST_DOMAIN_ID", str(100 + os.getpid() % 100)))
os.environ["ROS_DOMAIN_ID"] = str(TEST_DOMAIN_ID)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_STATIC_PEERS", None)
ensure_ament_prefix_path()


@pytest.fixture(scope="session")
def ros_domain_id() -> int:
    """The DDS domain the ROS tests of this process use."""
    return TEST_DOMAIN_ID


@pytest.fixture
def ros_context(ros_domain_id: int) -> Iterator[object]:
    """A fresh, initialised rclpy context (not the global one), shut down after the test."""
    import rclpy
    from rclpy.context import Context

    assert os.environ["ROS_DOMAIN_ID"] == str(ros_domain_id)
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    try:
        yield context
    finally:
        if context.ok():
            rclpy.shutdown(context=context)


_DOMAINS = itertools.count()


def domain_is_busy(domain: int, listen_s: float = 0.4) -> bool:
    """True if another participant's topics or nodes show on ``domain`` within ``listen_s`` (a graph another run
    left behind, or one of a concurrent test session). Discovery on localhost takes ~0.1 s, rarely more than 0.4 s."""
    import time

    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = rclpy.create_node(f"ift_ros_domain_probe_{os.getpid()}", context=ctx)
        own = {"/rosout", "/parameter_events"}
        deadline = time.monotonic() + listen_s
        busy = False
        while time.monotonic() < deadline and not busy:
            busy = any(t not in own for t, _ in node.get_topic_names_and_types()) or any(
                n != node.get_name() for n in node.get_node_names()
            )
            time.sleep(0.01)
        node.destroy_node()
        return busy
    finally:
        rclpy.shutdown(context=ctx)


def fresh_domain_id() -> int:
    """A domain in [1, 101] that no other test of this process uses (spread over processes by the pid) and on which
    no node is running (a graph left behind by another run would answer this test's calls)."""
    for _ in range(101):
        domain = 1 + (os.getpid() * 37 + next(_DOMAINS)) % 101
        if not domain_is_busy(domain):
            return domain
    raise RuntimeError("every ROS domain 1..101 has nodes on it")


@pytest.fixture
def domain_id() -> int:
    """A fresh ``ROS_DOMAIN_ID`` for one test's graph."""
    return fresh_domain_id()

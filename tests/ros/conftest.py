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


def fresh_domain_id() -> int:
    """A domain in [1, 101] that no other test of this process uses (spread over processes by the pid)."""
    return 1 + (os.getpid() * 37 + next(_DOMAINS)) % 101


@pytest.fixture
def domain_id() -> int:
    """A fresh ``ROS_DOMAIN_ID`` for one test's graph."""
    return fresh_domain_id()

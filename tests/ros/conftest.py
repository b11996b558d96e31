"""Fixtures for the ROS 2 tests: an isolated DDS graph and an rclpy context per test.

The isolation (own ``ROS_DOMAIN_ID``, discovery limited to this host) is set in the environment at import of
this conftest, i.e. before any test can call ``rclpy.init``, and is passed to ``rclpy.init`` explicitly too.
Tests that start a graph (nodes in-process or the launcher) take a fresh domain from :func:`domain_id`
(:func:`ift_ros.testing.domains.fresh_domain_id`; ``IFT_ROS_TEST_DOMAINS=LO-HI`` confines every domain of the run).
"""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest

from ift_ros.testing.domains import fresh_domain_id, isolate_process, own_domain_id

# one per test process (each xdist worker its own), under a machine-wide lock: ift_ros/testing/domains.py
TEST_DOMAIN_ID = isolate_process(own_domain_id())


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


@pytest.fixture
def domain_id() -> int:
    """A fresh ``ROS_DOMAIN_ID`` for one test's graph."""
    return fresh_domain_id()

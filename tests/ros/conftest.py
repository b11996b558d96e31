"""Fixtures for the ROS 2 tests: an isolated DDS graph and an rclpy context per test.

The isolation (own ``ROS_DOMAIN_ID``, discovery limited to this host) is set in the environment at import of
this conftest, i.e. before any test can call ``rclpy.init``, and is passed to ``rclpy.init`` explicitly too.
Tests that start a graph (nodes in-process or the launcher) take a fresh domain from :func:`domain_id`.
"""

from __future__ import annotations

import fcntl
import itertools
import os
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from ift_ros.ros_env import ensure_ament_prefix_path, ensure_fastdds_profile

# 100..199: away from the default domain 0 that interactive sessions use; one per test process.
TEST_DOMAIN_ID = int(os.environ.get("IFT_ROS_TEST_DOMAIN_ID", str(100 + os.getpid() % 100)))
os.environ["ROS_DOMAIN_ID"] = str(TEST_DOMAIN_ID)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_STATIC_PEERS", None)
ensure_ament_prefix_path()
ensure_fastdds_profile()  # LOCALHOST through the loopback profile, as every ift-ros process has it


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


GRAPH_DOMAINS = range(1, 100)
"""Domains for the tests' graphs: disjoint from the processes' own 100..199."""
LOCK_DIR = Path(tempfile.gettempdir())
_held: dict[int, int] = {}  # domain -> the open lock file's descriptor, held until this process exits
_order = itertools.count()


def _lock_domain(domain: int) -> bool:
    """Take the machine-wide lock of ``domain`` for this process (kept until it exits); False if another process
    holds it. Concurrent test processes (a second pytest, scripts/faults_table.py) so never share a domain."""
    if domain in _held:
        return True
    fd = os.open(LOCK_DIR / f"ift_ros_test_domain_{domain}.lock", os.O_CREAT | os.O_RDWR, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        return False
    _held[domain] = fd
    return True


def domain_is_busy(domain: int, listen_s: float = 0.5) -> bool:
    """True if another participant's topics or nodes show on ``domain`` within ``listen_s`` (a graph a killed run
    left behind: processes of live test runs are kept off the domain by its lock). Returns as soon as one shows;
    discovery on localhost takes ~0.1 s, so the full ``listen_s`` is only spent on a free domain."""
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
    """A domain of :data:`GRAPH_DOMAINS` that this process holds the lock of and on which no node is running.

    A domain this process has not used yet is preferred (a graph it closed a moment ago may still be leaving the
    domain); once it holds them all it takes them again in turn. The start is spread over processes by the pid."""
    n = len(GRAPH_DOMAINS)
    start = os.getpid() * 37
    candidates = [GRAPH_DOMAINS[(start + i) % n] for i in range(n)]
    new = [d for d in candidates if d not in _held]
    for domain in new:
        if _lock_domain(domain) and not domain_is_busy(domain):
            return domain
    mine = sorted(_held)
    for i in range(len(mine)):
        domain = mine[(next(_order) + i) % len(mine)]
        if not domain_is_busy(domain):
            return domain
    raise RuntimeError(f"no free ROS domain in {GRAPH_DOMAINS.start}..{GRAPH_DOMAINS.stop - 1}")


@pytest.fixture
def domain_id() -> int:
    """A fresh ``ROS_DOMAIN_ID`` for one test's graph."""
    return fresh_domain_id()

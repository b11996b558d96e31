"""Time bounds of the whole suite (pytest-timeout; the default bound and the method are in pyproject.toml), and
``pytest.approx`` without a hidden absolute tolerance, and this checkout first on the children's ``PYTHONPATH``.

A test marked ``ros`` may start graphs, launchers and client processes: it gets :data:`ROS_TIMEOUT_S`; an endurance
run (``soak``) :data:`SOAK_TIMEOUT_S`. A test's own ``@pytest.mark.timeout(...)`` wins.

``pytest.approx(x, rel=r)`` also accepts anything within 1e-12 of ``x`` (its default ``abs``), and this project's
costs are 1e-19..1e-12 m^2 and its positions 1e-9 m: every such comparison would pass whatever the value. Here
``approx`` has no absolute tolerance unless a test states one (``abs=``).
"""

from __future__ import annotations

import os

import pytest
from _pytest.approx import ApproxScalar

from ift_ros.testing.graphs import checkout_path

ApproxScalar.DEFAULT_ABSOLUTE_TOLERANCE = 0.0
# every child process of the suite (the launcher, the CLI, the scripts) imports the ift_ros under test
os.environ["PYTHONPATH"] = checkout_path()

ROS_TIMEOUT_S = 900.0
"""A graph test: several campaigns, graph start-ups and shutdowns on a busy 2-core machine."""
SOAK_TIMEOUT_S = 3600.0


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if item.get_closest_marker("timeout") is not None:
            continue
        if item.get_closest_marker("soak") is not None:
            item.add_marker(pytest.mark.timeout(SOAK_TIMEOUT_S))
        elif item.get_closest_marker("ros") is not None:
            item.add_marker(pytest.mark.timeout(ROS_TIMEOUT_S))
    for item in items:
        if shares_fixtures(item):
            item.add_marker(pytest.mark.xdist_group(item.path.as_posix()))
    items[:] = graph_modules_first(items)


def shares_fixtures(item: pytest.Item) -> bool:
    """True if ``item`` uses a fixture set up once for its module (or class, or package).

    pytest-xdist (``scripts/test``, ``--dist loadgroup``) keeps such a module on one worker, so that the fixture (a
    graph, started in seconds) starts once; every other test goes to whichever worker is free."""
    info = getattr(item, "_fixtureinfo", None)
    if info is None:
        return False
    return any(defs and defs[-1].scope in ("module", "class", "package") for defs in info.name2fixturedefs.values())


def graph_modules_first(items: list[pytest.Item]) -> list[pytest.Item]:
    """The modules with a graph test (marker ``ros``: the longest ones) first, each module's tests in their order.

    pytest-xdist (``scripts/test``) hands the tests out in this order: the long ones start first and the short ones
    fill the end, so that no worker is left alone with a long test at the end of the run."""
    graph = {item.path for item in items if item.get_closest_marker("ros") is not None}
    return sorted(items, key=lambda item: item.path not in graph)  # stable: the order within a module is kept

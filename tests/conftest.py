"""Time bounds of the whole suite (pytest-timeout; the default bound and the method are in pyproject.toml).

A test marked ``ros`` may start graphs, launchers and client processes: it gets :data:`ROS_TIMEOUT_S`; an endurance
run (``soak``) :data:`SOAK_TIMEOUT_S`. A test's own ``@pytest.mark.timeout(...)`` wins.
"""

from __future__ import annotations

import pytest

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

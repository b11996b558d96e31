"""CallMemo's QoS from a bag's recorded profiles: a recorded depth of 0 (unknown) gives a sensible depth and no
rclpy warning ("A zero depth with KEEP_LAST doesn't make sense")."""

from __future__ import annotations

import warnings

import pytest
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

from ift_ros.ros.tools.replay import LATCHED_DEPTH, STREAM_DEPTH, _qos

pytestmark = pytest.mark.ros


@pytest.mark.parametrize(
    ("profile", "depth", "durability"),
    [
        ({"durability": "transient_local", "reliability": "reliable", "depth": 0}, LATCHED_DEPTH, "TRANSIENT_LOCAL"),
        ({"durability": "transient_local", "reliability": "reliable", "depth": 3}, 3, "TRANSIENT_LOCAL"),
        ({"durability": "volatile", "reliability": "reliable", "depth": 0}, STREAM_DEPTH, "VOLATILE"),
        ({"durability": "volatile", "reliability": "best_effort", "depth": 1000}, 1000, "VOLATILE"),
        ({}, STREAM_DEPTH, "VOLATILE"),
    ],
)
def test_replay_qos_without_a_zero_depth_warning(profile: dict[str, object], depth: int, durability: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # rclpy's zero-depth UserWarning would fail here
        qos = _qos([profile] if profile else [])
    assert qos.depth == depth and qos.durability == DurabilityPolicy[durability]
    want = ReliabilityPolicy.BEST_EFFORT if profile.get("reliability") == "best_effort" else ReliabilityPolicy.RELIABLE
    assert qos.reliability == want

"""What the live view serves, offline: the channels' names under a namespace, the telemetry's display rate, the
metadata that states it, and the schema text Foxglove resolves."""

from __future__ import annotations

import math
import re

import pytest

from ift_ros.bag.msgdefs import definition
from ift_ros.errors import InvalidParameterError
from ift_ros.ros.view import VIEWED, RateGate, ViewedTopic, channel_metadata, channel_topics, schema_text


def test_the_gate_lets_one_event_through_per_period() -> None:
    gate = RateGate(20.0)  # one per 0.05 s
    times_s = [0.0, 0.03, 0.06, 0.09, 0.12, 0.16, 0.2]
    assert [gate.admit(t) for t in times_s] == [True, False, True, False, True, False, True]
    assert (gate.passed, gate.held) == (4, 3)


@pytest.mark.parametrize("rate_hz", [0.0, -1.0, math.nan, math.inf, 1001.0])
def test_a_rate_the_view_cannot_keep_is_refused_by_name(rate_hz: float) -> None:
    with pytest.raises(InvalidParameterError, match="telemetry_hz"):
        RateGate(rate_hz)


def test_a_viewed_topic_takes_a_known_profile() -> None:
    with pytest.raises(InvalidParameterError, match="qos"):
        ViewedTopic("stage/trace", "ift_ros_msgs/msg/Trace", "best_effort")


def test_channels_are_the_graphs_topics_under_its_namespace() -> None:
    root, ns = channel_topics("/"), channel_topics("/lab/x")
    assert "/stage/telemetry" in root and "/tuner/progress" in root and "/diagnostics" in root
    assert ns == [f"/lab/x{t}" for t in root]


def test_only_the_telemetry_is_decimated_and_its_metadata_says_at_what_rate() -> None:
    assert [t.name for t in VIEWED if t.decimated] == ["stage/telemetry"]
    for t in VIEWED:
        meta = channel_metadata(t, 12.5)
        assert meta["ros_type"] == t.msgtype
        assert ("12.5 messages/s" in meta["decimation"]) == t.decimated


def test_every_viewed_type_is_installed_with_its_definition() -> None:
    for t in VIEWED:
        assert definition(t.msgtype).text.strip()


def test_a_dependency_is_headed_by_the_name_its_field_uses() -> None:
    text = schema_text(definition("diagnostic_msgs/msg/DiagnosticArray").text)
    headers = re.findall(r"^MSG: (\S+)$", text, re.MULTILINE)
    assert "std_msgs/Header" in headers and "diagnostic_msgs/DiagnosticStatus" in headers
    assert not [h for h in headers if "/msg/" in h]
    assert "\nstd_msgs/Header header" in text.split("=" * 80)[0]  # the top-level text is unchanged

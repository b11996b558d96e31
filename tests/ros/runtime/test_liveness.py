"""ift_ros.ros.runtime.liveness: what a heartbeat says (its state, the seconds its work has left) and how a beat's
text is read back, old bare-instance beats included."""

from __future__ import annotations

import pytest

pytestmark = pytest.mark.ros

from ift_ros.ros.runtime.liveness import IDLE, INSTANCE, Beat, Heartbeat, parse_beat  # noqa: E402


@pytest.mark.parametrize(
    ("text", "beat"),
    [
        ("123-456", Beat("123-456", IDLE, 0.0)),  # a bare instance: idle, no bound
        ("123-456 idle", Beat("123-456", IDLE, 0.0)),
        ("123-456 campaign:wafer_stage-001", Beat("123-456", "campaign:wafer_stage-001", 0.0)),
        ("123-456 experiment:901 19.50", Beat("123-456", "experiment:901", 19.5)),
        ("123-456 experiment:901 nan", Beat("123-456", "experiment:901", 0.0)),  # unreadable: no bound
        ("123-456 experiment:901 -3", Beat("123-456", "experiment:901", 0.0)),
        ("123-456 experiment:901 soon", Beat("123-456", "experiment:901", 0.0)),
        ("", Beat("", IDLE, 0.0)),
    ],
)
def test_a_beat_is_read_back(text: str, beat: Beat) -> None:
    assert parse_beat(text) == beat


def test_a_heartbeat_says_what_the_node_does_and_for_how_long() -> None:
    heart = Heartbeat(publisher=None)
    assert heart.text() == f"{INSTANCE} idle"
    heart.busy("experiment:901", 20.0)
    beat = parse_beat(heart.text())
    assert (beat.instance, beat.state) == (INSTANCE, "experiment:901")
    assert 19.0 < beat.busy_for_s <= 20.0  # the seconds left, counted down from the call
    heart.busy("campaign: with spaces")  # no bound; a state never splits the beat
    assert parse_beat(heart.text()) == Beat(INSTANCE, "campaign:_with_spaces", 0.0)
    heart.idle()
    assert parse_beat(heart.text()) == Beat(INSTANCE, IDLE, 0.0)

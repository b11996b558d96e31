"""ift_ros.ros.runtime.liveness: what a heartbeat says (its state, the seconds its work has left), how a beat's
text is read back, old bare-instance beats included, and how long a peer announcing an answer may stay silent."""

from __future__ import annotations

import time

import pytest

pytestmark = pytest.mark.ros

from std_msgs.msg import String  # noqa: E402

from ift_ros.ros.runtime.calls import silence  # noqa: E402
from ift_ros.ros.runtime.liveness import (  # noqa: E402
    IDLE,
    INSTANCE,
    Beat,
    Heartbeat,
    Peer,
    answering_bytes,
    parse_beat,
)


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


@pytest.mark.parametrize(
    ("state", "n_bytes"),
    [
        ("answering:experiment:7:4800000", 4_800_000),
        ("answering:experiments:3:0", 0),
        ("answering:experiment:7:lots", None),  # unreadable: not an announcement
        ("answering:", None),
        ("experiment:7", None),
        (IDLE, None),
    ],
)
def test_an_announced_answer_is_read_back(state: str, n_bytes: int | None) -> None:
    assert answering_bytes(state) == n_bytes


class _Publisher:
    def __init__(self) -> None:
        self.sent: list[str] = []

    def publish(self, m: String) -> None:
        self.sent.append(m.data)


def test_an_answer_is_announced_in_a_beat_sent_at_once_and_lasts_its_time_at_the_slowest_link() -> None:
    pub = _Publisher()
    heart = Heartbeat(publisher=pub)
    heart.answering("experiment:7", 4_800_000)
    assert len(pub.sent) == 1  # sent now, ahead of the answer, not at the next period
    beat = parse_beat(pub.sent[0])
    assert beat.state == "answering:experiment:7:4800000"
    assert 9.5 < beat.busy_for_s <= 9.6  # 4.8 MB at 0.5 MB/s (4 Mbit/s)
    heart.answering("experiment:8", 25_000)  # 0.05 s at the floor rate, then idle again
    time.sleep(0.08)
    assert parse_beat(heart.text()) == Beat(INSTANCE, IDLE, 0.0)


class _Node:
    """What a :class:`Peer` asks of its node: a subscription (the beats are handed to it here by hand)."""

    def create_subscription(self, *args: object, **kwargs: object) -> None:
        return None


def test_a_peer_whose_answer_is_in_flight_is_given_the_time_it_takes_and_named_so_when_silent_beyond(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    now = [100.0]
    monkeypatch.setattr(time, "monotonic", lambda: now[0])  # the clock liveness reads
    peer = Peer(_Node(), "stage")  # type: ignore[arg-type]
    peer._on_beat(String(data="1-1 idle"))
    now[0] = 101.6  # 1.6 s of silence: over ALIVE_TIMEOUT_S (1.5 s)
    assert peer.stale("1-1") and peer.gone
    assert silence(peer) == "no heartbeat for 1.6 s: its process ended, was stopped or is held up"
    peer._on_beat(String(data="1-1 answering:experiment:7:4800000 9.60"))
    now[0] = 101.6 + 11.0  # within 1.5 s + 9.6 s
    assert not peer.stale("1-1") and peer.alive and peer.in_flight() == "its answer of 4.8 MB"
    now[0] = 101.6 + 11.2
    assert peer.stale("1-1")
    assert silence(peer) == (
        "no heartbeat for 11.2 s while its answer of 4.8 MB was in flight, beyond the time it takes at 4 Mbit/s"
    )
    peer._on_beat(String(data="1-1 idle"))  # the next plain beat ends the grace
    now[0] += 1.6
    assert peer.stale("1-1")

"""What the recorder has heard, counted by hand: per topic in all and since a bag opened, what falls short of an
expectation, and the wait before a bag closes (quiet, timed out, told in words)."""

from __future__ import annotations

import re
import time

from ift_ros.ros.nodes.recorder_arrivals import Arrivals, shortfall


def test_messages_are_counted_in_all_and_since_the_bag_opened() -> None:
    arrivals = Arrivals()
    assert arrivals.last_topic == ""
    for topic in ("/a", "/a", "/b"):
        arrivals.heard(topic)
    arrivals.recorded("/a")
    arrivals.opened()  # a bag opens: what it holds is counted from none
    arrivals.heard("/a")
    arrivals.recorded("/a")
    assert arrivals.received == {"/a": 3, "/b": 1}
    assert arrivals.since_open == {"/a": 1}
    assert arrivals.last_topic == "/a"
    assert arrivals.missing({"/a": 1, "/b": 2, "/c": 1}) == {"/b": (0, 2), "/c": (0, 1)}
    assert shortfall({"/b": (0, 2), "/a": (1, 3)}) == "/a 1 of 3, /b 0 of 2"


def test_a_bag_met_and_quiet_closes_at_once_and_a_fresh_message_holds_it_for_quiet_s() -> None:
    arrivals = Arrivals()
    arrivals.recorded("/a")
    arrivals.last_s = time.monotonic() - 10.0
    t0 = time.monotonic()
    assert arrivals.settle({"/a": 1}, quiet_s=0.5, timeout_s=30.0) == ({}, "")
    assert time.monotonic() - t0 < 0.5
    arrivals.heard("/a")
    t0 = time.monotonic()
    assert arrivals.settle({"/a": 1}, quiet_s=0.3, timeout_s=30.0) == ({}, "")
    assert 0.3 <= time.monotonic() - t0 < 1.0


def test_a_wait_that_times_out_says_what_fell_short_and_the_last_topic() -> None:
    arrivals = Arrivals()
    arrivals.heard("/a")
    arrivals.recorded("/a")
    arrivals.last_s = time.monotonic() - 10.0
    missing, account = arrivals.settle({"/a": 3}, quiet_s=0.1, timeout_s=1.2)
    assert missing == {"/a": (1, 3)}
    told = re.fullmatch(
        r"stop waited (\d+\.\d\d) s: expected messages short: /a 1 of 3, last message (\d+\.\d\d) s ago, "
        r"last topic /a",
        account,
    )
    assert told is not None, account
    waited_s, ago_s = float(told[1]), float(told[2])
    assert 1.2 <= waited_s < 3.0 and abs(ago_s - (10.0 + waited_s)) <= 0.05, account

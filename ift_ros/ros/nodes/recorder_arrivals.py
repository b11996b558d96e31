"""What the recorder has heard: messages per topic in all and since the open bag opened, the last one's topic and
time, and the wait before a bag closes for what was published to arrive and the graph to go quiet.

Plain: no rclpy; the recorder's subscriptions report each message (:meth:`Arrivals.heard`).
"""

from __future__ import annotations

import time

POLL_S = 0.02
"""How often a closing bag looks again for the messages it waits for (s)."""
TELL_AFTER_S = 1.0
"""A wait longer than this is told in the log, with what held the bag open (s)."""
Missing = dict[str, tuple[int, int]]
"""Topic -> (messages received, messages expected), for the topics that fell short."""


def shortfall(missing: Missing) -> str:
    """``missing`` (topic -> (received, expected)) in words, by topic: ``/a 1 of 3, /b 0 of 1``."""
    return ", ".join(f"{t} {got} of {want}" for t, (got, want) in sorted(missing.items()))


class Arrivals:
    """The messages the recorder received.

    Attributes
    ----------
    received : dict of str to int
        Messages per topic since the recorder started.
    since_open : dict of str to int
        Messages per topic recorded since the open bag was opened.
    last_s : float
        When the last message came (``time.monotonic()``), s; the start before any.
    last_topic : str
        Its topic ("" before any).
    """

    def __init__(self) -> None:
        self.last_s = time.monotonic()
        self.last_topic = ""
        self.received: dict[str, int] = {}
        self.since_open: dict[str, int] = {}

    def heard(self, topic: str) -> None:
        """A message on ``topic`` came."""
        self.last_s = time.monotonic()
        self.last_topic = topic
        self.received[topic] = self.received.get(topic, 0) + 1

    def recorded(self, topic: str) -> None:
        """A message on ``topic`` goes into the open bag."""
        self.since_open[topic] = self.since_open.get(topic, 0) + 1

    def opened(self) -> None:
        """A bag opened: count its messages from none."""
        self.since_open = {}

    def missing(self, expect: dict[str, int]) -> Missing:
        """Topics of ``expect`` with fewer messages received since the bag opened: topic -> (received, expected)."""
        return {t: (self.since_open.get(t, 0), n) for t, n in expect.items() if self.since_open.get(t, 0) < n}

    def settle(
        self, expect: dict[str, int], *, quiet_s: float, timeout_s: float
    ) -> tuple[dict[str, tuple[int, int]], str]:
        """Wait, in this thread, until ``expect`` (topic -> messages published since the bag opened) has arrived and
        then ``quiet_s`` (s) passed without a message; at most ``timeout_s`` (s) in all.

        Returns
        -------
        missing, account
            What of ``expect`` fell short (:meth:`missing`), and what held the bag open in words when the wait was
            longer than :data:`TELL_AFTER_S` ("" otherwise).
        """
        t0 = time.monotonic()
        deadline = t0 + timeout_s
        met_at = None
        while time.monotonic() < deadline:
            if met_at is None and not self.missing(expect):
                met_at = time.monotonic()
            if met_at is not None and time.monotonic() - self.last_s >= quiet_s:
                break
            time.sleep(POLL_S)
        missing = self.missing(expect)
        if time.monotonic() - t0 <= TELL_AFTER_S:
            return missing, ""
        return missing, (
            f"stop waited {time.monotonic() - t0:.2f} s: expected messages "
            + (f"in after {met_at - t0:.2f} s" if met_at is not None else f"short: {shortfall(missing)}")
            + f", last message {time.monotonic() - self.last_s:.2f} s ago, last topic {self.last_topic}"
        )

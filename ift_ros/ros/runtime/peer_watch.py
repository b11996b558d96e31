"""Whether the peer a call goes to is there before the call, and whether the instance it went to died while the
call is pending; and how its silence is worded in an error.

Used by :class:`~ift_ros.ros.runtime.calls.Caller` (and by clients that wait on a goal's result, such as
:class:`~ift_ros.ros.tools.campaign_goal.CampaignGoal`).
"""

from __future__ import annotations

import time

from ift_ros.ros.errors import GraphError
from ift_ros.ros.runtime.liveness import ALIVE_PERIOD_S, ALIVE_SETTLE_S, LINK_FLOOR_BYTES_PER_S, Peer

LOSS_CONFIRM_S = 2 * ALIVE_PERIOD_S
"""How long a pending call's peer must stay silent after its heartbeat timed out before the call gives up, s."""


def wait_for_peer(peer: Peer, restart_wait_s: float, what: str) -> None:
    """Before a call: make sure of a peer whose beats are late, wait for one that is gone (restarting, up to
    ``restart_wait_s``) or not settled yet.

    Raises
    ------
    GraphError
        Naming ``what`` and the peer, when it does not come back in time.
    """
    peer.wait_fresh()
    if not peer.known or peer.settled():
        return
    wait = restart_wait_s if peer.gone else ALIVE_SETTLE_S + 0.5
    if not peer.wait_back(wait):
        raise GraphError(
            f"{what}: /{peer.name} is gone ({silence(peer)}) and no new instance came back within {wait:g} s "
            "(peer_restart_wait_s)"
        )


def silence(peer: Peer) -> str:
    """How long ``peer`` has been silent and what that may mean, for a message: ``no heartbeat for 2.6 s: its
    process ended, ...``, or, when its last beat announced an answer, ``... while its answer of 4.8 MB was in
    flight``."""
    age = f"no heartbeat for {peer.age_s():.1f} s"
    flight = peer.in_flight()
    if flight:
        floor_mbit = 8 * LINK_FLOOR_BYTES_PER_S / 1e6
        return f"{age} while {flight} was in flight, beyond the time it takes at {floor_mbit:g} Mbit/s"
    return f"{age}: its process ended, was stopped or is held up"


class PeerWatch:
    """Whether the instance of ``peer`` that a pending call went to has died.

    The instance is the one beating when the watch is made (or the first heard after). It is taken as gone only
    once its beats stay late for :data:`LOSS_CONFIRM_S` more as seen by the waiting loop: a process that was not
    scheduled for a while (a loaded machine) sees every beat as late when it resumes, until the beats queued
    meanwhile arrive. A restarted node is another instance: it does not revive the call the dead one held.
    """

    def __init__(self, peer: Peer) -> None:
        self.peer = peer
        self.instance = peer.current()
        self._suspect_since: float | None = None

    def beating(self) -> bool:
        """True while the instance the call went to is the one beating, and its last beat is recent (a re-send
        then reaches it; it must never reach a restarted instance, which would run the call again)."""
        return bool(self.instance) and self.peer.current() == self.instance and self.peer.fresh(self.instance)

    def lost(self) -> bool:
        if not self.instance:  # not heard when the wait began: watch the first instance heard
            self.instance = self.peer.current()
        if not (self.peer.gone or (bool(self.instance) and self.peer.stale(self.instance))):
            self._suspect_since = None
            return False
        now = time.monotonic()
        self._suspect_since = now if self._suspect_since is None else self._suspect_since
        return now - self._suspect_since >= LOSS_CONFIRM_S

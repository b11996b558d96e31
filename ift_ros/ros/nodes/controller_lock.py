"""The controller's campaign lock: which tuner instance holds ``campaign.id``, whether a set may touch the controller
while it does, and when the lock is to be dropped because that tuner is gone.

:class:`CampaignLock` is given the parameter changes (anything with ``name`` and ``value``) and the tuner's liveness
(a :class:`~ift_ros.ros.runtime.Peer`); it has no node of its own: the controller reads and sets its parameters and
logs.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any, Protocol

from ift_ros.ros import params

CLAIM_HEARD_WITHIN_S = 5.0
"""A claim naming a tuner instance that has not beaten within this long is dropped (a claim of a dead tuner), s."""


class Change(Protocol):
    """One parameter of a set (an :class:`rclpy.parameter.Parameter`)."""

    @property
    def name(self) -> str: ...

    @property
    def value(self) -> Any: ...


class Tuner(Protocol):
    """The tuner's liveness as the lock reads it (:class:`~ift_ros.ros.runtime.Peer`)."""

    def current(self) -> str: ...

    def stale(self, instance: str) -> bool: ...

    def heard(self, instance: str) -> bool: ...


def refusal(campaign: str, changes: Sequence[Change], version: int) -> str:
    """Why ``changes`` may not touch the controller now ("" if they may): ``campaign`` (its ``campaign.id``; "" for
    none) owns it, and the set changes a controller parameter without naming that campaign. ``version`` is the
    controller version it keeps."""
    touched = [p.name for p in changes if p.name in params.NAMES]
    named = [p.value for p in changes if p.name == params.CAMPAIGN_ID]
    if not campaign or not touched or (named and named[-1] == campaign):
        return ""
    return (
        f"{', '.join(touched)}: the controller belongs to campaign {campaign}, which is running; wait for it to "
        "end, or cancel it (ros2 service call /tuner/cancel std_srvs/srv/Trigger); "
        f"the controller keeps version {version}"
    )


class CampaignLock:
    """The tuner instance that holds ``campaign.id``.

    Attributes
    ----------
    instance : str or None
        The instance that took it ("" until heard; None when no campaign holds the controller).
    since_s : float
        When it was taken or let go (``time.monotonic()``), s.
    """

    def __init__(self) -> None:
        self.instance: str | None = None
        self.since_s = 0.0

    def applied(self, changes: Sequence[Change], tuner: Tuner) -> list[str]:
        """Note the ``campaign.id`` values in an accepted set, in order (its ``campaign.owner`` when it names one,
        else the tuner heard now), and return them ("": let go)."""
        ids = []
        for p in changes:
            if p.name == params.CAMPAIGN_ID:
                owner = [str(q.value) for q in changes if q.name == params.CAMPAIGN_OWNER]
                self.instance = (owner[-1] if owner and owner[-1] else tuner.current()) if p.value else None
                self.since_s = time.monotonic()
                ids.append(str(p.value))
        return ids

    def gone(self, campaign: str, tuner: Tuner) -> bool:
        """Whether the lock of ``campaign`` (the ``campaign.id`` in force, "" for none) is to be dropped: the
        instance that took it has stopped beating, or was never heard within :data:`CLAIM_HEARD_WITHIN_S`. A claim
        that named no instance takes the tuner heard now."""
        instance = self.instance
        if instance is None or not campaign:
            return False
        if not instance:
            self.instance = tuner.current()
            return False
        return tuner.stale(instance) or (
            not tuner.heard(instance) and time.monotonic() - self.since_s > CLAIM_HEARD_WITHIN_S
        )

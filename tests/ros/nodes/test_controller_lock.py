"""The controller's campaign lock on stand-ins: which sets it refuses (the reason written out by hand), which tuner
instance it holds after a set, and when it lets go of a tuner that is gone."""

from __future__ import annotations

import time
from types import SimpleNamespace

import pytest

from ift_ros.ros.nodes.controller_lock import CLAIM_HEARD_WITHIN_S, CampaignLock, refusal

pytestmark = pytest.mark.ros


def _p(name: str, value: object) -> SimpleNamespace:
    return SimpleNamespace(name=name, value=value)


class _Tuner:
    def __init__(self, current: str = "t1", stale: bool = False, heard: bool = True) -> None:
        self._current, self._stale, self._heard = current, stale, heard

    def current(self) -> str:
        return self._current

    def stale(self, _instance: str) -> bool:
        return self._stale

    def heard(self, _instance: str) -> bool:
        return self._heard


def test_a_set_of_the_controller_is_refused_while_another_campaign_holds_it() -> None:
    assert refusal("c-1", [_p("kp", 2.0), _p("fd_hz", 50.0)], 4) == (
        "kp, fd_hz: the controller belongs to campaign c-1, which is running; wait for it to end, or cancel it "
        "(ros2 service call /tuner/cancel std_srvs/srv/Trigger); the controller keeps version 4"
    )
    assert refusal("", [_p("kp", 2.0)], 4) == ""  # no campaign
    assert refusal("c-1", [_p("safety.sb_db", 6.0)], 4) == ""  # the gate's own stay settable
    assert refusal("c-1", [_p("campaign.id", "c-1"), _p("kp", 2.0)], 4) == ""  # the campaign's own set
    assert refusal("c-1", [_p("campaign.id", "c-1"), _p("campaign.id", "c-2"), _p("kp", 2.0)], 4) != ""  # the last


def test_a_claim_holds_the_owner_it_names_else_the_tuner_heard_and_a_release_none() -> None:
    lock, tuner = CampaignLock(), _Tuner("t1")
    assert lock.applied([_p("kp", 2.0)], tuner) == [] and lock.instance is None
    before = time.monotonic()
    assert lock.applied([_p("campaign.id", "c-1"), _p("campaign.owner", "t9")], tuner) == ["c-1"]
    assert lock.instance == "t9" and lock.since_s >= before
    assert lock.applied([_p("campaign.id", "c-2"), _p("campaign.owner", "")], tuner) == ["c-2"]
    assert lock.instance == "t1"
    assert lock.applied([_p("campaign.id", "")], tuner) == [""]
    assert lock.instance is None


def test_the_lock_is_dropped_when_its_tuner_stops_beating_or_was_never_heard_in_time() -> None:
    lock = CampaignLock()
    assert not lock.gone("c-1", _Tuner(stale=True))  # nothing held
    lock.instance, lock.since_s = "", time.monotonic()
    assert not lock.gone("c-1", _Tuner("t3")) and lock.instance == "t3"  # the first heard takes it
    assert not lock.gone("", _Tuner(stale=True))  # campaign.id cleared already
    assert lock.gone("c-1", _Tuner(stale=True))
    assert not lock.gone("c-1", _Tuner(heard=False))  # not heard yet, but just claimed
    lock.since_s = time.monotonic() - CLAIM_HEARD_WITHIN_S - 1.0
    assert lock.gone("c-1", _Tuner(heard=False))
    assert not lock.gone("c-1", _Tuner(heard=True))

"""The controller's realisations as the rig hears them, on a stand-in caller: a newer version is taken, an older or
equal one is not (it only counts as heard), the set the rig sent comes back as the very object it built (not parsed
again), an unusable one is logged and skipped, and the waits end on what they wait for or name it."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import pytest
from builtin_interfaces.msg import Time

from ift_ros.core.model.controllers import ControllerParams, realise
from ift_ros.core.scenario import load_scenario
from ift_ros.ros import convert
from ift_ros.ros.errors import GraphError
from ift_ros.ros.nodes.realisations import Realisations

pytestmark = pytest.mark.ros

P = load_scenario("wafer_stage").controller


class _Caller:
    """Delivers nothing: the messages are given before the wait; records the timeouts asked for."""

    def __init__(self) -> None:
        self.timeouts: list[float] = []

    def spin_until(self, done: Callable[[], bool], timeout_s: float, *, drain: bool = False) -> bool:
        assert drain
        self.timeouts.append(timeout_s)
        return done()


class _Log:
    def __init__(self) -> None:
        self.lines: list[str] = []

    def error(self, message: str) -> None:
        self.lines.append(message)


def _msg(p: ControllerParams, version: int, sec: int) -> Any:
    return convert.realisation_to_msg(realise(p), version=version, stamp=Time(sec=sec))


def test_only_a_newer_version_is_taken() -> None:
    seen = Realisations(_Caller(), _Log())
    assert seen.latest is None
    seen.on_message(_msg(P, 3, 10))
    assert seen.latest is not None and seen.latest[0] == 3 and seen.latest[1] == P
    other = dataclasses.replace(P, kp=2.0 * P.kp)
    seen.on_message(_msg(other, 3, 11))  # a restarted controller repeating version 3
    seen.on_message(_msg(other, 2, 12))
    assert seen.latest[0] == 3 and seen.latest[1] == P
    seen.on_message(_msg(other, 4, 13))
    assert seen.latest[0] == 4 and seen.latest[1] == other


def test_the_set_sent_comes_back_as_built_and_an_unusable_one_is_skipped() -> None:
    log = _Log()
    seen = Realisations(_Caller(), log)
    sent = dataclasses.replace(P, kp=1.1 * P.kp)
    seen.sending(convert.params_to_msg(sent), sent)
    seen.on_message(_msg(sent, 1, 10))
    assert seen.latest is not None and seen.latest[1] is sent  # the very object, not a parsed copy
    bad = _msg(P, 2, 11)
    bad.params.kp = -1.0  # no controller has a negative gain
    seen.on_message(bad)
    assert seen.latest[0] == 1 and len(log.lines) == 1 and log.lines[0].startswith("unusable controller realisation 2")


def test_the_waits_end_on_what_they_wait_for() -> None:
    caller = _Caller()
    seen = Realisations(caller, _Log())
    with pytest.raises(
        GraphError, match=r"^the controller in force: /controller/realisation did not show it within 2 s"
    ):
        seen.wait(lambda v, p: True, 2.0, "the controller in force")
    seen.on_message(_msg(P, 5, 10))
    assert seen.wait(lambda v, p: v == 5, 2.0, "v5") == (5, P)
    assert seen.wait_newer(1.0) is None  # nothing heard after version 5's realisation
    again = _msg(P, 5, 11)  # a restarted controller repeats its version, stamped later
    seen.on_message(again)
    assert seen.wait_newer(1.0) is again
    assert caller.timeouts == [2.0, 2.0, 1.0, 1.0]

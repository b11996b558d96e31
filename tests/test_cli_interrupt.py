"""A Ctrl-C of ``ift-ros tune`` is recognised also when rclpy's C++ layer turned it into another error: the first
cancels the campaign and keeps waiting, the second exits at once (code 130), never with a traceback."""

from __future__ import annotations

from typing import Any

import pytest

from ift_ros import cli
from ift_ros.errors import is_interrupt


def _mangled() -> TypeError:
    """What pybind11 raises when a KeyboardInterrupt hits while it converts a value for rclpy."""
    try:
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as ki:
            raise TypeError("Unable to convert function return value to a Python type!") from ki
    except TypeError as exc:
        return exc


def test_an_interrupt_is_recognised_through_its_cause_only() -> None:
    assert is_interrupt(KeyboardInterrupt())
    assert is_interrupt(_mangled())
    assert not is_interrupt(TypeError("a plain type error"))
    assert not is_interrupt(None)
    try:  # an error raised while a Ctrl-C was being handled is that error, not a Ctrl-C
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt:
            raise ValueError("the tuner is gone") from None
    except ValueError as exc:
        assert exc.__context__ is not None and not is_interrupt(exc)


class FakeGoal:
    """A campaign goal whose waits and cancel raise what they are given, in turn."""

    def __init__(self, waits: list[Any], cancels: list[Any]) -> None:
        self.waits, self.cancels, self.cancelled = waits, cancels, 0

    def wait(self, _timeout_s: float) -> Any:
        item = self.waits.pop(0)
        if isinstance(item, BaseException):
            raise item
        return item

    def cancel(self) -> bool:
        self.cancelled += 1
        item = self.cancels.pop(0)
        if isinstance(item, BaseException):
            raise item
        return bool(item)


@pytest.mark.parametrize("first", [KeyboardInterrupt(), _mangled()], ids=["plain", "mangled"])
def test_the_first_ctrl_c_cancels_and_the_wait_goes_on(first: BaseException) -> None:
    goal = FakeGoal(waits=[None, first, None, "result"], cancels=[True])
    assert cli._wait_for(goal, 60.0, None) == ("result", True)
    assert goal.cancelled == 1


@pytest.mark.parametrize("second", [KeyboardInterrupt(), _mangled()], ids=["plain", "mangled"])
@pytest.mark.parametrize("where", ["while waiting", "while cancelling"])
def test_a_second_ctrl_c_ends_the_wait_as_a_keyboard_interrupt(second: BaseException, where: str) -> None:
    if where == "while waiting":
        goal = FakeGoal(waits=[KeyboardInterrupt(), None, second], cancels=[True])
    else:
        goal = FakeGoal(waits=[KeyboardInterrupt()], cancels=[second])
    with pytest.raises(KeyboardInterrupt):
        cli._wait_for(goal, 60.0, None)


def test_another_error_is_not_taken_for_a_ctrl_c() -> None:
    goal = FakeGoal(waits=[TypeError("a real bug")], cancels=[])
    with pytest.raises(TypeError, match="a real bug"):
        cli._wait_for(goal, 60.0, None)

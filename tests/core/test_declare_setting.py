"""A setting's declaration read as words and applied to values: the interval, the rule, and each kind's refusals.

Every refusal is pinned whole (the name, the value and the rule an :class:`InvalidParameterError` carries), since
the ROS layer and the scenario parser print exactly these.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from ift_ros.core.declare import BOOL, DOUBLE, DOUBLE_ARRAY, INTEGER, NYQUIST, STRING, STRING_ARRAY, Setting
from ift_ros.errors import InvalidParameterError


def _refusal(s: Setting, name: str, value: Any, nyquist_hz: float | None = None) -> tuple[str, Any, str]:
    with pytest.raises(InvalidParameterError) as err:
        s.check(name, value, nyquist_hz=nyquist_hz)
    return err.value.name, err.value.value, err.value.allowed


@pytest.mark.parametrize(
    ("setting", "nyquist_hz", "text"),
    [
        (Setting("x"), None, ""),
        (Setting("x", lo=0.0), None, "[0, inf)"),
        (Setting("x", lo=0.5, lo_open=True), None, "(0.5, inf)"),
        (Setting("x", hi=5.0), None, "(-inf, 5]"),
        (Setting("x", hi=5.0, hi_open=True), None, "(-inf, 5)"),
        (Setting("x", lo=0.0, hi=NYQUIST, lo_open=True, hi_open=True), None, "(0, Nyquist)"),
        (Setting("x", lo=0.0, hi=NYQUIST, lo_open=True, hi_open=True), 250.0, "(0, 250)"),
        (Setting("x", lo=1.0, hi=NYQUIST), None, "[1, Nyquist]"),
    ],
)
def test_the_range_reads_as_an_interval(setting: Setting, nyquist_hz: float | None, text: str) -> None:
    """An unbounded side reads -inf / inf and is open; "nyquist" reads Nyquist until a sample time resolves it."""
    assert setting.range_text(nyquist_hz) == text


@pytest.mark.parametrize(
    ("setting", "nyquist_hz", "rule"),
    [
        (Setting("x", lo=0.0, hi=1.0), None, "must lie in [0, 1]"),
        (Setting("x", unit="-", lo=0.0, hi=1.0), None, "must lie in [0, 1]"),
        (Setting("x", unit="Hz", lo=0.0, lo_open=True), None, "must lie in (0, inf) Hz"),
        (Setting("x", unit="Hz", lo=0.0, hi=NYQUIST, hi_open=True), 50.0, "must lie in [0, 50) Hz (below Nyquist)"),
        (Setting("x", unit="dB"), None, "must be finite"),
        (Setting("x", choices=("a", "b")), None, "must be one of ('a', 'b')"),
    ],
)
def test_the_rule_reads_in_words(setting: Setting, nyquist_hz: float | None, rule: str) -> None:
    """A dimensionless ("" or "-") rule carries no unit and no trailing space."""
    assert setting.allowed(nyquist_hz) == rule


@pytest.mark.parametrize(
    ("setting", "line"),
    [
        (Setting("gain"), "gain"),
        (Setting("gain", lo=0.0), "gain, in [0, inf)"),
        (Setting("corner", unit="Hz"), "corner, Hz"),
        (Setting("corner", unit="Hz", lo=1.0, hi=2.0, hi_open=True), "corner, Hz, in [1, 2)"),
        (Setting("mode", unit="Hz", choices=("fast", "slow")), "mode: fast | slow"),
    ],
)
def test_the_one_line_help_joins_description_unit_and_rule(setting: Setting, line: str) -> None:
    assert setting.text() == line


def test_a_double_is_refused_whole_and_coerced_when_accepted() -> None:
    s = Setting("x", kind=DOUBLE, lo=0.0, hi=NYQUIST, hi_open=True)
    assert _refusal(s, "a.x", "1", 50.0) == ("a.x", "1", "must be a number; must lie in [0, 50) (below Nyquist)")
    name, value, rule = _refusal(s, "a.x", math.nan, 50.0)
    assert name == "a.x" and math.isnan(value) and rule == "must be finite; must lie in [0, 50) (below Nyquist)"
    assert _refusal(s, "a.x", -0.5, 50.0) == ("a.x", -0.5, "must lie in [0, 50) (below Nyquist)")
    assert _refusal(s, "a.x", 50, 50.0) == ("a.x", 50, "must lie in [0, 50) (below Nyquist)")
    checked = s.check("a.x", 3, nyquist_hz=50.0)
    assert type(checked) is float and checked == 3.0


def test_an_integer_is_refused_unless_it_is_an_int_in_range() -> None:
    s = Setting("n", kind=INTEGER, lo=1.0, hi=NYQUIST)
    rule = "must be an integer; must lie in [1, 50] (below Nyquist)"
    assert _refusal(s, "n", "3", 50.0) == ("n", "3", rule)
    assert _refusal(s, "n", True, 50.0) == ("n", True, rule)
    assert _refusal(s, "n", 2.0, 50.0) == ("n", 2.0, rule)
    assert _refusal(s, "n", 51, 50.0) == ("n", 51, "must lie in [1, 50] (below Nyquist)")
    assert _refusal(s, "n", 0, 50.0) == ("n", 0, "must lie in [1, 50] (below Nyquist)")
    checked = s.check("n", np.int64(50), nyquist_hz=50.0)
    assert type(checked) is int and checked == 50


def test_a_bool_is_refused_unless_true_or_false() -> None:
    s = Setting("on", kind=BOOL)
    assert _refusal(s, "on", 1) == ("on", 1, "must be true or false")
    assert s.check("on", True) is True and s.check("on", np.bool_(True)) is True and s.check("on", False) is False


def test_a_string_is_refused_unless_a_string_among_its_choices() -> None:
    s = Setting("mode", kind=STRING, choices=("fast", "slow"))
    assert _refusal(s, "mode", 3) == ("mode", 3, "must be a string")
    assert _refusal(s, "mode", "medium") == ("mode", "medium", "must be one of ('fast', 'slow')")
    assert s.check("mode", "slow") == "slow"


def test_a_double_array_is_refused_as_a_whole_or_at_its_bad_entry() -> None:
    s = Setting("f", kind=DOUBLE_ARRAY, lo=0.0, hi=NYQUIST, hi_open=True)
    rule = "must lie in [0, 50) (below Nyquist)"
    assert _refusal(s, "f", "12", 50.0) == ("f", "12", "must be a list of numbers")
    assert _refusal(s, "f", 12.0, 50.0) == ("f", 12.0, "must be a list of numbers")
    assert _refusal(s, "f", [1.0, 60.0], 50.0) == ("f[1]", 60.0, rule)
    assert _refusal(s, "f", [1.0, "2"], 50.0) == ("f[1]", "2", f"must be a number; {rule}")
    assert s.check("f", [1, 2.5], nyquist_hz=50.0) == (1.0, 2.5)


def test_a_string_array_is_refused_unless_a_list_of_strings() -> None:
    s = Setting("names", kind=STRING_ARRAY)
    assert _refusal(s, "names", "ab") == ("names", "ab", "must be a list of names")
    assert _refusal(s, "names", 3) == ("names", 3, "must be a list of names")
    name, value, rule = _refusal(s, "names", ("a", 1))
    assert (name, value, rule) == ("names", ["a", 1], "must be a list of names") and type(value) is list
    assert s.check("names", ["a", "b"]) == ("a", "b")

"""Settings as plain data under their scenario keys, and read back strictly from a scenario file's mapping.

The section declared here has a bound (a kind the declarations do not read: its own ``plain``, or a parser), a
group, an optional group and a tuple of groups. Expected mappings and messages are written out by hand.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import pytest

from ift_ros.core.declare import BOUND, check_declared, from_mapping, group, setting, to_plain
from ift_ros.errors import ScenarioError


@dataclass(frozen=True)
class Bound:
    db: float

    def plain(self) -> dict[str, float]:
        return {"sb_db": self.db}


@dataclass(frozen=True)
class Part:
    gain: float = setting(1.0, description="gain", lo=0.0)
    bound: Any = setting(Bound(0.0), description="bound", kind=BOUND)

    def __post_init__(self) -> None:
        check_declared(self)


@dataclass(frozen=True)
class Section:
    kp: float = setting(1.0, description="gain", lo=0.0)
    n: int = setting(2, description="count", lo=1.0)
    mode: str = setting("fast", description="mode", choices=("fast", "slow"))
    taps: tuple[float, ...] = setting((0.5, 0.25), description="taps")
    names: tuple[str, ...] = setting(("x",), description="names")
    bound: Any = setting(Bound(6.0), description="bound", kind=BOUND, key="sb")
    part: Part = group(factory=Part, prefix="p_")
    extra: Part | None = group(None, prefix="e_", optional=True, key="extra_part")
    parts: tuple[Part, ...] = group((), prefix="ps_", many=True, element="part")

    def __post_init__(self) -> None:
        check_declared(self)


def _bound(v: Any, where: str) -> Bound:
    """A bound from a number of dB or from its plain data."""
    if isinstance(v, dict):
        v = v.get("sb_db")
    if not isinstance(v, float):
        raise ScenarioError(f"{where}: not a bound")
    return Bound(v)


PARSERS = {"bound": _bound}


def _message(data: Any, **parsers: Any) -> str:
    with pytest.raises(ScenarioError) as err:
        from_mapping(Section, data, "tuning.s", parsers=parsers or None)
    return str(err.value)


def test_to_plain_gives_lists_mappings_and_the_bounds_own_plain_data() -> None:
    s = Section(parts=(Part(2.0), Part(3.0, Bound(1.5))), part=Part(4.0))
    assert to_plain(s) == {
        "kp": 1.0,
        "n": 2,
        "mode": "fast",
        "taps": [0.5, 0.25],
        "names": ["x"],
        "sb": {"sb_db": 6.0},
        "part": {"gain": 4.0, "bound": {"sb_db": 0.0}},
        "extra_part": None,
        "parts": [{"gain": 2.0, "bound": {"sb_db": 0.0}}, {"gain": 3.0, "bound": {"sb_db": 1.5}}],
    }
    assert to_plain(Section(extra=Part(5.0)))["extra_part"] == {"gain": 5.0, "bound": {"sb_db": 0.0}}


def test_to_plain_is_read_back_by_from_mapping() -> None:
    s = Section(kp=3.0, taps=(1.0,), bound=Bound(7.0), extra=Part(5.0), parts=(Part(2.0),))
    assert from_mapping(Section, to_plain(s), "tuning.s", parsers=PARSERS) == s


def test_an_absent_section_takes_the_declared_defaults() -> None:
    assert from_mapping(Section, None, "tuning.s") == Section()


def test_a_section_must_be_a_mapping() -> None:
    assert _message([1.0]) == "tuning.s: expected a mapping, got list"


def test_a_parser_reads_its_field_under_the_key_path() -> None:
    seen: list[tuple[Any, str]] = []

    def parse(v: Any, where: str) -> Bound:
        seen.append((v, where))
        return Bound(float(v))

    assert from_mapping(Section, {"sb": 7.5}, "tuning.s", parsers={"bound": parse}).bound == Bound(7.5)
    assert seen == [(7.5, "tuning.s.sb")]
    assert _message({"part": {"bound": "x"}}, bound=_bound) == "tuning.s.part.bound: not a bound"


def test_the_parsers_reach_the_groups_of_a_tuple() -> None:
    s = from_mapping(Section, {"parts": [{"bound": 1.5}, {"gain": 2.0, "bound": 2.5}]}, "tuning.s", parsers=PARSERS)
    assert s.parts == (Part(1.0, Bound(1.5)), Part(2.0, Bound(2.5)))
    assert _message({"parts": [{}, {"bound": "x"}]}, bound=_bound) == "tuning.s.parts[1].bound: not a bound"


def test_a_bound_without_a_parser_is_handed_over_with_lists_as_tuples() -> None:
    s = from_mapping(Section, {"sb": [[1.0, 2.0], [3.0, 4.0]]}, "tuning.s")
    assert s.bound == ((1.0, 2.0), (3.0, 4.0))


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"parts": {"gain": 1.0}}, "tuning.s.parts: expected a list"),
        ({"parts": [{"gain": 1.0}, {"gain": -1.0}]}, "tuning.s.parts[1].gain=-1.0 is invalid: must lie in [0, inf)"),
        ({"part": {"gain": -2.0}}, "tuning.s.part.gain=-2.0 is invalid: must lie in [0, inf)"),
        ({"extra_part": [1.0]}, "tuning.s.extra_part: expected a mapping, got list"),
        ({"n": "3"}, "tuning.s.n: expected an integer, got '3'"),
        ({"n": 2.5}, "tuning.s.n: expected an integer, got 2.5"),
        ({"n": True}, "tuning.s.n: expected an integer, got True"),
        ({"n": 0}, "tuning.s.n=0 is invalid: must lie in [1, inf)"),
        ({"kp": True}, "tuning.s.kp: expected a number, got True"),
        ({"mode": 1}, "tuning.s.mode: expected a string, got 1"),
        ({"mode": "medium"}, "tuning.s.mode='medium' is invalid: must be one of ('fast', 'slow')"),
        ({"taps": 3.0}, "tuning.s.taps: expected a list of numbers, got 3.0"),
        ({"taps": [1.0, "2"]}, "tuning.s.taps: expected a list of numbers, got [1.0, '2']"),
        ({"names": "ab"}, "tuning.s.names: expected a list of names, got 'ab'"),
        ({"names": ["a", 1]}, "tuning.s.names: expected a list of names, got ['a', 1]"),
    ],
)
def test_a_value_of_the_wrong_shape_or_range_is_named_by_its_key_path(data: Any, message: str) -> None:
    assert _message(data) == message

"""Flat names of a settings tree (the ROS parameters, the message fields) and the object rebuilt from them.

A small tree is declared here: a root with a group (``lp_``), an optional group (``rp_``, its ``rp_enabled`` flag)
and a tuple of groups (``notch_``, one array entry per notch). The expected names, kinds, defaults and refusals
are written out by hand from the declarations below.
"""

from __future__ import annotations

from dataclasses import MISSING, dataclass
from typing import Any

import pytest

from ift_ros.core.declare import (
    Flat,
    Group,
    Setting,
    check_declared,
    flat_declared,
    flat_values,
    from_flat,
    group,
    setting,
)
from ift_ros.errors import InvalidParameterError


@dataclass(frozen=True)
class Filter:
    f_hz: float = setting(100.0, description="corner", unit="Hz", lo=0.0, lo_open=True, key="corner_hz")
    taps: tuple[float, ...] = setting((1.0,), description="taps")

    def __post_init__(self) -> None:
        check_declared(self)


@dataclass(frozen=True)
class Ripple:
    kc: float = setting(description="gain", lo=0.0)
    a: tuple[float, ...] = setting((), description="cosine terms")

    def __post_init__(self) -> None:
        check_declared(self)


@dataclass(frozen=True)
class Notch:
    fz_hz: float = setting(description="zero", lo=0.0, lo_open=True)
    zeta_z: float = setting(0.1, description="zero damping", lo=0.0)
    zeta_p: float = setting(0.5, description="pole damping", lo=0.0)

    def __post_init__(self) -> None:
        check_declared(self)


@dataclass(frozen=True)
class Loop:
    kp: float = setting(description="gain", lo=0.0)
    taps: tuple[float, ...] = setting((), description="taps")
    lowpass: Filter = group(factory=Filter, prefix="lp_")
    ripple: Ripple | None = group(None, prefix="rp_", optional=True)
    notches: tuple[Notch, ...] = group((), prefix="notch_", many=True, element="notch")
    after: float = setting(0.0, description="after")
    ts_s: float = 0.001

    def __post_init__(self) -> None:
        check_declared(self)


@dataclass(frozen=True)
class Bank:
    """A tuple of groups without an element name: messages name the field."""

    modes: tuple[Notch, ...] = group((), prefix="m_", many=True)


@dataclass(frozen=True)
class Bare:
    """A class that does not check itself: what :func:`from_flat` hands it is seen as given."""

    taps: tuple[float, ...] = setting((), description="taps")


LOOP = Loop(
    kp=2.0,
    taps=(1.0,),
    lowpass=Filter(50.0, (0.2, 0.3)),
    ripple=None,
    notches=(Notch(10.0, 0.2, 0.6), Notch(20.0, 0.3, 0.7)),
    after=4.0,
)
LOOP_VALUES: dict[str, Any] = {
    "kp": 2.0,
    "taps": [1.0],
    "lp_corner_hz": 50.0,
    "lp_taps": [0.2, 0.3],
    "rp_enabled": False,
    "rp_kc": None,
    "rp_a": [],
    "notch_fz_hz": [10.0, 20.0],
    "notch_zeta_z": [0.2, 0.3],
    "notch_zeta_p": [0.6, 0.7],
    "after": 4.0,
}


def _refusal(cls: type, values: dict[str, Any], **fixed: Any) -> tuple[str, Any, str]:
    with pytest.raises(InvalidParameterError) as err:
        from_flat(cls, values, **fixed)
    return err.value.name, err.value.value, err.value.allowed


def test_every_flat_name_has_its_kind_declaration_path_group_and_default() -> None:
    """A group's names carry its prefix and the fields' keys; a tuple of groups makes double arrays defaulting to
    []; an optional group adds a made-up bool flag defaulting to false; a required nested field defaults to None."""
    lp, rp, notch = Group("lp_"), Group("rp_", optional=True), Group("notch_", many=True, element="notch")
    corner = Setting("corner", unit="Hz", lo=0.0, lo_open=True, key="corner_hz", kind="double")
    assert flat_declared(Loop) == (
        Flat("kp", "double", Setting("gain", lo=0.0, kind="double"), ("kp",), None, MISSING),
        Flat("taps", "double[]", Setting("taps", kind="double[]"), ("taps",), None, ()),
        Flat("lp_corner_hz", "double", corner, ("lowpass", "f_hz"), lp, 100.0),
        Flat("lp_taps", "double[]", Setting("taps", kind="double[]"), ("lowpass", "taps"), lp, [1.0]),
        Flat("rp_enabled", "bool", Setting("ripple on/off", kind="bool"), ("ripple", ""), rp, False),
        Flat("rp_kc", "double", Setting("gain", lo=0.0, kind="double"), ("ripple", "kc"), rp, None),
        Flat("rp_a", "double[]", Setting("cosine terms", kind="double[]"), ("ripple", "a"), rp, []),
        Flat(
            "notch_fz_hz",
            "double[]",
            Setting("zero", lo=0.0, lo_open=True, kind="double"),
            ("notches", "fz_hz"),
            notch,
            [],
        ),
        Flat(
            "notch_zeta_z", "double[]", Setting("zero damping", lo=0.0, kind="double"), ("notches", "zeta_z"), notch, []
        ),
        Flat(
            "notch_zeta_p", "double[]", Setting("pole damping", lo=0.0, kind="double"), ("notches", "zeta_p"), notch, []
        ),
        Flat("after", "double", Setting("after", kind="double"), ("after",), None, 0.0),
    )


def test_a_group_over_a_class_without_declarations_is_refused() -> None:
    @dataclass(frozen=True)
    class Odd:
        g: float = group(0.0, prefix="g_")

    with pytest.raises(AssertionError):
        flat_declared(Odd)


def test_flat_values_list_arrays_and_give_an_absent_groups_defaults() -> None:
    assert flat_values(LOOP) == LOOP_VALUES
    on = flat_values(Loop(kp=2.0, ripple=Ripple(3.0, (0.1, 0.2))))
    assert (on["rp_enabled"], on["rp_kc"], on["rp_a"], on["notch_fz_hz"]) == (True, 3.0, [0.1, 0.2], [])


def test_from_flat_rebuilds_the_object_with_its_undeclared_fields() -> None:
    assert from_flat(Loop, LOOP_VALUES) == LOOP
    on = {**LOOP_VALUES, "rp_enabled": True, "rp_kc": 3.0, "rp_a": [0.1]}
    rebuilt = from_flat(Loop, on, ts_s=0.002)
    assert rebuilt.ripple == Ripple(3.0, (0.1,)) and rebuilt.notches == LOOP.notches and rebuilt.ts_s == 0.002


def test_a_disabled_optional_group_is_none_and_what_follows_it_is_still_read() -> None:
    rebuilt = from_flat(Loop, {**LOOP_VALUES, "rp_kc": 3.0})
    assert rebuilt.ripple is None and rebuilt.notches == LOOP.notches and rebuilt.after == 4.0


def test_a_nested_array_is_read_as_doubles_under_its_flat_name() -> None:
    assert from_flat(Loop, {**LOOP_VALUES, "lp_taps": [1, 2]}).lowpass.taps == (1.0, 2.0)
    assert _refusal(Loop, {**LOOP_VALUES, "lp_taps": "ab"}) == ("lp_taps", "ab", "must be a double array")


def test_a_root_array_is_handed_over_as_a_tuple() -> None:
    rebuilt = from_flat(Bare, {"taps": [1.0, 2.0]})
    assert type(rebuilt.taps) is tuple and rebuilt.taps == (1.0, 2.0)


def test_the_first_missing_flat_name_is_named() -> None:
    values = {k: v for k, v in LOOP_VALUES.items() if k not in ("lp_taps", "after")}
    assert _refusal(Loop, values) == ("lp_taps", None, "is required")


def test_an_enabled_flag_must_be_a_bool() -> None:
    assert _refusal(Loop, {**LOOP_VALUES, "rp_enabled": 1}) == ("rp_enabled", 1, "must be true or false")


@pytest.mark.parametrize(
    ("value", "shown"),
    [("ab", "ab"), (3.0, 3.0), ((0.1, "x"), [0.1, "x"]), ([0.1, True], [0.1, True])],
)
def test_an_array_of_a_tuple_of_groups_must_be_numbers(value: Any, shown: Any) -> None:
    """A string, a scalar, or a list holding a non-number (a bool too) is refused, the list shown as a list."""
    name, got, rule = _refusal(Loop, {**LOOP_VALUES, "notch_zeta_z": value})
    assert (name, got, rule) == ("notch_zeta_z", shown, "must be a double array") and type(got) is type(shown)


def test_the_arrays_of_a_tuple_of_groups_must_agree_with_the_first() -> None:
    rule = "must have one entry per notch, like notch_fz_hz (2); set all 3 at once"
    assert _refusal(Loop, {**LOOP_VALUES, "notch_zeta_z": [0.1]}) == ("notch_zeta_z", [0.1], rule)
    assert _refusal(Loop, {**LOOP_VALUES, "notch_zeta_p": [0.1, 0.2, 0.3]}) == (
        "notch_zeta_p",
        [0.1, 0.2, 0.3],
        rule,
    )
    bank = {"m_fz_hz": [1.0, 2.0], "m_zeta_z": [0.1, 0.2], "m_zeta_p": [0.3]}
    assert _refusal(Bank, bank) == (
        "m_zeta_p",
        [0.3],
        "must have one entry per modes, like m_fz_hz (2); set all 3 at once",
    )

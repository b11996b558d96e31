"""Reading a settings class's declarations: the fields it declares, their kinds, defaults and nested classes.

The classes under test are built inside each test: :func:`declared` keeps what it read of a class, and a class of
its own per test is read afresh.
"""

from __future__ import annotations

from dataclasses import MISSING, dataclass

import pytest

from ift_ros.core.declare import (
    BOUND,
    Declared,
    Group,
    Setting,
    check_declared,
    declaration,
    declared,
    group,
    setting,
)
from ift_ros.errors import InvalidParameterError


@dataclass(frozen=True)
class Stage:
    """A nested settings class."""

    gain: float = setting(1.0, description="gain", lo=0.0)
    taps: tuple[float, ...] = setting(factory=lambda: (0.5,), description="taps")

    def __post_init__(self) -> None:
        check_declared(self)


@dataclass(frozen=True)
class Curve:
    """A value of a kind the declarations do not read (like a sensitivity bound)."""

    points: tuple[float, ...]


def _root() -> type:
    """A settings class of every kind of field, new on each call."""

    @dataclass(frozen=True)
    class Root:
        kp: float = setting(description="gain", unit="N/m", lo=0.0, lo_open=True)
        on: bool = setting(True, description="on")
        cache: float = 0.0
        n: int = setting(3, description="count", lo=1.0)
        mode: str = setting("fast", description="mode", choices=("fast", "slow"))
        taps: tuple[float, ...] = setting(factory=lambda: (1.0, 2.0), description="taps")
        names: tuple[str, ...] = setting((), description="names")
        sb: Curve = setting(Curve((7.5,)), description="bound", kind=BOUND, key="sb_db")
        stage: Stage = group(factory=Stage, prefix="st_")
        extra: Stage | None = group(None, prefix="x_", optional=True, key="extra_stage")
        stages: tuple[Stage, ...] = group((), prefix="s_", many=True, element="stage")
        after: float = setting(0.0, description="after", lo=0.0)

        def __post_init__(self) -> None:
            check_declared(self)

    return Root


def test_every_declared_field_is_read_with_its_kind_default_and_nested_class() -> None:
    """Undeclared fields are left out; a kind comes from the type unless declared; a factory gives the default."""
    assert declared(_root()) == (
        Declared("kp", Setting("gain", unit="N/m", lo=0.0, lo_open=True, kind="double"), None, MISSING),
        Declared("on", Setting("on", kind="bool"), None, True),
        Declared("n", Setting("count", lo=1.0, kind="integer"), None, 3),
        Declared("mode", Setting("mode", choices=("fast", "slow"), kind="string"), None, "fast"),
        Declared("taps", Setting("taps", kind="double[]"), None, (1.0, 2.0)),
        Declared("names", Setting("names", kind="string[]"), None, ()),
        Declared("sb", Setting("bound", kind="bound", key="sb_db"), None, Curve((7.5,))),
        Declared("stage", None, Group("st_"), Stage(), Stage),
        Declared("extra", None, Group("x_", optional=True, key="extra_stage"), None, Stage),
        Declared("stages", None, Group("s_", many=True, element="stage"), (), Stage),
        Declared("after", Setting("after", lo=0.0, kind="double"), None, 0.0),
    )


def test_required_and_key_follow_the_declaration() -> None:
    by_name = {d.name: d for d in declared(_root())}
    assert [n for n, d in by_name.items() if d.required] == ["kp"]
    assert by_name["sb"].key == "sb_db" and by_name["extra"].key == "extra_stage" and by_name["n"].key == "n"


def test_a_group_typed_none_or_a_class_holds_that_class() -> None:
    @dataclass(frozen=True)
    class Holder:
        maybe: None | Stage = group(None, prefix="m_", optional=True)  # noqa: RUF036 (None first is the case)

    assert declared(Holder) == (Declared("maybe", None, Group("m_", optional=True), None, Stage),)


def test_a_field_of_a_type_without_a_kind_must_declare_one() -> None:
    @dataclass(frozen=True)
    class Odd:
        table: dict[str, float] = setting(factory=dict, description="table")

    with pytest.raises(TypeError) as err:
        declared(Odd)
    assert str(err.value) == "Odd.table: declare its kind (type dict[str, float])"


def test_a_declaration_is_found_by_its_field_name() -> None:
    root = _root()
    assert declaration(root, "n") == Setting("count", lo=1.0, kind="integer")
    assert declaration(root, "after") == Setting("after", lo=0.0, kind="double")
    with pytest.raises(KeyError) as err:
        declaration(root, "stage")
    assert err.value.args == ("Root declares no setting 'stage'",)


def test_the_objects_own_check_coerces_and_refuses_every_declared_setting() -> None:
    """An int double becomes a float and a list a tuple; a bad setting after a group is still refused."""
    root = _root()
    obj = root(kp=2, taps=[1, 2])
    assert type(obj.kp) is float and obj.kp == 2.0
    assert type(obj.taps) is tuple and obj.taps == (1.0, 2.0)
    with pytest.raises(InvalidParameterError) as err:
        root(kp=1.0, after=-1.0)
    assert (err.value.name, err.value.value, err.value.allowed) == ("after", -1.0, "must lie in [0, inf)")


def test_the_check_names_a_setting_under_its_prefix() -> None:
    stage = Stage()
    object.__setattr__(stage, "gain", -1.0)
    with pytest.raises(InvalidParameterError) as err:
        check_declared(stage, prefix="lp_")
    assert (err.value.name, err.value.value) == ("lp_gain", -1.0)

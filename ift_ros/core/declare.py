"""One declaration per setting: a settings object's fields say, once, what each setting is.

A field declared with :func:`setting` carries its unit, its range or choices, its default and one line of
description (a :class:`Setting` in the field's metadata). Everything else is derived from that declaration:

* the object's own validation (:func:`check_declared`, called from ``__post_init__``);
* the scenario file's parsing and its error messages (:func:`from_mapping`) and the plain-data records a bag holds
  (:func:`to_plain`);
* in the ROS layer, the parameter descriptors and their on-set validation, the message conversions, the ``Tune``
  interface and the ``ift-ros tune`` flags (:mod:`ift_ros.ros.params`, :mod:`ift_ros.ros.settings`).

A nested settings object is declared with :func:`group`: its fields become flat names with a prefix (``lowpass``'s
``f_hz`` is the controller's ``lp_f_hz``), one array entry per element for a tuple of them (``notch_fz_hz``), and an
``<prefix>enabled`` flag for an optional one (``ripple_enabled``).

This module knows no ROS; it is plain dataclass metadata, in the way ``generate_parameter_library`` declares
ros2_control's parameters once in a YAML file.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Callable, Mapping
from dataclasses import MISSING, dataclass
from typing import Any

import numpy as np

from ift_ros.errors import InvalidParameterError, ScenarioError

SETTING = "ift_ros.setting"
GROUP = "ift_ros.group"

DOUBLE, INTEGER, BOOL, STRING = "double", "integer", "bool", "string"
DOUBLE_ARRAY, STRING_ARRAY = "double[]", "string[]"
BOUND = "bound"
"""A sensitivity bound ``S_b(f)``: a constant in dB or a curve of ``(f_hz, sb_db)`` points."""
KINDS = (DOUBLE, INTEGER, BOOL, STRING, DOUBLE_ARRAY, STRING_ARRAY, BOUND)
NYQUIST = "nyquist"
"""An upper bound resolved per sample time: half the sample rate."""


@dataclass(frozen=True)
class Setting:
    """What one setting is.

    Attributes
    ----------
    description : str
        One line, without the unit or the range (they are said apart).
    unit : str
        ``"Hz"``, ``"dB"``, ``"m^2"``, ``"N/m"``, ...; ``""`` for a dimensionless number or a name.
    lo, hi : float, "nyquist" or None
        Range of a number (or of each entry of an array); ``None`` = unbounded on that side.
    lo_open, hi_open : bool
        Whether ``lo`` / ``hi`` are excluded.
    choices : tuple of str
        The allowed values of a string (empty: any).
    request : bool or str
        Whether a ``Tune`` request may name it: ``True`` under the field's name, a string under that name.
    key : str
        Its key in a scenario file when that differs from the field's name.
    kind : str
        One of :data:`KINDS`; derived from the field's type when not given.
    allow_inf : bool
        A double that may be ``inf`` (a limit that is off).
    read_only : bool
        Read at start-up only: a node declares it read-only, so a set while it runs is refused.
    """

    description: str
    unit: str = ""
    lo: float | None = None
    hi: float | str | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple[str, ...] = ()
    request: bool | str = False
    key: str = ""
    kind: str = ""
    allow_inf: bool = False
    read_only: bool = False

    def upper(self, nyquist_hz: float | None) -> float | None:
        """``hi`` as a number (``"nyquist"`` resolved; None without a sample time)."""
        if self.hi == NYQUIST:
            return nyquist_hz
        return None if self.hi is None else float(self.hi)

    def range_text(self, nyquist_hz: float | None = None) -> str:
        """The range as an interval: ``"(0, 20]"``, ``"(0, Nyquist)"``; ``""`` when unbounded."""
        hi = self.upper(nyquist_hz)
        if self.lo is None and self.hi is None:
            return ""
        lo_s = "-inf" if self.lo is None else f"{self.lo:g}"
        hi_s = "Nyquist" if self.hi == NYQUIST and hi is None else ("inf" if hi is None else f"{hi:g}")
        left = "(" if self.lo_open or self.lo is None else "["
        right = ")" if self.hi_open or self.hi is None else "]"
        return f"{left}{lo_s}, {hi_s}{right}"

    def allowed(self, nyquist_hz: float | None = None) -> str:
        """The rule in words: ``"must lie in (0, 20] dB"``, ``"must be one of ('a', 'b')"``."""
        if self.choices:
            return f"must be one of {self.choices}"
        interval = self.range_text(nyquist_hz)
        if not interval:
            return "must be finite"
        unit = f" {self.unit}" if self.unit and self.unit != "-" else ""
        where = " (below Nyquist)" if self.hi == NYQUIST else ""
        return f"must lie in {interval}{unit}{where}"

    def text(self) -> str:
        """Description, unit and rule in one line (parameter descriptors, interface comments, CLI help)."""
        unit = f", {self.unit}" if self.unit else ""
        if self.choices:
            return f"{self.description}: {' | '.join(self.choices)}"
        interval = self.range_text()
        return f"{self.description}{unit}" + (f", in {interval}" if interval else "")

    def check(self, name: str, value: Any, *, nyquist_hz: float | None = None) -> Any:
        """``value`` checked against this declaration (a double given as an int becomes a float).

        Raises
        ------
        InvalidParameterError
            Naming ``name`` and the rule.
        """
        kind = self.kind
        if kind == DOUBLE:
            return self._number(name, value, nyquist_hz)
        if kind == INTEGER:
            if isinstance(value, bool) or not isinstance(value, int | np.integer):
                raise InvalidParameterError(name, value, f"must be an integer; {self.allowed(nyquist_hz)}")
            self._in_range(name, float(value), value, nyquist_hz)
            return int(value)
        if kind == BOOL:
            if not isinstance(value, bool | np.bool_):
                raise InvalidParameterError(name, value, "must be true or false")
            return bool(value)
        if kind == STRING:
            if not isinstance(value, str):
                raise InvalidParameterError(name, value, "must be a string")
            if self.choices and value not in self.choices:
                raise InvalidParameterError(name, value, self.allowed())
            return value
        if kind == DOUBLE_ARRAY:
            if isinstance(value, str | bytes) or not hasattr(value, "__len__"):
                raise InvalidParameterError(name, value, "must be a list of numbers")
            for i, x in enumerate(value):
                self._number(f"{name}[{i}]", x, nyquist_hz)
            return tuple(float(x) for x in value)
        if kind == STRING_ARRAY:
            if isinstance(value, str | bytes) or not hasattr(value, "__len__"):
                raise InvalidParameterError(name, value, "must be a list of names")
            if any(not isinstance(x, str) for x in value):
                raise InvalidParameterError(name, list(value), "must be a list of names")
            return tuple(value)
        return value  # BOUND and nested objects validate themselves

    def _number(self, name: str, value: Any, nyquist_hz: float | None) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
            raise InvalidParameterError(name, value, f"must be a number; {self.allowed(nyquist_hz)}")
        v = float(value)
        if self.allow_inf and v == math.inf:
            return v
        if not math.isfinite(v):
            raise InvalidParameterError(name, value, f"must be finite; {self.allowed(nyquist_hz)}")
        self._in_range(name, v, value, nyquist_hz)
        return v

    def _in_range(self, name: str, v: float, value: Any, nyquist_hz: float | None) -> None:
        hi = self.upper(nyquist_hz)
        if self.lo is not None and (v <= self.lo if self.lo_open else v < self.lo):
            raise InvalidParameterError(name, value, self.allowed(nyquist_hz))
        if hi is not None and (v >= hi if self.hi_open else v > hi):
            raise InvalidParameterError(name, value, self.allowed(nyquist_hz))


@dataclass(frozen=True)
class Group:
    """A nested settings object inside another: how its fields are named when flattened.

    Attributes
    ----------
    prefix : str
        Put before each field's name (``"lp_"``: ``lp_f_hz``).
    many : bool
        A tuple of them: each field is an array with one entry per element; ``<name><i>.<field>`` in messages
        about one element (``notch1.fz_hz``).
    optional : bool
        ``None`` allowed: ``<prefix>enabled`` says whether it is there.
    key : str
        Its key in a scenario file when that differs from the field's name.
    element : str
        The name of one element in error messages of a tuple (``"notch"``).
    """

    prefix: str
    many: bool = False
    optional: bool = False
    key: str = ""
    element: str = ""


def setting(default: Any = MISSING, *, factory: Callable[[], Any] | None = None, **spec: Any) -> Any:
    """A dataclass field declared as a setting (``spec``: the :class:`Setting` attributes)."""
    meta = {SETTING: Setting(**spec)}
    if factory is not None:
        return dataclasses.field(default_factory=factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def group(default: Any = MISSING, *, factory: Callable[[], Any] | None = None, **spec: Any) -> Any:
    """A dataclass field that holds a nested settings object (``spec``: the :class:`Group` attributes)."""
    meta = {GROUP: Group(**spec)}
    if factory is not None:
        return dataclasses.field(default_factory=factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


@dataclass(frozen=True)
class Declared:
    """One declared field of a settings class: its name, declaration, default (``MISSING``: required) and, for a
    group, the nested class."""

    name: str
    setting: Setting | None
    group: Group | None
    default: Any
    nested: type | None = None

    @property
    def key(self) -> str:
        """Its key in a scenario file."""
        spec = self.setting or self.group
        return (spec.key if spec is not None else "") or self.name

    @property
    def required(self) -> bool:
        return self.default is MISSING


def _kind_of(hint: Any) -> str:
    origin = typing.get_origin(hint)
    if hint is float:
        return DOUBLE
    if hint is bool:
        return BOOL
    if hint is int:
        return INTEGER
    if hint is str:
        return STRING
    if origin is tuple:
        args = typing.get_args(hint)
        if args and args[0] is str:
            return STRING_ARRAY
        return DOUBLE_ARRAY
    return ""


def _nested_class(hint: Any) -> type | None:
    """The settings class a group field holds (``X``, ``X | None``, ``tuple[X, ...]``)."""
    for arg in (hint, *typing.get_args(hint)):
        if isinstance(arg, type) and dataclasses.is_dataclass(arg):
            return arg
    return None


_CACHE: dict[type, tuple[Declared, ...]] = {}


def declared(cls: type) -> tuple[Declared, ...]:
    """The declared fields of the settings class ``cls``, in declaration order (fields without a declaration, such
    as a cache, are left out)."""
    if cls in _CACHE:
        return _CACHE[cls]
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        s: Setting | None = f.metadata.get(SETTING)
        g: Group | None = f.metadata.get(GROUP)
        if s is None and g is None:
            continue
        if s is not None and not s.kind:
            kind = _kind_of(hints[f.name])
            if not kind:
                raise TypeError(f"{cls.__name__}.{f.name}: declare its kind (type {hints[f.name]!r})")
            s = dataclasses.replace(s, kind=kind)
        default = f.default
        if default is MISSING and f.default_factory is not MISSING:
            default = f.default_factory()
        out.append(Declared(f.name, s, g, default, _nested_class(hints[f.name]) if g is not None else None))
    _CACHE[cls] = tuple(out)
    return _CACHE[cls]


def declaration(cls: type, name: str) -> Setting:
    """The declaration of ``cls``'s field ``name``."""
    for d in declared(cls):
        if d.name == name and d.setting is not None:
            return d.setting
    raise KeyError(f"{cls.__name__} declares no setting {name!r}")


def check_declared(obj: Any, *, prefix: str = "", nyquist_hz: float | None = None) -> None:
    """Check every declared setting of ``obj`` against its declaration; coerce in place (an int double becomes a
    float, a list a tuple) on the frozen ``obj``. Called from the settings classes' ``__post_init__``.

    Raises
    ------
    InvalidParameterError
        Naming the first bad setting (``prefix + name``) and its rule.
    """
    for d in declared(type(obj)):
        if d.setting is None:
            continue
        value = getattr(obj, d.name)
        checked = d.setting.check(prefix + d.name, value, nyquist_hz=nyquist_hz)
        if checked is not value:
            object.__setattr__(obj, d.name, checked)


# -- flat names (ROS parameters, messages) --------------------------------------------------------------------
@dataclass(frozen=True)
class Flat:
    """One flat name of a settings tree: ``lp_f_hz``, ``notch_fz_hz`` (an array over the notches),
    ``ripple_enabled``.

    Attributes
    ----------
    name : str
    kind : str
        As the flat value is: an array for a field of a ``many`` group, ``"bool"`` for an ``enabled`` flag.
    setting : Setting
        The field's declaration (for an ``enabled`` flag, a made-up one).
    path : tuple of str
        Field names from the root (``("lowpass", "f_hz")``); the ``enabled`` flag's path ends in ``""``.
    group : Group or None
        The group the field belongs to (None at the root).
    default : Any
        The value when its group is absent (``many``: ``[]``).
    """

    name: str
    kind: str
    setting: Setting
    path: tuple[str, ...]
    group: Group | None
    default: Any


def flat_declared(cls: type) -> tuple[Flat, ...]:
    """Every flat name of the settings class ``cls`` (one level of groups), in declaration order."""
    out: list[Flat] = []
    for d in declared(cls):
        if d.setting is not None:
            out.append(Flat(d.name, d.setting.kind, d.setting, (d.name,), None, d.default))
            continue
        g, nested = d.group, d.nested
        assert g is not None and nested is not None
        if g.optional:
            s = Setting(f"{d.name} on/off", kind=BOOL)
            out.append(Flat(f"{g.prefix}enabled", BOOL, s, (d.name, ""), g, False))
        # nested names are the fields' scenario keys (FeedbackSettings' bound is feedback.sb_db)
        for inner in declared(nested):
            assert inner.setting is not None, f"{nested.__name__}.{inner.name}: nested groups are not flattened"
            kind = inner.setting.kind
            if g.many:
                kind = DOUBLE_ARRAY if kind == DOUBLE else kind
            default = [] if g.many else _plain_value(inner.default)
            out.append(Flat(f"{g.prefix}{inner.key}", kind, inner.setting, (d.name, inner.name), g, default))
    return tuple(out)


def _plain_value(v: Any) -> Any:
    if v is MISSING:
        return None
    return list(v) if isinstance(v, tuple) else v


def flat_values(obj: Any) -> dict[str, Any]:
    """The flat values of ``obj`` (see :func:`flat_declared`): arrays as lists; an absent optional group's fields
    at their declared defaults."""
    out: dict[str, Any] = {}
    for f in flat_declared(type(obj)):
        top = getattr(obj, f.path[0])
        if f.group is None:
            out[f.name] = _plain_value(top)
        elif f.path[1] == "":
            out[f.name] = top is not None
        elif f.group.many:
            out[f.name] = [getattr(x, f.path[1]) for x in top]
        else:
            out[f.name] = _plain_value(getattr(top, f.path[1])) if top is not None else f.default
    return out


def from_flat(cls: type, values: Mapping[str, Any], **fixed: Any) -> Any:
    """Build (and so validate) a ``cls`` from flat ``values`` (every name of :func:`flat_declared`) and the
    undeclared or structural fields in ``fixed``.

    Raises
    ------
    InvalidParameterError
        Naming the first missing or bad flat name: arrays of one group of different lengths, a flag not a bool.
    """
    flats = flat_declared(cls)
    missing = [f.name for f in flats if f.name not in values]
    if missing:
        raise InvalidParameterError(missing[0], None, "is required")
    kwargs: dict[str, Any] = dict(fixed)
    by_top: dict[str, list[Flat]] = {}
    for f in flats:
        by_top.setdefault(f.path[0], []).append(f)
    for d in declared(cls):
        fl = by_top[d.name]
        if d.setting is not None:  # checked by the class itself, which knows its context (a sample time)
            v = values[d.name]
            kwargs[d.name] = tuple(v) if isinstance(v, list) else v
            continue
        g, nested = d.group, d.nested
        assert g is not None and nested is not None
        fields = [f for f in fl if f.path[1]]
        if g.optional:
            flag = values[f"{g.prefix}enabled"]
            if not isinstance(flag, bool):
                raise InvalidParameterError(f"{g.prefix}enabled", flag, "must be true or false")
            if not flag:
                kwargs[d.name] = None
                continue
        if g.many:
            arrays = {f.path[1]: _array(f.name, values[f.name]) for f in fields}
            first = fields[0]
            n = len(arrays[first.path[1]])
            for f in fields[1:]:
                if len(arrays[f.path[1]]) != n:
                    raise InvalidParameterError(
                        f.name,
                        list(arrays[f.path[1]]),
                        f"must have one entry per {g.element or d.name}, like {first.name} ({n}); set all "
                        f"{len(fields)} at once",
                    )
            kwargs[d.name] = tuple(nested(**{k: a[i] for k, a in arrays.items()}) for i in range(n))
        else:
            inner: dict[str, Any] = {}
            for f in fields:
                v = values[f.name]
                inner[f.path[1]] = tuple(_array(f.name, v)) if f.kind == DOUBLE_ARRAY else _tuples(v)
            kwargs[d.name] = nested(**inner)
    return cls(**kwargs)


def _array(name: str, v: Any) -> tuple[float, ...]:
    if isinstance(v, str | bytes) or not hasattr(v, "__len__"):
        raise InvalidParameterError(name, v, "must be a double array")
    out = []
    for x in v:
        if isinstance(x, bool) or not isinstance(x, int | float | np.integer | np.floating):
            raise InvalidParameterError(name, list(v), "must be a double array")
        out.append(float(x))
    return tuple(out)


# -- plain data (scenario files, bag records) -----------------------------------------------------------------
def to_plain(obj: Any) -> dict[str, Any]:
    """A settings object as plain data under its scenario keys (tuples as lists, nested objects as mappings)."""
    out: dict[str, Any] = {}
    for d in declared(type(obj)):
        v = getattr(obj, d.name)
        if d.nested is not None and v is not None:
            v = [to_plain(x) for x in v] if isinstance(v, tuple) else to_plain(v)
        elif d.setting is not None and d.setting.kind == BOUND:
            v = v.plain()
        else:
            v = _lists(v)
        out[d.key] = v
    return out


def _lists(v: Any) -> Any:
    return [_lists(x) for x in v] if isinstance(v, tuple | list) else v


def _tuples(v: Any) -> Any:
    return tuple(_tuples(x) for x in v) if isinstance(v, list | tuple) else v


Parsers = Mapping[str, Callable[[Any, str], Any]]

_KIND_WORDS = {
    DOUBLE: "a number",
    INTEGER: "an integer",
    BOOL: "true or false",
    STRING: "a string",
    DOUBLE_ARRAY: "a list of numbers",
    STRING_ARRAY: "a list of names",
}


def _is_number(v: Any) -> bool:
    return not isinstance(v, bool) and isinstance(v, int | float)


def _has_kind(kind: str, v: Any) -> bool:
    """Whether ``v`` (as a YAML loader gives it) has the shape of ``kind`` (its range is checked apart)."""
    if kind == DOUBLE:
        return _is_number(v)
    if kind == INTEGER:
        return not isinstance(v, bool) and isinstance(v, int)
    if kind == BOOL:
        return isinstance(v, bool)
    if kind == STRING:
        return isinstance(v, str)
    if kind == DOUBLE_ARRAY:
        return isinstance(v, list | tuple) and all(_is_number(x) for x in v)
    if kind == STRING_ARRAY:
        return isinstance(v, list | tuple) and all(isinstance(x, str) for x in v)
    return True


def from_mapping(cls: type, data: Any, path: str, *, parsers: Parsers | None = None, **fixed: Any) -> Any:
    """A ``cls`` from a scenario file's mapping at ``path`` (``tuning.feedback``): strict (an unknown key, a wrong
    type or an out-of-range value names the key path), declared defaults for what the file leaves out.

    ``parsers`` maps a field name to ``parse(value, path)`` for what the declaration alone cannot read (a bound);
    ``fixed`` gives undeclared fields (a sample time).

    Raises
    ------
    ScenarioError
        Naming the key path and the rule.
    """
    parsers = parsers or {}
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ScenarioError(f"{path}: expected a mapping, got {type(data).__name__}")
    decl = declared(cls)
    keys = {d.key: d for d in decl}
    unknown = set(data) - set(keys)
    if unknown:
        raise ScenarioError(f"{path}: unknown key(s) {sorted(unknown)}; allowed: {sorted(keys)}")
    kwargs: dict[str, Any] = dict(fixed)
    for key, d in keys.items():
        where = f"{path}.{key}"
        if key not in data or data[key] is None:
            if d.required and d.name not in kwargs:
                raise ScenarioError(f"{where}: required")
            continue
        v = data[key]
        try:
            if d.name in parsers:
                kwargs[d.name] = parsers[d.name](v, where)
            elif d.nested is not None:
                assert d.group is not None
                if d.group.many:
                    if not isinstance(v, list):
                        raise ScenarioError(f"{where}: expected a list")
                    kwargs[d.name] = tuple(
                        from_mapping(d.nested, x, f"{where}[{i}]", parsers=parsers) for i, x in enumerate(v)
                    )
                else:
                    kwargs[d.name] = from_mapping(d.nested, v, where, parsers=parsers)
            else:
                assert d.setting is not None
                if not _has_kind(d.setting.kind, v):
                    raise ScenarioError(f"{where}: expected {_KIND_WORDS[d.setting.kind]}, got {v!r}")
                kwargs[d.name] = d.setting.check(where, _tuples(v))
        except InvalidParameterError as exc:
            raise ScenarioError(f"{where}={exc.value!r} is invalid: {exc.allowed}") from None
    try:
        return cls(**kwargs)
    except InvalidParameterError as exc:
        raise ScenarioError(f"{path}.{exc.name}={exc.value!r} is invalid: {exc.allowed}") from None

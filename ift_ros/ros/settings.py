"""The campaign settings as the graph carries them, derived from their declarations in the core.

* The ``Tune`` request (service and action goal): one field per setting a request may name
  (:data:`REQUEST_FIELDS`, from the ``request`` of each declaration), each with a value meaning "unset: what is below
  it" (:func:`request_overrides`), and the interface text itself (:func:`tune_request_text`), which
  ``scripts/gen_interfaces`` writes into ``Tune.srv`` and ``Tune.action``.
* The tuner's ``tuning.*`` parameters (:func:`tuning_parameters`): every campaign setting, initialised from the
  scenario, overridden by a ``--params-file`` or ``ros2 param set``.
* The ``ift-ros tune`` flags (:func:`add_request_flags`).

Precedence is :func:`ift_ros.core.tune.precedence.resolve`'s: defaults < scenario < parameters < request.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ift_ros.core.declare import (
    BOOL,
    BOUND,
    DOUBLE,
    DOUBLE_ARRAY,
    INTEGER,
    STRING,
    STRING_ARRAY,
    Setting,
    flat_declared,
)
from ift_ros.core.tune.campaign import CampaignSettings
from ift_ros.core.tune.ift import SensitivityBound
from ift_ros.core.tune.precedence import campaign_values
from ift_ros.errors import InvalidParameterError

CURVE_F = "_curve_f_hz"
CURVE_DB = "_curve_db"


def curve_names(name: str) -> tuple[str, str]:
    """The two array names that carry the bound ``name`` as a curve: ``sb_db`` -> ``sb_curve_f_hz``,
    ``sb_curve_db``."""
    base = name.removesuffix("_db")
    return base + CURVE_F, base + CURVE_DB


def _is_curve(name: str) -> bool:
    return name.endswith((CURVE_F, CURVE_DB))


NOT_SETTINGS = ("first_experiment_id",)
"""Campaign settings the graph does not take from a request or the tuner's parameters: the tuner numbers the
experiments of its whole life itself."""
TUNING_PREFIX = "tuning."
UNSET_DOUBLE = -1.0
"""A request's double setting left unset (every such setting is >= 0; any other negative value is refused)."""


@dataclass(frozen=True)
class RequestField:
    """One field of the ``Tune`` request that carries a setting.

    Attributes
    ----------
    field : str
        The request field (``sb_db``, ``feedback_parameters``).
    flat : str
        The campaign setting's flat name (``feedback.sb_db``).
    setting : Setting
    ros_type : str
        The interface type (``float64``, ``uint32``, ``int8``, ``string``, ``string[]``, ``float64[]``).
    unset : Any
        The value that means "unset" (the field's default).
    """

    field: str
    flat: str
    setting: Setting
    ros_type: str
    unset: Any


def _request_fields() -> tuple[RequestField, ...]:
    out: list[RequestField] = []
    for f in flat_declared(CampaignSettings):
        req = f.setting.request
        if not req:
            continue
        name = req if isinstance(req, str) else f.name.rsplit(".", 1)[-1]
        kind = f.kind
        if kind == BOUND:
            out.append(RequestField(name, f.name, f.setting, "float64", UNSET_DOUBLE))
            cf, cdb = curve_names(name)
            out.append(RequestField(cf, f.name, f.setting, "float64[]", ()))
            out.append(RequestField(cdb, f.name, f.setting, "float64[]", ()))
        elif kind == DOUBLE:
            # "unset" is -1: only settings that are never negative can be carried this way
            assert f.setting.lo is not None and f.setting.lo >= 0.0, f"{f.name}: a request double must be >= 0"
            out.append(RequestField(name, f.name, f.setting, "float64", UNSET_DOUBLE))
        elif kind == INTEGER:
            assert f.setting.lo is not None and f.setting.lo >= 1, f"{f.name}: a request integer must be >= 1"
            out.append(RequestField(name, f.name, f.setting, "uint32", 0))
        elif kind == BOOL:
            out.append(RequestField(name, f.name, f.setting, "int8", -1))
        elif kind == STRING:
            out.append(RequestField(name, f.name, f.setting, "string", ""))
        elif kind == STRING_ARRAY:
            out.append(RequestField(name, f.name, f.setting, "string[]", ()))
        else:
            raise TypeError(f"{f.name}: a {kind} setting cannot be carried by a request")
    return tuple(out)


REQUEST_FIELDS: tuple[RequestField, ...] = _request_fields()
"""Every ``Tune`` request field that carries a campaign setting, in declaration order."""
OTHER_REQUEST_FIELDS = {"initial_parameters": "float64[]"}
"""The request's fields that are not settings: where the campaign starts."""


def _unset_text(f: RequestField) -> str:
    if f.ros_type == "int8":
        return "1 (true) / 0 (false); -1: unset"
    if f.ros_type == "float64":
        return "-1: unset"
    if f.ros_type == "uint32":
        return "0: unset"
    if f.ros_type == "string":
        return '"": unset'
    return "empty: unset"


def tune_request_text() -> str:
    """The request part of ``Tune.srv`` (and the goal of ``Tune.action``), derived from the declarations."""
    lines = [
        "# A tuning campaign. Every setting a request leaves unset is the tuner's: its tuning.* parameter, which is",
        "# the scenario's unless a --params-file or `ros2 param set /tuner tuning.<name>` changed it; a setting the",
        "# scenario leaves out is its declared default. Precedence: defaults < scenario < parameters < request.",
        "# The response's settings_yaml says, for every setting, the value used and where it came from.",
    ]
    width = max(len(f"{f.ros_type} {f.field} {_default_text(f)}") for f in REQUEST_FIELDS) + 1
    other = "float64[] initial_parameters"
    for f in REQUEST_FIELDS:
        decl = f"{f.ros_type} {f.field} {_default_text(f)}".rstrip()
        comment = _field_comment(f)
        lines.append(f"{decl.ljust(width)}# {comment}")
    lines.append(f"{other.ljust(width)}# the tuned vector to start from; empty: the controller's")
    return "\n".join(lines) + "\n"


def _default_text(f: RequestField) -> str:
    if f.ros_type in ("float64[]", "string[]"):
        return ""
    if f.ros_type == "string":
        return '""'
    return repr(f.unset) if f.ros_type == "float64" else str(f.unset)


def _field_comment(f: RequestField) -> str:
    if f.field.endswith(CURVE_F):
        return "S_b(f) as a curve (linear in log f): its frequencies, Hz, increasing; empty: unset"
    if f.field.endswith(CURVE_DB):
        return f"S_b(f) as a curve: its values, dB, one per {f.field.removesuffix(CURVE_DB)}{CURVE_F} entry"
    return f"{f.setting.text()}; {_unset_text(f)}"


def request_overrides(req: Any) -> dict[str, Any]:
    """The settings a ``Tune`` request (or action goal) names, by flat name; unset fields are left out.

    Raises
    ------
    InvalidParameterError
        Naming the request field: a boolean field not -1, 0 or 1, a bound given twice or a curve whose arrays
        differ in length.
    """
    out: dict[str, Any] = {}
    for f in REQUEST_FIELDS:
        if _is_curve(f.field):
            continue
        v = getattr(req, f.field)
        if f.setting.kind == BOUND:
            base = f.field
            cf, cdb = curve_names(base)
            curve_f = [float(x) for x in getattr(req, cf)]
            curve_db = [float(x) for x in getattr(req, cdb)]
            constant = float(v)
            if curve_f or curve_db:
                if constant != UNSET_DOUBLE:
                    raise InvalidParameterError(base, constant, f"give either a constant or a curve ({cf}), not both")
                out[f.flat] = SensitivityBound.from_arrays(math.nan, curve_f, curve_db, (base, cf, cdb))
            elif constant != UNSET_DOUBLE:  # another negative number, NaN: refused, not taken for unset
                out[f.flat] = SensitivityBound.parse(constant, base)
        elif f.ros_type == "float64":
            if float(v) != UNSET_DOUBLE:
                out[f.flat] = f.setting.check(f.field, float(v))
        elif f.ros_type == "uint32":
            if int(v) != 0:
                out[f.flat] = f.setting.check(f.field, int(v))
        elif f.ros_type == "int8":
            if int(v) not in (-1, 0, 1):
                raise InvalidParameterError(f.field, int(v), "must be 1 (true), 0 (false) or -1 (unset)")
            if int(v) != -1:
                out[f.flat] = bool(int(v))
        elif f.ros_type == "string":
            if str(v):
                out[f.flat] = f.setting.check(f.field, str(v))
        elif f.ros_type == "string[]" and len(v):
            out[f.flat] = tuple(str(x) for x in v)
    return out


def set_request(req: Any, values: Mapping[str, Any]) -> Any:
    """Fill a ``Tune`` request's setting fields from ``values`` (request field -> value, ``None`` = unset);
    returns ``req``. A bound may be a number or a list of ``(f_hz, sb_db)`` points.

    Raises
    ------
    InvalidParameterError
        For a name that is not a request field.
    """
    fields = {f.field: f for f in REQUEST_FIELDS}
    for name, v in values.items():
        if v is None:
            continue
        if name in OTHER_REQUEST_FIELDS:
            setattr(req, name, [float(x) for x in v])
            continue
        f = fields.get(name)
        if f is None:
            raise InvalidParameterError(name, v, f"not a Tune request field ({', '.join(fields)})")
        if f.setting.kind == BOUND and not _is_curve(f.field):
            # carried as given (the tuner judges it): a number, a bound, or (f_hz, sb_db) points
            cf, cdb = curve_names(name)
            if isinstance(v, SensitivityBound):
                v = v.plain()
            if isinstance(v, list | tuple):
                setattr(req, name, UNSET_DOUBLE)
                setattr(req, cf, [float(p[0]) for p in v])
                setattr(req, cdb, [float(p[1]) for p in v])
            else:
                setattr(req, name, float(v))
        elif f.ros_type == "int8":
            setattr(req, name, int(bool(v)))
        elif f.ros_type in ("string[]", "float64[]"):
            setattr(req, name, list(v))
        elif f.ros_type == "float64":
            setattr(req, name, float(v))
        else:
            setattr(req, name, v)
    return req


# -- the tuner's tuning.* parameters ---------------------------------------------------------------------------
@dataclass(frozen=True)
class TuningParameter:
    """One ``tuning.*`` parameter of the tuner: its name, kind (``double``, ``integer``, ``bool``, ``string``,
    ``double[]``, ``string[]``), the campaign setting's flat name and declaration."""

    name: str
    kind: str
    flat: str
    setting: Setting


def tuning_parameters() -> tuple[TuningParameter, ...]:
    """The tuner's ``tuning.*`` parameters: every campaign setting (a bound as a constant and a curve)."""
    out: list[TuningParameter] = []
    for f in flat_declared(CampaignSettings):
        if f.name in NOT_SETTINGS:
            continue
        name = TUNING_PREFIX + f.name
        if f.kind == BOUND:
            cf, cdb = curve_names(name)
            out.append(TuningParameter(name, DOUBLE, f.name, f.setting))
            out.append(TuningParameter(cf, DOUBLE_ARRAY, f.name, f.setting))
            out.append(TuningParameter(cdb, DOUBLE_ARRAY, f.name, f.setting))
        else:
            out.append(TuningParameter(name, f.kind, f.name, f.setting))
    return tuple(out)


def tuning_parameter_values(settings: CampaignSettings) -> dict[str, Any]:
    """The ``tuning.*`` parameter values that say ``settings`` (a bound's constant is NaN when it is a curve)."""
    values = campaign_values(settings)
    out: dict[str, Any] = {}
    for p in tuning_parameters():
        v = values[p.flat]
        if isinstance(v, SensitivityBound):
            constant, curve_f, curve_db = v.curve_arrays()
            v = constant if p.kind == DOUBLE else curve_f if p.name.endswith(CURVE_F) else curve_db
        out[p.name] = list(v) if isinstance(v, tuple) else v
    return out


def settings_from_parameters(values: Mapping[str, Any]) -> dict[str, Any]:
    """Flat campaign settings from ``tuning.*`` parameter values (every name of :func:`tuning_parameters`).

    Raises
    ------
    InvalidParameterError
        Naming the parameter: a bound that is both a constant and a curve, or neither.
    """
    out: dict[str, Any] = {}
    for p in tuning_parameters():
        v = values[p.name]
        if p.setting.kind == BOUND:
            if p.kind != DOUBLE:
                continue
            cf, cdb = curve_names(p.name)
            out[p.flat] = SensitivityBound.from_arrays(float(v), values[cf], values[cdb], (p.name, cf, cdb))
        else:
            out[p.flat] = tuple(v) if isinstance(v, list | tuple) else v
    return out


# -- ift-ros tune's flags ------------------------------------------------------------------------------------
def _flag(f: RequestField) -> str:
    return "--" + f.field.replace("_", "-")


def _bound_arg(text: str) -> float | tuple[tuple[float, float], ...]:
    """``9.5`` or ``10:6,100:8,1000:9`` (f_hz:sb_db points)."""
    if ":" not in text:
        return float(text)
    try:
        return tuple((float(a), float(b)) for a, b in (p.split(":") for p in text.split(",")))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give dB, or f_hz:sb_db points as 10:6,100:8,1000:9") from None


def add_request_flags(p: argparse.ArgumentParser, defaults: Mapping[str, Any] | None = None) -> None:
    """Add one flag per request setting to ``p`` (``--sb-db``, ``--epsilon-db``, ... ``--constrained`` /
    ``--unconstrained``), each unset by default: the tuner's value (the scenario's) then holds. Their help is the
    declaration's text."""
    for f in REQUEST_FIELDS:
        if _is_curve(f.field):
            continue
        help_ = f"{f.setting.text()} (default: the tuner's, i.e. the scenario's)"
        if f.setting.kind == BOUND:
            p.add_argument(_flag(f), type=_bound_arg, metavar="DB|F:DB,...", help=help_ + "; a curve as f_hz:sb_db,...")
        elif f.ros_type == "int8":
            g = p.add_mutually_exclusive_group()
            g.add_argument(_flag(f), dest=f.field, action="store_true", default=None, help=help_)
            g.add_argument("--un" + f.field, dest=f.field, action="store_false", help=f"{f.field}: false")
        elif f.ros_type == "string":
            p.add_argument(_flag(f), choices=f.setting.choices or None, help=help_)
        elif f.ros_type == "string[]":
            p.add_argument(_flag(f), nargs="+", metavar="NAME", help=help_)
        elif f.ros_type == "uint32":
            p.add_argument(_flag(f), type=int, help=help_)
        else:
            p.add_argument(_flag(f), type=float, help=help_)


def request_values(a: argparse.Namespace) -> dict[str, Any]:
    """The request fields the parsed flags of :func:`add_request_flags` set (request field -> value)."""
    out: dict[str, Any] = {}
    for f in REQUEST_FIELDS:
        if _is_curve(f.field):
            continue
        v = getattr(a, f.field, None)
        if v is not None:
            out[f.field] = v
    return out


# -- the interface files ---------------------------------------------------------------------------------------
TUNE_FILES = ("srv/Tune.srv", "action/Tune.action")
"""The interface files whose first part is :func:`tune_request_text` (relative to the package's spec folder)."""


def with_tune_request(text: str) -> str:
    """``text`` (a ``Tune.srv`` or ``Tune.action``) with its first part (before the first ``---``) replaced by
    :func:`tune_request_text`; the comment lines at its top that precede the generated ones are kept."""
    head, sep, rest = text.partition("\n---\n")
    if not sep:
        raise ValueError("not a service or action definition: no '---' line")
    kept = []
    for line in head.splitlines():
        if not line.startswith("#") or line.startswith("# A tuning campaign."):
            break
        kept.append(line)
    own = "\n".join(kept) + "\n" if kept else ""
    return own + tune_request_text() + "---\n" + rest


def write_tune_interfaces(spec_dir: Path) -> list[Path]:
    """Rewrite the request part of the ``Tune`` interfaces under ``spec_dir`` (``msgs_spec/ift_ros_msgs``);
    returns the files that changed."""
    changed = []
    for rel in TUNE_FILES:
        path = spec_dir / rel
        old = path.read_text()
        new = with_tune_request(old)
        if new != old:
            path.write_text(new)
            changed.append(path)
    return changed

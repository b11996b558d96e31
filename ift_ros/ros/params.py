"""The controller's ROS parameters, derived from the core's declarations.

* Controller parameters: every flat name of :class:`~ift_ros.core.model.controllers.ControllerParams`
  (:func:`~ift_ros.core.declare.flat_declared`): ``kp``, ``fd_hz``, ``fi_hz``, ``lp_f_hz``, ``lp_zeta``, four double
  arrays for the notches (one entry per notch), ``ff_acc``, ``ff_vel``, ``ff_snap``, ``ff_jerk``, and
  ``ripple_enabled`` plus the ripple compensation's coefficients. Descriptions, units and ranges are the
  declarations'; validation is the core's (:func:`params_from_values` builds the frozen object, which checks
  itself).
* ``safety.*``: the controller's own gate, :class:`~ift_ros.core.tune.safety.GateSettings`.
* ``campaign.*``: the campaign that owns the controller (``campaign.id``) and the bound it promised
  (``campaign.sb_db`` or the curve ``campaign.sb_curve_f_hz``/``campaign.sb_curve_db``, ``campaign.epsilon_db``),
  from :class:`~ift_ros.core.tune.ift.FeedbackSettings`' declarations; the tuner sets them in one atomic call when it
  claims the controller, and the gate judges the campaign's sets on them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType, ParameterValue
from rcl_interfaces.msg import Parameter as ParameterMsg

from ift_ros.core.declare import (
    BOOL,
    DOUBLE,
    DOUBLE_ARRAY,
    INTEGER,
    STRING,
    STRING_ARRAY,
    Setting,
    declaration,
    flat_declared,
    flat_values,
    from_flat,
)
from ift_ros.core.model.controllers import ControllerParams
from ift_ros.core.tune.ift import FeedbackSettings, SensitivityBound
from ift_ros.core.tune.safety import FEEDBACK_FIELDS, GateSettings
from ift_ros.errors import InvalidParameterError
from ift_ros.ros.settings import curve_names


@dataclass(frozen=True)
class ParamSpec:
    """One parameter as ROS declares it.

    Attributes
    ----------
    name : str
    kind : {"double", "double[]", "bool", "integer", "string", "string[]"}
    setting : Setting
        The core's declaration: description, unit, range (``hi`` may be ``"nyquist"``, resolved per sample time).
    per : str
        For an array over a group's elements, the element (``"notch"``); ``""`` otherwise.
    """

    name: str
    kind: str
    setting: Setting
    per: str = ""

    @property
    def description(self) -> str:
        return self.setting.text() + (f"; one entry per {self.per}" if self.per else "")


SPECS: tuple[ParamSpec, ...] = tuple(
    ParamSpec(f.name, f.kind, f.setting, f.group.element if f.group is not None and f.group.many else "")
    for f in flat_declared(ControllerParams)
)
"""Every controller parameter, in declaration order."""

NAMES = tuple(s.name for s in SPECS)

FEEDBACK_NAMES = tuple(f.name for f in flat_declared(ControllerParams) if f.path[0] in FEEDBACK_FIELDS)
"""The parameters of the feedback loop: a set that changes one of them passes the controller's safety gate."""
NOTCH_FIELDS = tuple(f.name for f in flat_declared(ControllerParams) if f.path[0] == "notches")

SAFETY_PREFIX = "safety."
SAFETY_SPECS: tuple[ParamSpec, ...] = tuple(
    ParamSpec(SAFETY_PREFIX + f.name, f.kind, f.setting) for f in flat_declared(GateSettings)
)
"""The controller's safety-gate parameters (see :mod:`ift_ros.ros.nodes.controller`)."""
SAFETY_NAMES = tuple(s.name for s in SAFETY_SPECS)
SAFETY_ENFORCE, SAFETY_CHECK_BOUND, SAFETY_SB_DB, SAFETY_EPSILON_DB = (
    f"{SAFETY_PREFIX}{n}" for n in ("enforce", "check_bound", "sb_db", "epsilon_db")
)
assert set(SAFETY_NAMES) == {SAFETY_ENFORCE, SAFETY_CHECK_BOUND, SAFETY_SB_DB, SAFETY_EPSILON_DB}

CAMPAIGN_ID = "campaign.id"
"""The campaign that owns the controller parameters while it runs ("" = none): a set of a controller parameter is
accepted then only in a set that names the same ``campaign.id`` (the tuner's own)."""
CAMPAIGN_OWNER = "campaign.owner"
"""The tuner process instance that claimed ``campaign.id`` (set with it): the controller drops the lock once that
instance stops beating."""
CAMPAIGN_SB_DB = "campaign.sb_db"
CAMPAIGN_SB_CURVE_F_HZ, CAMPAIGN_SB_CURVE_DB = curve_names(CAMPAIGN_SB_DB)
CAMPAIGN_EPSILON_DB = "campaign.epsilon_db"
_BOUND = declaration(FeedbackSettings, "bound")
CAMPAIGN_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec(CAMPAIGN_SB_DB, DOUBLE, _BOUND),
    ParamSpec(CAMPAIGN_SB_CURVE_F_HZ, DOUBLE_ARRAY, _BOUND),
    ParamSpec(CAMPAIGN_SB_CURVE_DB, DOUBLE_ARRAY, _BOUND),
    ParamSpec(CAMPAIGN_EPSILON_DB, DOUBLE, declaration(FeedbackSettings, "epsilon_db")),
)
"""The bound the campaign that owns the controller promised (NaN / empty while none does)."""
CAMPAIGN_BOUND_NAMES = tuple(s.name for s in CAMPAIGN_SPECS)

_KIND = {s.name: s.kind for s in (*SPECS, *SAFETY_SPECS, *CAMPAIGN_SPECS)}

Value = float | bool | list[float]


def values_of(p: ControllerParams) -> dict[str, Value]:
    """The ROS parameter values of ``p`` (``ts_s`` and ``notch_gain`` are not ones: the scenario fixes them)."""
    return flat_values(p)


def changed_values(p: ControllerParams, in_force: ControllerParams | None) -> dict[str, Value]:
    """The ROS parameter values of ``p`` that differ from those of ``in_force`` (all of them when it is None, or
    when none differs: a set must still name one). Why: a set names only what it changes, as ``ros2 param set``
    does; the controller makes the rest from its current values, and rclpy's per-parameter work (checks, the
    parameter event) shrinks with it."""
    values = values_of(p)
    if in_force is None:
        return values
    old = values_of(in_force)
    changed = {k: v for k, v in values.items() if _differs(v, old[k])}
    return changed or values


def _differs(a: Value, b: Value) -> bool:
    if isinstance(a, list | tuple) or isinstance(b, list | tuple):
        return list(a) != list(b)  # type: ignore[arg-type]
    return bool(a != b) or type(a) is not type(b)


def params_from_values(values: Mapping[str, Any], *, ts_s: float, notch_gain: str = "literal") -> ControllerParams:
    """Build (and so validate) the controller that ``values`` (every name in :data:`NAMES`) describe, at sample
    time ``ts_s`` (s) with eq. (30) read as ``notch_gain`` (both fixed by the scenario, not ROS parameters).

    Validation is the core's, so the filters stay realisable: frequencies in (0, Nyquist), dampings > 0, every
    section's poles and each notch's zeros strictly inside the unit circle.

    Raises
    ------
    InvalidParameterError
        Naming the first bad parameter: a value out of range, notch arrays of different lengths, ...
    """
    return from_flat(ControllerParams, values, ts_s=ts_s, notch_gain=notch_gain)  # type: ignore[no-any-return]


def gate_from_values(values: Mapping[str, Any]) -> GateSettings:
    """The gate's settings from the ``safety.*`` values (every name in :data:`SAFETY_NAMES`).

    Raises
    ------
    InvalidParameterError
        Naming the ``safety.*`` parameter and its rule.
    """
    kwargs = {name.removeprefix(SAFETY_PREFIX): values[name] for name in SAFETY_NAMES}
    try:
        return GateSettings(**kwargs)
    except InvalidParameterError as exc:
        raise InvalidParameterError(SAFETY_PREFIX + exc.name, exc.value, exc.allowed) from None


def campaign_bound_values(bound: SensitivityBound | None, epsilon_db: float) -> dict[str, Any]:
    """The ``campaign.*`` bound values for ``bound`` (None: no campaign, NaN and empty)."""
    if bound is None:
        return {
            CAMPAIGN_SB_DB: math.nan,
            CAMPAIGN_SB_CURVE_F_HZ: [],
            CAMPAIGN_SB_CURVE_DB: [],
            CAMPAIGN_EPSILON_DB: 0.0,
        }
    constant, curve_f, curve_db = bound.curve_arrays()
    return {
        CAMPAIGN_SB_DB: constant,
        CAMPAIGN_SB_CURVE_F_HZ: curve_f,
        CAMPAIGN_SB_CURVE_DB: curve_db,
        CAMPAIGN_EPSILON_DB: float(epsilon_db),
    }


def campaign_bound_from_values(values: Mapping[str, Any]) -> tuple[SensitivityBound, float]:
    """The bound and epsilon the ``campaign.*`` values say.

    Raises
    ------
    InvalidParameterError
        Naming the ``campaign.*`` parameter.
    """
    bound = SensitivityBound.from_arrays(
        float(values[CAMPAIGN_SB_DB]),
        [float(x) for x in values[CAMPAIGN_SB_CURVE_F_HZ]],
        [float(x) for x in values[CAMPAIGN_SB_CURVE_DB]],
        (CAMPAIGN_SB_DB, CAMPAIGN_SB_CURVE_F_HZ, CAMPAIGN_SB_CURVE_DB),
    )
    eps = values[CAMPAIGN_EPSILON_DB]
    spec = declaration(FeedbackSettings, "epsilon_db")
    return bound, float(spec.check(CAMPAIGN_EPSILON_DB, eps))


_TYPES = {
    DOUBLE: ParameterType.PARAMETER_DOUBLE,
    DOUBLE_ARRAY: ParameterType.PARAMETER_DOUBLE_ARRAY,
    BOOL: ParameterType.PARAMETER_BOOL,
    INTEGER: ParameterType.PARAMETER_INTEGER,
    STRING: ParameterType.PARAMETER_STRING,
    STRING_ARRAY: ParameterType.PARAMETER_STRING_ARRAY,
}


def setting_descriptor(
    name: str,
    s: Setting,
    *,
    kind: str = "",
    description: str = "",
    nyquist_hz: float | None = None,
    read_only: bool = False,
) -> ParameterDescriptor:
    """The ``ParameterDescriptor`` of the parameter ``name`` declared by ``s``: type (``kind``, default the
    declaration's), description (default :meth:`Setting.text`), the range rclpy enforces on every set (a closed
    ``FloatingPointRange`` or ``IntegerRange`` where both ends are declared, ``"nyquist"`` resolved with
    ``nyquist_hz``, Hz; the core refuses an open end itself), the choices of a string and ``read_only``."""
    kind = kind or s.kind
    d = ParameterDescriptor(name=name, type=_TYPES[kind], description=description or s.text(), read_only=read_only)
    hi = s.upper(nyquist_hz)
    if kind == DOUBLE and s.lo is not None and hi is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(s.lo), to_value=hi, step=0.0)]
    if kind == INTEGER and s.lo is not None and hi is not None:
        d.integer_range = [IntegerRange(from_value=int(s.lo), to_value=int(hi), step=1)]
    if kind == STRING and s.choices:
        d.additional_constraints = "one of: " + " | ".join(s.choices)
    return d


def descriptor(spec: ParamSpec, *, ts_s: float, read_only: bool = False) -> ParameterDescriptor:
    """The ``ParameterDescriptor`` of ``spec`` at sample time ``ts_s`` (s) (:func:`setting_descriptor`), with the
    notch arrays' rule on each of them."""
    d = setting_descriptor(
        spec.name,
        spec.setting,
        kind=spec.kind,
        description=spec.description,
        nyquist_hz=0.5 / ts_s,
        read_only=read_only,
    )
    if spec.per:
        d.additional_constraints = (
            f"the {', '.join(NOTCH_FIELDS)} arrays must have equal lengths; set them in one atomic call"
        )
    return d


def to_parameter_msgs(values: Mapping[str, Value]) -> list[ParameterMsg]:
    """``rcl_interfaces/Parameter`` messages for ``values`` (controller, ``safety.*`` and ``campaign.*`` bound
    names), e.g. for ``set_parameters_atomically``."""
    out = []
    for name, v in values.items():
        kind = _KIND[name]
        pv = ParameterValue(type=_TYPES[kind])
        if kind == DOUBLE:
            pv.double_value = float(v)  # type: ignore[arg-type]
        elif kind == BOOL:
            pv.bool_value = bool(v)
        else:
            pv.double_array_value = [float(x) for x in v]  # type: ignore[union-attr]
        out.append(ParameterMsg(name=name, value=pv))
    return out

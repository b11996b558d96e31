"""Controller parameters as ROS parameters: names, descriptors, and the mapping to :class:`ControllerParams`.

Every field of :class:`~ift_ros.core.controllers.ControllerParams` is one ROS parameter; notches are four double
arrays of equal length (one entry per notch), ripple compensation is ``ripple_enabled`` plus its coefficients.
Validation is the core's: :func:`params_from_values` builds the frozen object, which checks itself.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, ParameterType, ParameterValue
from rcl_interfaces.msg import Parameter as ParameterMsg

from ift_ros.core.controllers import ControllerParams, LowPass, Notch, RippleCompensation
from ift_ros.errors import InvalidParameterError

DOUBLE = "double"
DOUBLE_ARRAY = "double[]"
BOOL = "bool"

NOTCH_FIELDS = ("notch_fz_hz", "notch_zeta_z", "notch_fp_hz", "notch_zeta_p")


@dataclass(frozen=True)
class ParamSpec:
    """One controller parameter as a ROS parameter.

    Attributes
    ----------
    name : str
    kind : {"double", "double[]", "bool"}
    description : str
        With units.
    range : tuple of float or None
        Inclusive ``[lo, hi]`` for a ``FloatingPointRange``; ``"nyquist"`` as ``hi`` is resolved per sample time.
    """

    name: str
    kind: str
    description: str
    lo: float | None = None
    hi: float | str | None = None


SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("kp", DOUBLE, "PID proportional gain, N/m (> 0)", 0.0, 1e12),
    ParamSpec("fd_hz", DOUBLE, "PID derivative (lead) corner frequency, Hz (0 < fd_hz < Nyquist)", 0.0, "nyquist"),
    ParamSpec("fi_hz", DOUBLE, "PID integrator corner frequency, Hz (0 < fi_hz < Nyquist)", 0.0, "nyquist"),
    ParamSpec("lp_f_hz", DOUBLE, "second-order low-pass corner frequency, Hz (0 < lp_f_hz < Nyquist)", 0.0, "nyquist"),
    ParamSpec("lp_zeta", DOUBLE, "second-order low-pass damping ratio, - (0 < lp_zeta < 10)", 0.0, 10.0),
    ParamSpec("notch_fz_hz", DOUBLE_ARRAY, "notch zero frequencies, Hz, one per notch (0 < f < Nyquist)"),
    ParamSpec("notch_zeta_z", DOUBLE_ARRAY, "notch zero damping ratios, -, one per notch (0 < zeta < 10)"),
    ParamSpec("notch_fp_hz", DOUBLE_ARRAY, "notch pole frequencies, Hz, one per notch (0 < f < Nyquist)"),
    ParamSpec("notch_zeta_p", DOUBLE_ARRAY, "notch pole damping ratios, -, one per notch (0 < zeta < 10)"),
    ParamSpec("ff_acc", DOUBLE, "feedforward gain on the reference acceleration, N s^2/m (a mass)", -1e9, 1e9),
    ParamSpec("ff_vel", DOUBLE, "feedforward gain on the reference velocity, N s/m", -1e9, 1e9),
    ParamSpec("ripple_enabled", BOOL, "force-ripple compensation on/off"),
    ParamSpec("ripple_kc", DOUBLE, "ripple compensation gain from reference velocity to force, N s/m (finite)"),
    ParamSpec("ripple_w0_rad_per_m", DOUBLE, "ripple spatial fundamental, rad/m (> 0)", 0.0, 1e9),
    ParamSpec("ripple_a", DOUBLE_ARRAY, "ripple sine coefficients a_k, - (as many as ripple_b, at most 32)"),
    ParamSpec("ripple_b", DOUBLE_ARRAY, "ripple cosine coefficients b_k, - (as many as ripple_a)"),
    ParamSpec("ripple_gamma0", DOUBLE, "ripple offset coefficient gamma0, - (finite)"),
    ParamSpec("ripple_gamma1", DOUBLE, "ripple slope coefficient gamma1, 1/m (finite)"),
)
"""Every controller parameter, in declaration order."""

NAMES = tuple(s.name for s in SPECS)

FEEDBACK_NAMES = ("kp", "fd_hz", "fi_hz", "lp_f_hz", "lp_zeta", *NOTCH_FIELDS)
"""The parameters of the feedback loop: a set that changes one of them passes the controller's safety gate."""

SAFETY_ENFORCE = "safety.enforce"
SAFETY_CHECK_BOUND = "safety.check_bound"
SAFETY_SB_DB = "safety.sb_db"
SAFETY_EPSILON_DB = "safety.epsilon_db"
SAFETY_NAMES = (SAFETY_ENFORCE, SAFETY_CHECK_BOUND, SAFETY_SB_DB, SAFETY_EPSILON_DB)
"""The controller's safety-gate parameters (see :mod:`ift_ros.ros.nodes.controller`)."""
CAMPAIGN_ID = "campaign.id"
"""The campaign that owns the controller parameters while it runs ("" = none): a set of a controller parameter is
accepted then only in a set that names the same ``campaign.id`` (the tuner's own)."""
CAMPAIGN_OWNER = "campaign.owner"
"""The tuner process instance that claimed ``campaign.id`` (set with it): the controller drops the lock once that
instance stops beating."""
_KIND = {s.name: s.kind for s in SPECS}

Value = float | bool | list[float]


def values_of(p: ControllerParams) -> dict[str, Value]:
    """The ROS parameter values of ``p`` (``ts_s`` is not one: it is fixed by the scenario)."""
    rip = p.ripple
    return {
        "kp": p.kp,
        "fd_hz": p.fd_hz,
        "fi_hz": p.fi_hz,
        "lp_f_hz": p.lowpass.f_hz,
        "lp_zeta": p.lowpass.zeta,
        "notch_fz_hz": [n.fz_hz for n in p.notches],
        "notch_zeta_z": [n.zeta_z for n in p.notches],
        "notch_fp_hz": [n.fp_hz for n in p.notches],
        "notch_zeta_p": [n.zeta_p for n in p.notches],
        "ff_acc": p.ff_acc,
        "ff_vel": p.ff_vel,
        "ripple_enabled": rip is not None,
        "ripple_kc": rip.kc if rip is not None else 1.0,
        "ripple_w0_rad_per_m": rip.w0_rad_per_m if rip is not None else 1.0,
        "ripple_a": list(rip.a) if rip is not None else [],
        "ripple_b": list(rip.b) if rip is not None else [],
        "ripple_gamma0": rip.gamma0 if rip is not None else 0.0,
        "ripple_gamma1": rip.gamma1 if rip is not None else 0.0,
    }


def _double(values: Mapping[str, Any], name: str) -> float:
    v = values[name]
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise InvalidParameterError(name, v, "must be a double")
    return float(v)


def _doubles(values: Mapping[str, Any], name: str) -> tuple[float, ...]:
    v = values[name]
    if isinstance(v, str | bytes) or not hasattr(v, "__len__"):
        raise InvalidParameterError(name, v, "must be a double array")
    out = []
    for x in v:
        if isinstance(x, bool) or not isinstance(x, int | float):
            raise InvalidParameterError(name, list(v), "must be a double array")
        out.append(float(x))
    return tuple(out)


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
    missing = [n for n in NAMES if n not in values]
    if missing:
        raise InvalidParameterError(missing[0], None, "is required")
    notch = [_doubles(values, n) for n in NOTCH_FIELDS]
    for name, arr in zip(NOTCH_FIELDS[1:], notch[1:], strict=True):
        if len(arr) != len(notch[0]):
            raise InvalidParameterError(
                name,
                list(arr),
                f"must have one entry per notch, like notch_fz_hz ({len(notch[0])}); set all four at once",
            )
    notches = tuple(Notch(fz, zz, fp, zp) for fz, zz, fp, zp in zip(*notch, strict=True))
    enabled = values["ripple_enabled"]
    if not isinstance(enabled, bool):
        raise InvalidParameterError("ripple_enabled", enabled, "must be a bool")
    ripple = None
    if enabled:
        ripple = RippleCompensation(
            kc=_double(values, "ripple_kc"),
            w0_rad_per_m=_double(values, "ripple_w0_rad_per_m"),
            a=_doubles(values, "ripple_a"),
            b=_doubles(values, "ripple_b"),
            gamma0=_double(values, "ripple_gamma0"),
            gamma1=_double(values, "ripple_gamma1"),
        )
    return ControllerParams(
        kp=_double(values, "kp"),
        fd_hz=_double(values, "fd_hz"),
        fi_hz=_double(values, "fi_hz"),
        lowpass=LowPass(_double(values, "lp_f_hz"), _double(values, "lp_zeta")),
        notches=notches,
        ff_acc=_double(values, "ff_acc"),
        ff_vel=_double(values, "ff_vel"),
        ripple=ripple,
        ts_s=ts_s,
        notch_gain=notch_gain,
    )


_TYPES = {
    DOUBLE: ParameterType.PARAMETER_DOUBLE,
    DOUBLE_ARRAY: ParameterType.PARAMETER_DOUBLE_ARRAY,
    BOOL: ParameterType.PARAMETER_BOOL,
}


def descriptor(spec: ParamSpec, *, ts_s: float) -> ParameterDescriptor:
    """The ``ParameterDescriptor`` of ``spec`` at sample time ``ts_s`` (s): type, description, range."""
    d = ParameterDescriptor(name=spec.name, type=_TYPES[spec.kind], description=spec.description)
    if spec.lo is not None and spec.hi is not None:
        hi = 0.5 / ts_s if spec.hi == "nyquist" else float(spec.hi)
        d.floating_point_range = [FloatingPointRange(from_value=float(spec.lo), to_value=hi, step=0.0)]
    if spec.kind == DOUBLE_ARRAY and spec.name.startswith("notch_"):
        d.additional_constraints = "the four notch_* arrays must have equal lengths; set them in one atomic call"
    return d


def to_parameter_msgs(values: Mapping[str, Value]) -> list[ParameterMsg]:
    """``rcl_interfaces/Parameter`` messages for ``values`` (names from :data:`NAMES`), e.g. for
    ``set_parameters_atomically``."""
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

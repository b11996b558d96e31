"""The stage controller: feedback ``C_fb = C_PID C_LP prod N_i`` (paper 1 eqs. 28-30), acceleration/velocity
feedforward (paper 2 ``F(s) = rho1 s^2 + rho2 s``) and force-ripple compensation (paper 2 section IV.A).

Parameters are one frozen, self-validating object (:class:`ControllerParams`); :func:`realise` turns it into the
discrete filter the 10 kHz loop runs (:class:`ControllerRealisation`).

Discretisation (stated, and relied on by the IFT filters)
--------------------------------------------------------
* ``C_PID C_LP`` is discretised as one rational function with plain Tustin (``K = 2/Ts``, no prewarp). The
  integrator is kept as its own section ``(Ts/2)(1 + z^-1)/(1 - z^-1)``.
* Each notch is discretised with Tustin prewarped at its zero frequency ``fz_hz``, so the notch sits exactly at
  ``fz_hz``.
* Because ``K`` of the PID group does not depend on ``rho``, ``C_m(z) = (1/C(z)) dC(z)/drho_m`` (eq. 22) equals
  the plain-Tustin image of the continuous ``(1/C_PID) dC_PID/drho_m``: the filters are exact, not approximate.
* A notch's ``K`` depends on ``fz_hz`` (the prewarp), so its filter for ``fz_hz`` differentiates the discrete
  section's coefficients themselves, through ``wz`` and through ``K(wz)`` (:func:`feedback_gradient_filters`).

Eq. (30)'s notch gain
---------------------
Printed, eq. (30) multiplies the notch by ``wp/wz``, which gives it the DC gain ``wz/wp`` (1.22 for Table 1's N1);
``(wp/wz)^2`` (DC gain 1) is the likely intended form. ``ControllerParams.notch_gain`` chooses: ``"literal"``
(the printed ``wp/wz``, the default) or ``"squared"`` (``(wp/wz)^2``).
"""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from ift_ros.core.declare import NYQUIST, check_declared, group, setting
from ift_ros.core.model.lti import (
    ComplexArray,
    FloatArray,
    biquad_from_z,
    sos_is_stable,
    sos_response,
    tustin,
    tustin_k,
)
from ift_ros.core.model.plants import TS_DEFAULT_S
from ift_ros.errors import InvalidParameterError

TWO_PI = 2.0 * math.pi
# The PID corners' floor: a corner at 1 uHz is already a pure P / D / I term, and below about 1e-300 Hz the
# discretisation overflows, so the range is closed at a finite value instead of at 0.
CORNER_FLOOR_HZ = 1e-6


def _finite(name: str, value: float) -> float:
    # A number, not something float() happens to parse: a string "1" would be stored as a string.
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise InvalidParameterError(name, value, "must be a number")
    v = float(value)
    if not math.isfinite(v):
        raise InvalidParameterError(name, value, "must be finite")
    return v


def _in_range(name: str, value: float, lo: float, hi: float, *, lo_open: bool = True, unit: str = "") -> float:
    allowed = f"must lie in {'(' if lo_open else '['}{lo:g}, {hi:g}){unit}"
    try:
        v = _finite(name, value)
    except InvalidParameterError as exc:  # say the range too, not only "must be finite"
        raise InvalidParameterError(name, value, f"{exc.allowed}; {allowed}") from None
    ok_lo = v > lo if lo_open else v >= lo
    if not ok_lo or not v < hi:
        raise InvalidParameterError(name, value, allowed)
    return v


@dataclass(frozen=True)
class LowPass:
    """Second-order low-pass ``w^2 / (s^2 + 2 zeta w s + w^2)`` (eq. 29)."""

    f_hz: float = setting(
        description="second-order low-pass corner frequency", unit="Hz", lo=0.0, hi=NYQUIST, lo_open=True, hi_open=True
    )
    zeta: float = setting(
        description="second-order low-pass damping ratio", lo=0.0, hi=10.0, lo_open=True, hi_open=True
    )

    def validated(self, nyquist_hz: float, prefix: str = "lp_") -> LowPass:
        check_declared(self, prefix=prefix, nyquist_hz=nyquist_hz)
        return self


@dataclass(frozen=True)
class Notch:
    """Notch ``(wp/wz) (s^2 + 2 zz wz s + wz^2) / (s^2 + 2 zp wp s + wp^2)`` (eq. 30), frequencies in Hz.

    ``zeta_z > 0`` is required so the filter stays invertible (the feedforward tuners filter by ``1/C``).
    """

    fz_hz: float = setting(
        description="notch zero frequency", unit="Hz", lo=0.0, hi=NYQUIST, lo_open=True, hi_open=True
    )
    zeta_z: float = setting(description="notch zero damping ratio", lo=0.0, hi=10.0, lo_open=True, hi_open=True)
    fp_hz: float = setting(
        description="notch pole frequency", unit="Hz", lo=0.0, hi=NYQUIST, lo_open=True, hi_open=True
    )
    zeta_p: float = setting(description="notch pole damping ratio", lo=0.0, hi=10.0, lo_open=True, hi_open=True)

    def validated(self, nyquist_hz: float, prefix: str) -> Notch:
        check_declared(self, prefix=f"{prefix}.", nyquist_hz=nyquist_hz)
        if not math.isfinite(self.fp_hz / self.fz_hz):
            raise InvalidParameterError(
                f"{prefix}.fz_hz", self.fz_hz, f"too small against fp_hz={self.fp_hz:g}: the notch gain fp/fz overflows"
            )
        return self


@dataclass(frozen=True)
class RippleCompensation:
    """Paper 2's additive force-ripple compensation (section IV.A)::

        F_fr(t) = kc v(t) [sum_k a_k sin(k w0 r(t)) + sum_k b_k cos(k w0 r(t)) + gamma0 + gamma1 r(t)]

    with ``r``, ``v`` the reference position (m) and velocity (m/s).

    Attributes
    ----------
    kc : float
        Gain from reference velocity to the approximated controller output, N s/m.
    w0_rad_per_m : float
        Spatial fundamental of the ripple, rad/m (known beforehand, e.g. from the magnet pitch).
    a, b : tuple of float, length n_harmonics
        Sine and cosine coefficients (dimensionless).
    gamma0 : float
        Offset term (dimensionless). ``gamma1`` : slope term, 1/m.
    """

    kc: float = setting(1.0, description="ripple compensation gain from reference velocity to force", unit="N s/m")
    w0_rad_per_m: float = setting(
        1.0, description="ripple spatial fundamental", unit="rad/m", lo=0.0, hi=1e9, lo_open=True, hi_open=True
    )
    a: tuple[float, ...] = setting((), description="ripple sine coefficients a_k (as many as b, at most 32)")
    b: tuple[float, ...] = setting((), description="ripple cosine coefficients b_k (as many as a)")
    gamma0: float = setting(0.0, description="ripple offset coefficient gamma0")
    gamma1: float = setting(0.0, description="ripple slope coefficient gamma1", unit="1/m")

    def validated(self) -> RippleCompensation:
        check_declared(self, prefix="ripple_")
        if len(self.a) != len(self.b):
            raise InvalidParameterError(
                "ripple_b", list(self.b), f"must have the same length as ripple_a ({len(self.a)})"
            )
        if len(self.a) > 32:
            raise InvalidParameterError("ripple_a", list(self.a), "at most 32 harmonics")
        return self

    @property
    def theta(self) -> FloatArray:
        """The tuned vector ``[a_1..a_n, b_1..b_n, gamma0, gamma1]``."""
        return np.array([*self.a, *self.b, self.gamma0, self.gamma1], dtype=float)

    def with_theta(self, theta: Sequence[float] | FloatArray) -> RippleCompensation:
        n = len(self.a)
        th = [float(x) for x in theta]
        if len(th) != 2 * n + 2:
            raise InvalidParameterError("theta", th, f"needs {2 * n + 2} values (a, b, gamma0, gamma1)")
        return replace(self, a=tuple(th[:n]), b=tuple(th[n : 2 * n]), gamma0=th[2 * n], gamma1=th[2 * n + 1])

    def basis(self, r_m: FloatArray, v_m_s: FloatArray) -> FloatArray:
        """Regressors of ``F_fr`` with respect to ``theta``, shape (len(theta), N), in N per unit parameter."""
        n = len(self.a)
        out = np.empty((2 * n + 2, len(r_m)))
        scale = self.kc * v_m_s
        for k in range(1, n + 1):
            out[k - 1] = scale * np.sin(k * self.w0_rad_per_m * r_m)
            out[n + k - 1] = scale * np.cos(k * self.w0_rad_per_m * r_m)
        out[2 * n] = scale
        out[2 * n + 1] = scale * r_m
        return out

    def force(self, r_m: FloatArray, v_m_s: FloatArray) -> FloatArray:
        """``F_fr(t)`` in N, shape (N,)."""
        return np.asarray(self.theta @ self.basis(r_m, v_m_s))


PAPER1_LOWPASS = LowPass(f_hz=1400.0, zeta=0.80)
"""Table 1's low-pass."""
PAPER1_NOTCHES = (
    Notch(1100.0, 0.12, 900.0, 0.20),
    Notch(430.0, 0.01, 430.0, 0.03),
    Notch(718.0, 0.01, 718.0, 0.05),
    Notch(812.0, 0.01, 812.0, 0.03),
    Notch(1950.0, 0.01, 1850.0, 0.05),
)
"""Table 1's notches N1..N5."""
PRESETS: dict[str, tuple[LowPass, tuple[Notch, ...]]] = {
    "paper1_simulation": (PAPER1_LOWPASS, PAPER1_NOTCHES[:1]),
    "paper1_experiment": (PAPER1_LOWPASS, PAPER1_NOTCHES),
}
"""Controller presets: paper 1's 4th-order-model controller (N1 only) and its experimental one (N1..N5)."""

FEEDBACK_RHO_NAMES = ("kp", "fd_hz", "fi_hz")
"""Paper 1's feedback rho, the default set."""
FEEDFORWARD_RHO_NAMES = ("ff_acc", "ff_vel")
"""Paper 2's feedforward rho, the default set."""
FEEDFORWARD_NAMES = ("ff_acc", "ff_vel", "ff_jerk", "ff_snap")
"""Every feedforward gain a feedforward rho may name, in this order."""
LOWPASS_RHO_NAMES = ("lp_f_hz", "lp_zeta")
NOTCH_RHO_FIELDS = ("fz_hz", "fp_hz", "zeta_z", "zeta_p")
"""Each notch's tunable fields; in a feedback rho they are named ``notch<i>.<field>``, ``i`` from 1."""
NOTCH_GAINS = ("literal", "squared")
"""Readings of eq. (30)'s notch gain: ``wp/wz`` as printed, or ``(wp/wz)^2`` (unit DC gain)."""
_NOTCH_NAME = re.compile(r"notch([1-9][0-9]*)\.(fz_hz|fp_hz|zeta_z|zeta_p)")


def feedback_names(names: Sequence[str], n_notches: int | None = None) -> tuple[str, ...]:
    """Validate a feedback rho's parameter names (empty: paper 1's ``kp, fd_hz, fi_hz``).

    Allowed: ``kp``, ``fd_hz``, ``fi_hz``, ``lp_f_hz``, ``lp_zeta`` and ``notch<i>.fz_hz``, ``.fp_hz``,
    ``.zeta_z``, ``.zeta_p`` for ``i`` in ``1..n_notches`` (any ``i >= 1`` when ``n_notches`` is None).

    Raises
    ------
    InvalidParameterError
        ``feedback_parameters``, naming the unknown, duplicated or out-of-range name.
    """
    out = tuple(names)
    if not out:
        return FEEDBACK_RHO_NAMES
    allowed = f"allowed: {', '.join(FEEDBACK_RHO_NAMES + LOWPASS_RHO_NAMES)}, notch<i>.{{{','.join(NOTCH_RHO_FIELDS)}}}"
    for i, name in enumerate(out):
        if not isinstance(name, str):
            raise InvalidParameterError("feedback_parameters", list(out), f"{name!r} is not a name; {allowed}")
        if name in out[:i]:
            raise InvalidParameterError("feedback_parameters", list(out), f"{name!r} is named twice")
        if name in FEEDBACK_RHO_NAMES or name in LOWPASS_RHO_NAMES:
            continue
        m = _NOTCH_NAME.fullmatch(name)
        if m is None:
            raise InvalidParameterError("feedback_parameters", list(out), f"unknown parameter {name!r}; {allowed}")
        if n_notches is not None and int(m.group(1)) > n_notches:
            raise InvalidParameterError(
                "feedback_parameters",
                list(out),
                f"{name!r}: the controller has {n_notches} notch{'es' if n_notches != 1 else ''}",
            )
    return out


def feedforward_names(names: Sequence[str]) -> tuple[str, ...]:
    """Validate a feedforward rho's parameter names (empty: paper 2's ``ff_acc, ff_vel``).

    Allowed: ``ff_acc``, ``ff_vel``, ``ff_jerk``, ``ff_snap``, each once, in any order.

    Raises
    ------
    InvalidParameterError
        ``feedforward_parameters``, naming the unknown or duplicated name.
    """
    if isinstance(names, str):
        raise InvalidParameterError("feedforward_parameters", names, "must be a list of names")
    out = tuple(names)
    if not out:
        return FEEDFORWARD_RHO_NAMES
    for i, name in enumerate(out):
        if name not in FEEDFORWARD_NAMES:
            raise InvalidParameterError(
                "feedforward_parameters",
                list(out),
                f"unknown parameter {name!r}; allowed: {', '.join(FEEDFORWARD_NAMES)}",
            )
        if name in out[:i]:
            raise InvalidParameterError("feedforward_parameters", list(out), f"{name!r} is named twice")
    return out


@dataclass(frozen=True)
class ControllerParams:
    """Every parameter of the stage controller; validates itself on construction.

    Attributes
    ----------
    kp : float
        Proportional gain in N/m.
    fd_hz : float
        Derivative corner ``wd / 2 pi`` in Hz.
    fi_hz : float
        Integrator corner ``wi / 2 pi`` in Hz.
    lowpass : LowPass
        Roll-off, required so the PID is realisable.
    notches : tuple of Notch
    ff_acc : float
        Feedforward gain on the reference acceleration, N s^2/m (a mass; paper 2's rho1 in input units).
    ff_vel : float
        Feedforward gain on the reference velocity, N s/m (paper 2's rho2).
    ff_snap : float
        Feedforward gain on the reference snap (4th derivative), N s^4/m: minus the mass times the modes' static
        compliance on a flexible stage (needs a fourth-order reference, or its snap is zero).
    ff_jerk : float
        Feedforward gain on the reference jerk (3rd derivative), N s^3/m: the mass times the loop's delay beyond
        the hold's half sample (actuator, computation, measurement), to first order in that delay.
    ripple : RippleCompensation or None
    ts_s : float
        Sample time in s.
    notch_gain : {"literal", "squared"}
        Eq. (30)'s notch gain read as printed, ``wp/wz``, or as ``(wp/wz)^2`` (see the module docstring).

    Raises
    ------
    InvalidParameterError
        Naming the first bad parameter and its allowed range.
    """

    kp: float = setting(description="PID proportional gain", unit="N/m", lo=0.0, hi=1e12, lo_open=True, hi_open=True)
    fd_hz: float = setting(
        description="PID derivative (lead) corner frequency",
        unit="Hz",
        lo=CORNER_FLOOR_HZ,
        hi=NYQUIST,
        hi_open=True,
    )
    fi_hz: float = setting(
        description="PID integrator corner frequency", unit="Hz", lo=CORNER_FLOOR_HZ, hi=NYQUIST, hi_open=True
    )
    lowpass: LowPass = group(prefix="lp_")
    notches: tuple[Notch, ...] = group((), prefix="notch_", many=True, element="notch")
    ff_acc: float = setting(
        0.0,
        description="feedforward gain on the reference acceleration (a mass)",
        unit="N s^2/m",
        lo=-1e9,
        hi=1e9,
        hi_open=True,
    )
    ff_vel: float = setting(
        0.0, description="feedforward gain on the reference velocity", unit="N s/m", lo=-1e9, hi=1e9, hi_open=True
    )
    ff_snap: float = setting(
        0.0,
        description="feedforward gain on the reference snap (4th derivative; a mass times a compliance)",
        unit="N s^4/m",
        lo=-1e9,
        hi=1e9,
        hi_open=True,
    )
    ff_jerk: float = setting(
        0.0,
        description="feedforward gain on the reference jerk (3rd derivative; a mass times a delay)",
        unit="N s^3/m",
        lo=-1e9,
        hi=1e9,
        hi_open=True,
    )
    ripple: RippleCompensation | None = group(None, prefix="ripple_", optional=True, key="ripple_compensation")
    ts_s: float = TS_DEFAULT_S
    notch_gain: str = "literal"
    extra: dict[str, float] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        if self.notch_gain not in NOTCH_GAINS:
            raise InvalidParameterError("notch_gain", self.notch_gain, f"must be one of {NOTCH_GAINS}")
        _in_range("ts_s", self.ts_s, 0.0, 1.0, unit=" s")
        nyq = 0.5 / self.ts_s
        check_declared(self, nyquist_hz=nyq)
        if not isinstance(self.lowpass, LowPass):
            raise InvalidParameterError("lowpass", self.lowpass, "a LowPass is required (the PID needs a roll-off)")
        self.lowpass.validated(nyq)
        if len(self.notches) > 16:
            raise InvalidParameterError("notches", len(self.notches), "at most 16 notches")
        for i, n in enumerate(self.notches):
            n.validated(nyq, f"notch{i + 1}")
        if self.ripple is not None:
            self.ripple.validated()
        self._check_realisation()

    def _check_realisation(self) -> None:
        """Refuse parameters whose discrete filters are not strictly stable (e.g. a damping so small that the
        poles land on the unit circle in floating point), or whose notch zeros are not strictly inside the unit
        circle (the IFT filters of a notch's ``fz_hz`` and ``zeta_z`` divide by its numerator)."""
        sos = realise(self).sos
        for i, row in enumerate(sos[2:]):
            zeros = np.roots(row[:3]) if np.all(np.isfinite(row[:3])) and row[0] != 0.0 else np.array([np.inf])
            if np.max(np.abs(zeros)) >= 1.0 - 1e-9:
                raise InvalidParameterError(
                    f"notch{i + 1} (zeta_z)",
                    row[:3].tolist(),
                    "the notch zeros are not strictly inside the unit circle",
                )
        names = [
            "PID x low-pass (fd_hz, fi_hz, lp_f_hz, lp_zeta)",
            None,
            *[f"notch{i + 1} (zeta_p)" for i in range(len(self.notches))],
        ]
        for name, row in zip(names, sos, strict=True):
            if name is None:
                continue  # the integrator, on z = 1 by design
            if not np.all(np.isfinite(row)) or not sos_is_stable(row[None, :], margin=1e-9):
                raise InvalidParameterError(name, row[3:].tolist(), "the discrete filter is not strictly stable")

    # -- parameter vectors the tuners work on -------------------------------------------------------------
    @property
    def rho_feedback(self) -> FloatArray:
        """``[kp, fd_hz, fi_hz]``, paper 1's rho."""
        return np.array([self.kp, self.fd_hz, self.fi_hz])

    def with_feedback(self, rho: Sequence[float] | FloatArray) -> ControllerParams:
        r = list(rho)
        if len(r) != 3:
            raise InvalidParameterError("rho", r, "needs 3 values [kp, fd_hz, fi_hz]")
        return replace(self, kp=float(r[0]), fd_hz=float(r[1]), fi_hz=float(r[2]))

    def feedback_vector(self, names: Sequence[str]) -> FloatArray:
        """The feedback rho named by ``names`` (see :func:`feedback_names`), shape (len(names),)."""
        out = []
        for name in feedback_names(names, len(self.notches)):
            if name in LOWPASS_RHO_NAMES:
                out.append(getattr(self.lowpass, name[3:]))
            elif name.startswith("notch"):
                idx, fld = name[5:].split(".")
                out.append(getattr(self.notches[int(idx) - 1], fld))
            else:
                out.append(getattr(self, name))
        return np.array(out, dtype=float)

    def with_feedback_vector(self, names: Sequence[str], rho: Sequence[float] | FloatArray) -> ControllerParams:
        """These parameters with the feedback rho named by ``names`` set to ``rho`` (validated as a whole).

        Raises
        ------
        InvalidParameterError
            If a name is invalid, ``rho`` has the wrong length, or the result is not a valid controller.
        """
        keys = feedback_names(names, len(self.notches))
        r = [float(x) for x in rho]
        if len(r) != len(keys):
            raise InvalidParameterError("rho", r, f"needs {len(keys)} values {list(keys)}")
        top: dict[str, float] = {}
        lp: dict[str, float] = {}
        notches = [dict[str, float]() for _ in self.notches]
        for name, v in zip(keys, r, strict=True):
            if name in LOWPASS_RHO_NAMES:
                lp[name[3:]] = v
            elif name.startswith("notch"):
                idx, fld = name[5:].split(".")
                notches[int(idx) - 1][fld] = v
            else:
                top[name] = v
        new_notches = tuple(replace(n, **c) for n, c in zip(self.notches, notches, strict=True))
        return replace(self, lowpass=replace(self.lowpass, **lp), notches=new_notches, **top)  # type: ignore[arg-type]

    @property
    def rho_feedforward(self) -> FloatArray:
        """``[ff_acc, ff_vel]``, paper 2's rho."""
        return np.array([self.ff_acc, self.ff_vel])

    def with_feedforward(self, rho: Sequence[float] | FloatArray) -> ControllerParams:
        r = list(rho)
        if len(r) != 2:
            raise InvalidParameterError("rho", r, "needs 2 values [ff_acc, ff_vel]")
        return replace(self, ff_acc=float(r[0]), ff_vel=float(r[1]))

    def feedforward_vector(self, names: Sequence[str]) -> FloatArray:
        """The feedforward rho named by ``names`` (see :func:`feedforward_names`), shape (len(names),)."""
        return np.array([getattr(self, n) for n in feedforward_names(names)], dtype=float)

    def with_feedforward_vector(self, names: Sequence[str], rho: Sequence[float] | FloatArray) -> ControllerParams:
        """These parameters with the feedforward rho named by ``names`` set to ``rho`` (validated as a whole).

        Raises
        ------
        InvalidParameterError
            If a name is invalid, ``rho`` has the wrong length, or a value is out of range.
        """
        keys = feedforward_names(names)
        r = [float(x) for x in rho]
        if len(r) != len(keys):
            raise InvalidParameterError("rho", r, f"needs {len(keys)} values {list(keys)}")
        return replace(self, **dict(zip(keys, r, strict=True)))  # type: ignore[arg-type]

    def with_ripple_theta(self, theta: Sequence[float] | FloatArray) -> ControllerParams:
        if self.ripple is None:
            raise InvalidParameterError("ripple", None, "no ripple compensation is configured")
        return replace(self, ripple=self.ripple.with_theta(theta))


DISCRETISATION = "tustin (PID x LP, no prewarp); notches tustin prewarped at fz"
_SQUARED_NOTE = "; eq. (30) notch gain (wp/wz)^2"


def discretisation_text(notch_gain: str) -> str:
    """How :func:`realise` discretises, as :attr:`ControllerRealisation.discretisation` says it (naming the eq. (30)
    reading when it is not the printed one, so a realisation message says which one its sections use)."""
    return DISCRETISATION + ("" if notch_gain == "literal" else _SQUARED_NOTE)


def notch_gain_of(discretisation: str) -> str:
    """The eq. (30) reading a realisation's :func:`discretisation_text` names (``"literal"`` if none)."""
    return "squared" if discretisation.endswith(_SQUARED_NOTE) else "literal"


@dataclass(frozen=True)
class ControllerRealisation:
    """The discrete controller the loop runs.

    Attributes
    ----------
    sos : ndarray, shape (n_sections, 6)
        ``C_fb(z)`` as second-order sections, error (m) to force (N).
    params : ControllerParams
        What it was realised from (feedforward gains and ripple compensation are applied by the simulator).
    """

    sos: FloatArray
    params: ControllerParams
    discretisation: str = DISCRETISATION

    @property
    def ts_s(self) -> float:
        return self.params.ts_s

    def response(self, f_hz: FloatArray) -> ComplexArray:
        """``C_fb(exp(j w ts))`` in N/m at ``f_hz``."""
        return sos_response(self.sos, f_hz, self.ts_s)


def _pid_lp_continuous(kp: float, fd_hz: float, fi_hz: float, lowpass: LowPass) -> tuple[FloatArray, FloatArray]:
    """Numerator and denominator (descending s) of ``C_PID C_LP`` without the integrator's ``1/s``."""
    wd, wi = TWO_PI * fd_hz, TWO_PI * fi_hz
    wl, zl = TWO_PI * lowpass.f_hz, lowpass.zeta
    num = kp * wl**2 / wd * np.array([1.0, wd, wd * wi])
    den = np.array([1.0, 2.0 * zl * wl, wl**2])
    return num, den


def realise(p: ControllerParams) -> ControllerRealisation:
    """Discretise the feedback controller into second-order sections (see the module docstring)."""
    sos = _sections(p.kp, p.fd_hz, p.fi_hz, p.lowpass, p.notches, p.ts_s, p.notch_gain).copy()
    return ControllerRealisation(sos, p, discretisation=discretisation_text(p.notch_gain))


def _notch_gain_power(notch_gain: str) -> float:
    """The power of ``wp/wz`` in eq. (30)'s gain: 1 as printed, 2 for the unit-DC-gain reading."""
    return 1.0 if notch_gain == "literal" else 2.0


@functools.lru_cache(maxsize=1024)
def _sections(
    kp: float,
    fd_hz: float,
    fi_hz: float,
    lowpass: LowPass,
    notches: tuple[Notch, ...],
    ts_s: float,
    notch_gain: str = "literal",
) -> FloatArray:
    """The sections of :func:`realise`, read-only, cached by the values that define them: validating a set
    realises it, and a campaign, the controller node and the safety gate realise the same sets again."""
    k = tustin_k(ts_s)
    num, den = _pid_lp_continuous(kp, fd_hz, fi_hz, lowpass)
    rows = [biquad_from_z(*tustin(num, den, k))]
    rows.append(biquad_from_z(np.array([ts_s / 2.0, ts_s / 2.0]), np.array([1.0, -1.0])))  # 1/s
    power = _notch_gain_power(notch_gain)
    for n in notches:
        wz, wp = TWO_PI * n.fz_hz, TWO_PI * n.fp_hz
        nn = (wp / wz) ** power * np.array([1.0, 2.0 * n.zeta_z * wz, wz**2])
        nd = np.array([1.0, 2.0 * n.zeta_p * wp, wp**2])
        rows.append(biquad_from_z(*tustin(nn, nd, tustin_k(ts_s, n.fz_hz))))
    sos = np.array(rows)
    sos.setflags(write=False)
    return sos


def _tustin_quadratic(k: float, w: float, zeta: float) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Tustin's image of ``s^2 + 2 zeta w s + w^2`` times ``(1 + z^-1)^2`` and its partial derivatives.

    Returns ``q, dq/dk, dq/dw, dq/dzeta``, each shape (3,), ascending powers of ``z^-1``: the unnormalised
    numerator or denominator of a section (:func:`~ift_ros.core.model.lti.tustin` divides both by the same ``a0``,
    which cancels in ``(1/C) dC/drho``).
    """
    q = np.array([k * k + 2.0 * zeta * w * k + w * w, 2.0 * (w * w - k * k), k * k - 2.0 * zeta * w * k + w * w])
    dk = np.array([2.0 * k + 2.0 * zeta * w, -4.0 * k, 2.0 * k - 2.0 * zeta * w])
    dw = np.array([2.0 * zeta * k + 2.0 * w, 4.0 * w, 2.0 * w - 2.0 * zeta * k])
    dz = np.array([2.0 * w * k, 0.0, -2.0 * w * k])
    return q, dk, dw, dz


def _ratio(num: FloatArray, den: FloatArray) -> FloatArray:
    """One sos row ``num/den`` (both ascending ``z^-1``, shape (3,))."""
    return np.asarray(np.concatenate([num, den]) / den[0], dtype=float)


def _notch_filters(n: Notch, ts_s: float, power: float) -> dict[str, FloatArray]:
    """``(1/N) dN/drho`` of one prewarped notch section for each of its fields, each shape (n_terms, 6).

    The section is ``g Q(K, wz, zeta_z) / Q(K, wp, zeta_p)`` with ``g = (wp/wz)^power`` and ``K = wz/tan(wz Ts/2)``
    (the prewarp), so ``fz_hz`` enters through ``g``, the numerator's ``wz`` and ``K`` of both polynomials.
    """
    wz, wp = TWO_PI * n.fz_hz, TWO_PI * n.fp_hz
    x = 0.5 * wz * ts_s
    k = tustin_k(ts_s, n.fz_hz)
    dk_dwz = 1.0 / math.tan(x) - 0.5 * wz * ts_s / math.sin(x) ** 2
    qz, qz_k, qz_w, qz_zeta = _tustin_quadratic(k, wz, n.zeta_z)
    qp, qp_k, qp_w, qp_zeta = _tustin_quadratic(k, wp, n.zeta_p)
    c = TWO_PI  # per Hz
    return {
        "fz_hz": np.array([_ratio(c * (-power / wz * qz + qz_k * dk_dwz + qz_w), qz), _ratio(-c * qp_k * dk_dwz, qp)]),
        "fp_hz": np.array([_ratio(c * (power / wp * qp - qp_w), qp)]),
        "zeta_z": np.array([_ratio(qz_zeta, qz)]),
        "zeta_p": np.array([_ratio(-qp_zeta, qp)]),
    }


def feedback_gradient_filters(p: ControllerParams, names: Sequence[str] = FEEDBACK_RHO_NAMES) -> list[FloatArray]:
    """The IFT filters ``C_m = (1/C_fb) dC_fb/drho_m`` (eq. 22) for the feedback rho named by ``names``.

    Exact for the discretisation :func:`realise` runs: ``kp``, ``fd_hz``, ``fi_hz`` and the low-pass are the
    plain-Tustin images of the continuous log-derivatives (``K`` fixed); a notch's fields differentiate its
    prewarped section's coefficients (:func:`_notch_filters`).

    Returns
    -------
    list of ndarray, each shape (n_terms, 6)
        Per parameter, biquads whose outputs are *summed* (a parallel bank, not a cascade): one term, or two for
        a notch's ``fz_hz`` (``b'/b - a'/a``). Units 1/(unit of rho_m). All are stable for a valid controller
        (the poles are the controller's PID zeros, low-pass poles, notch zeros or notch poles).
    """
    keys = feedback_names(names, len(p.notches))
    k = tustin_k(p.ts_s)
    wd, wi = TWO_PI * p.fd_hz, TWO_PI * p.fi_hz
    pid_den = np.array([1.0, wd, wd * wi])
    wl = TWO_PI * p.lowpass.f_hz
    ql, _, ql_w, ql_zeta = _tustin_quadratic(k, wl, p.lowpass.zeta)
    fixed = {
        "kp": lambda: biquad_from_z(np.array([1.0 / p.kp]), np.array([1.0])),
        "fd_hz": lambda: biquad_from_z(*tustin(np.array([-TWO_PI / wd, 0.0, 0.0]), pid_den, k)),
        "fi_hz": lambda: biquad_from_z(*tustin(np.array([TWO_PI * wd]), pid_den, k)),
        "lp_f_hz": lambda: _ratio(TWO_PI * (2.0 / wl * ql - ql_w), ql),  # wl^2 / Q(K, wl, zeta)
        "lp_zeta": lambda: _ratio(-ql_zeta, ql),
    }
    power = _notch_gain_power(p.notch_gain)
    notch_filters: dict[int, dict[str, FloatArray]] = {}
    out = []
    for name in keys:
        if name in fixed:
            out.append(np.atleast_2d(fixed[name]()))
            continue
        idx, fld = name[5:].split(".")
        i = int(idx) - 1
        if i not in notch_filters:
            notch_filters[i] = _notch_filters(p.notches[i], p.ts_s, power)
        out.append(notch_filters[i][fld])
    return out


def filter_bank(terms: FloatArray, x: FloatArray) -> FloatArray:
    """Filter ``x`` (shape (N,)) through a parallel bank of biquads (shape (n_terms, 6)): the sum of outputs."""
    import scipy.signal as sig

    return np.asarray(sum(sig.sosfilt(row[None, :], x) for row in terms))

"""Modal stage plants, as stage engineers describe a stage: a rigid body plus flexible modes.

Force (N) to position (m)::

    P(s) = e^{-s tau} / m * [ 1 / (s^2 + (c/m) s)  +  sum_k  sigma_k g_k / (s^2 + 2 zeta_k w_k s + w_k^2) ]

with ``m`` the moving mass (kg), ``c`` an optional viscous damping (N s/m), and each mode ``k`` a natural
frequency ``w_k = 2 pi f_k``, a damping ``zeta_k`` and a dimensionless modal gain ``g_k`` relative to the rigid
body (at high frequency the mode adds ``g_k / (m s^2)``). ``sigma_k = +1`` for a collocated mode (sensor and
actuator on the same body: an anti-resonance precedes the resonance and the phase stays within [-180, 0] deg
apart from the rigid body) and ``-1`` for a non-collocated one (the resonance comes first and the phase drops by
another 180 deg: a loop crossing there would see its phase flipped).

The realisation is modal (block diagonal in continuous time, well conditioned for any frequency spread), and is
zero-order-hold discretised like :func:`~ift_ros.core.model.plants.from_continuous_tf`; the delay ``tau`` is a whole
number of samples appended as a shift register on the input, so the discrete plant stays strictly proper.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ift_ros.core.declare import check_declared, from_mapping, group, setting
from ift_ros.core.model.lti import FloatArray, StateSpace, zoh
from ift_ros.core.model.plants import TS_DEFAULT_S, DiscretePlant
from ift_ros.errors import InvalidParameterError, ScenarioError

MAX_MODES = 8
MAX_DELAY_SAMPLES = 50


@dataclass(frozen=True)
class Mode:
    """One flexible mode.

    Attributes
    ----------
    f_hz : float
        Natural frequency in Hz (below Nyquist).
    damping : float
        Dimensionless damping ratio in (0, 1).
    gain : float
        Modal gain relative to the rigid body, > 0 (dimensionless).
    collocated : bool
        ``True``: the mode adds with the rigid body's sign; ``False``: with the opposite sign (phase flip).
    """

    f_hz: float = setting(
        description="natural frequency of the mode (below 0.9 Nyquist)", unit="Hz", lo=0.0, lo_open=True
    )
    damping: float = setting(description="damping ratio of the mode", lo=0.0, hi=1.0, lo_open=True, hi_open=True)
    gain: float = setting(description="modal gain relative to the rigid body", lo=0.0, hi=100.0, lo_open=True)
    collocated: bool = setting(True, description="the mode adds with the rigid body's sign (false: a phase flip)")


@dataclass(frozen=True)
class ModalStage:
    """A rigid body plus modes; :meth:`plant` discretises it.

    Attributes
    ----------
    mass_kg : float
        Moving mass ``m`` in kg.
    modes : tuple of Mode
    viscous_n_s_m : float
        Viscous damping ``c`` in N s/m (``>= 0``).
    delay_s : float
        Input delay in s, a whole number of samples (``>= 0``).
    """

    mass_kg: float = setting(description="moving mass m", unit="kg", lo=0.0, lo_open=True)
    modes: tuple[Mode, ...] = group((), prefix="mode_", many=True, element="mode")
    viscous_n_s_m: float = setting(0.0, description="viscous damping c", unit="N s/m", lo=0.0)
    delay_s: float = setting(0.0, description="input delay, a whole number of samples", unit="s", lo=0.0)

    def validated(self, ts_s: float) -> ModalStage:
        """Check every field against ``ts_s`` (s).

        Raises
        ------
        InvalidParameterError
            Naming the first bad field and its allowed range.
        """
        check_declared(self)
        if len(self.modes) > MAX_MODES:
            raise InvalidParameterError("modes", len(self.modes), f"at most {MAX_MODES} modes")
        nyq = 0.5 / ts_s
        for i, md in enumerate(self.modes):
            check_declared(md, prefix=f"modes[{i}].")
            if not md.f_hz < 0.9 * nyq:
                raise InvalidParameterError(f"modes[{i}].f_hz", md.f_hz, f"must lie in (0, {0.9 * nyq:g}) Hz")
        n = self.delay_samples(ts_s)
        if not 0 <= n <= MAX_DELAY_SAMPLES:
            raise InvalidParameterError("delay_s", self.delay_s, f"must lie in [0, {MAX_DELAY_SAMPLES} samples]")
        return self

    def delay_samples(self, ts_s: float) -> int:
        """The delay in samples.

        Raises
        ------
        InvalidParameterError
            If ``delay_s`` is negative, not finite or not a whole number of samples of ``ts_s``.
        """
        if not (np.isfinite(self.delay_s) and self.delay_s >= 0.0):
            raise InvalidParameterError("delay_s", self.delay_s, "must be a finite number >= 0")
        n = round(self.delay_s / ts_s)
        if abs(n * ts_s - self.delay_s) > 1e-9 * max(ts_s, self.delay_s):
            raise InvalidParameterError("delay_s", self.delay_s, f"must be a whole number of samples of {ts_s:g} s")
        return int(n)

    def continuous_tf(self) -> tuple[FloatArray, FloatArray]:
        """The delay-free continuous transfer function, numerator and denominator in descending powers of s."""
        m, c = self.mass_kg, self.viscous_n_s_m
        num = np.array([1.0 / m])
        den = np.array([1.0, c / m, 0.0])
        for md in self.modes:
            w = 2.0 * np.pi * md.f_hz
            dk = np.array([1.0, 2.0 * md.damping * w, w * w])
            nk = np.array([(1.0 if md.collocated else -1.0) * md.gain / m])
            num = np.polyadd(np.polymul(num, dk), np.polymul(nk, den))
            den = np.polymul(den, dk)
        return num, den

    def plant(self, ts_s: float = TS_DEFAULT_S, name: str = "") -> DiscretePlant:
        """The ZOH-discretised plant at ``ts_s`` (s), strictly proper.

        Raises
        ------
        InvalidParameterError
            If a field is out of range (:meth:`validated`).
        """
        self.validated(ts_s)
        a, b, c = _modal_realisation(self)
        ad, bd = zoh(a, b[:, None], ts_s)
        ad_m: FloatArray = np.asarray(ad, dtype=float)
        bd_v: FloatArray = np.asarray(bd, dtype=float).ravel()
        cd_v: FloatArray = np.asarray(c, dtype=float).ravel()
        nd = self.delay_samples(ts_s)
        if nd:  # u[k] -> shift register of nd states -> the plant's input
            n = ad_m.shape[0]
            a_full = np.zeros((n + nd, n + nd))
            a_full[:n, :n] = ad_m
            a_full[:n, n + nd - 1] = bd_v
            a_full[n + 1 : n + nd, n : n + nd - 1] = np.eye(nd - 1)
            b_full = np.zeros(n + nd)
            b_full[n] = 1.0
            ad_m, bd_v, cd_v = a_full, b_full, np.concatenate([cd_v, np.zeros(nd)])
        desc: dict[str, float | str] = {
            "mass_kg": self.mass_kg,
            "viscous_n_s_m": self.viscous_n_s_m,
            "delay_s": self.delay_s,
        }
        for i, md in enumerate(self.modes):
            desc[f"mode{i + 1}"] = f"{md.f_hz:g} Hz, zeta {md.damping:g}, gain {md.gain:g}" + (
                "" if md.collocated else ", non-collocated"
            )
        label = name or f"modal stage {self.mass_kg:g} kg, {len(self.modes)} mode{'s' if len(self.modes) != 1 else ''}"
        return DiscretePlant(label, StateSpace(ad_m, bd_v, cd_v, 0.0, ts_s), desc)


def _modal_realisation(st: ModalStage) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Continuous block-diagonal ``(A, B, C)``: the rigid body ``[x, v]`` then ``[q_k, dq_k]`` per mode."""
    n = 2 + 2 * len(st.modes)
    a = np.zeros((n, n))
    b = np.zeros(n)
    c = np.zeros(n)
    a[0, 1] = 1.0
    a[1, 1] = -st.viscous_n_s_m / st.mass_kg
    b[1] = 1.0 / st.mass_kg
    c[0] = 1.0
    for k, md in enumerate(st.modes):
        i = 2 + 2 * k
        w = 2.0 * np.pi * md.f_hz
        a[i, i + 1] = 1.0
        a[i + 1, i] = -w * w
        a[i + 1, i + 1] = -2.0 * md.damping * w
        b[i + 1] = md.gain / st.mass_kg
        c[i] = 1.0 if md.collocated else -1.0
    return a, b, c


def parse_modal_stage(d: Mapping[str, Any], path: str = "plant") -> ModalStage:
    """A :class:`ModalStage` from a scenario's ``plant`` mapping (``type: modal``), read by its declarations::

        plant:
          type: modal
          mass_kg: 18.0
          viscous_n_s_m: 0.0        # optional
          delay_s: 0.0              # optional, whole samples
          modes:
            - {f_hz: 620.0, damping: 0.02, gain: 0.3}                      # collocated
            - {f_hz: 1350.0, damping: 0.015, gain: 0.2, collocated: false}

    Raises
    ------
    ScenarioError
        Naming the key path of an unknown key, a value of the wrong type or out of its declared range.
    """
    if not isinstance(d, Mapping):
        raise ScenarioError(f"{path}: expected a mapping, got {type(d).__name__}")
    fields = {k: v for k, v in d.items() if k not in ("type", "name")}
    return from_mapping(ModalStage, fields, path)  # type: ignore[no-any-return]


def modal_plant_from_scenario(d: Mapping[str, Any], ts_s: float) -> DiscretePlant:
    """The discrete plant of a scenario's ``plant: {type: modal, ...}`` section (:func:`parse_modal_stage`).

    Raises
    ------
    ScenarioError
        On a malformed section; :class:`~ift_ros.errors.InvalidParameterError` on an out-of-range value.
    """
    name = d.get("name", "") if isinstance(d, Mapping) else ""
    return parse_modal_stage(d).plant(ts_s, name=str(name))

"""Disturbances of the emulated stage: stochastic output disturbance, sensor noise, linear-motor force ripple
and cable force.

Stochastic signals are reproducible: experiment ``i`` of a testbed seeded with ``seed`` always draws from
``numpy.random.default_rng([seed, i])``, and different experiments get independent realisations (IFT's
experiments I, II and III need exactly that).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ift_ros.core.model.lti import FloatArray
from ift_ros.errors import InvalidParameterError

NOISE_KINDS = ("white", "bandpass", "lowpass", "highpass")


@dataclass(frozen=True)
class NoiseComponent:
    """One coloured-noise component of the output disturbance ``v``.

    Attributes
    ----------
    kind : {"white", "bandpass", "lowpass", "highpass"}
    rms_m : float
        Expected RMS in m.
    f_lo_hz, f_hi_hz : float
        Band edges in Hz (``bandpass`` uses both, ``lowpass`` uses ``f_hi_hz``, ``highpass`` uses ``f_lo_hz``).
    order : int
        Butterworth order of the shaping filter.
    """

    kind: str = "white"
    rms_m: float = 0.0
    f_lo_hz: float = 0.0
    f_hi_hz: float = 0.0
    order: int = 4

    def validated(self, ts_s: float, prefix: str) -> NoiseComponent:
        nyq = 0.5 / ts_s
        if self.kind not in NOISE_KINDS:
            raise InvalidParameterError(f"{prefix}.kind", self.kind, f"must be one of {NOISE_KINDS}")
        if not math.isfinite(self.rms_m) or self.rms_m < 0.0:
            raise InvalidParameterError(f"{prefix}.rms_m", self.rms_m, "must be finite and >= 0")
        if not 1 <= int(self.order) <= 8:
            raise InvalidParameterError(f"{prefix}.order", self.order, "must be an integer in [1, 8]")
        need_lo = self.kind in ("bandpass", "highpass")
        need_hi = self.kind in ("bandpass", "lowpass")
        if need_lo and not 0.0 < self.f_lo_hz < nyq:
            raise InvalidParameterError(f"{prefix}.f_lo_hz", self.f_lo_hz, f"must lie in (0, {nyq:g}) Hz")
        if need_hi and not 0.0 < self.f_hi_hz < nyq:
            raise InvalidParameterError(f"{prefix}.f_hi_hz", self.f_hi_hz, f"must lie in (0, {nyq:g}) Hz")
        if self.kind == "bandpass" and not self.f_lo_hz < self.f_hi_hz:
            raise InvalidParameterError(f"{prefix}.f_hi_hz", self.f_hi_hz, f"must exceed f_lo_hz={self.f_lo_hz:g}")
        return self


@lru_cache(maxsize=64)
def _shaping(kind: str, f_lo_hz: float, f_hi_hz: float, order: int, ts_s: float) -> tuple[FloatArray, float]:
    """Butterworth shaping filter (sos) and its white-noise RMS gain."""
    import scipy.signal as sig

    fs = 1.0 / ts_s
    if kind == "bandpass":
        sos = sig.butter(order, [f_lo_hz, f_hi_hz], btype="bandpass", fs=fs, output="sos")
    elif kind == "lowpass":
        sos = sig.butter(order, f_hi_hz, btype="lowpass", fs=fs, output="sos")
    else:
        sos = sig.butter(order, f_lo_hz, btype="highpass", fs=fs, output="sos")
    imp = np.zeros(int(20.0 * fs))
    imp[0] = 1.0
    gain = float(np.sqrt(np.sum(sig.sosfilt(sos, imp) ** 2)))
    return np.asarray(sos), gain


@dataclass(frozen=True)
class DisturbanceModel:
    """The stochastic part of the testbed: output disturbance ``v`` and sensor noise.

    Attributes
    ----------
    output : tuple of NoiseComponent
        Components summed into ``v`` (m), added to the position the sensor sees.
    sensor_noise_rms_m : float
        White measurement noise in m RMS.
    seed : int
        Base seed; experiment ``i`` uses ``default_rng([seed, i])``.
    """

    output: tuple[NoiseComponent, ...] = ()
    sensor_noise_rms_m: float = 0.0
    seed: int = 0

    def validated(self, ts_s: float) -> DisturbanceModel:
        for i, c in enumerate(self.output):
            c.validated(ts_s, f"disturbance.output[{i}]")
        if not math.isfinite(self.sensor_noise_rms_m) or self.sensor_noise_rms_m < 0.0:
            raise InvalidParameterError("sensor_noise_rms_m", self.sensor_noise_rms_m, "must be finite and >= 0")
        if int(self.seed) != self.seed or self.seed < 0:
            raise InvalidParameterError("seed", self.seed, "must be an integer >= 0")
        return self

    def realise(self, n: int, experiment_id: int, ts_s: float) -> tuple[FloatArray, FloatArray]:
        """Draw ``(v_m, noise_m)``, each shape (n,), for experiment ``experiment_id``."""
        import scipy.signal as sig

        rng = np.random.default_rng([int(self.seed), int(experiment_id)])
        v = np.zeros(n)
        warm = int(0.2 / ts_s)  # let the shaping filters reach steady state
        for c in self.output:
            if c.rms_m == 0.0:
                continue
            w = rng.standard_normal(n + warm)
            if c.kind == "white":
                v += c.rms_m * w[warm:]
            else:
                sos, gain = _shaping(c.kind, float(c.f_lo_hz), float(c.f_hi_hz), int(c.order), ts_s)
                v += (c.rms_m / gain) * sig.sosfilt(sos, w)[warm:]
        noise = self.sensor_noise_rms_m * rng.standard_normal(n) if self.sensor_noise_rms_m > 0 else np.zeros(n)
        return v, noise

    @property
    def is_zero(self) -> bool:
        return self.sensor_noise_rms_m == 0.0 and all(c.rms_m == 0.0 for c in self.output)


@dataclass(frozen=True)
class ForceRipple:
    """Paper 2's linear-motor force ripple, acting on the plant input::

        F_ripple(y) = u(y) [sum_k a_k sin(k w0 y) + sum_k b_k cos(k w0 y)]

    with ``u`` the commanded force (N) and ``y`` the mover position (m).
    """

    w0_rad_per_m: float = 1.0
    a: tuple[float, ...] = ()
    b: tuple[float, ...] = ()

    def validated(self) -> ForceRipple:
        if not math.isfinite(self.w0_rad_per_m) or self.w0_rad_per_m <= 0.0:
            raise InvalidParameterError("ripple.w0_rad_per_m", self.w0_rad_per_m, "must be finite and > 0")
        if len(self.a) != len(self.b):
            raise InvalidParameterError("ripple.b", list(self.b), f"needs {len(self.a)} values, like ripple.a")
        for i, (ak, bk) in enumerate(zip(self.a, self.b, strict=True)):
            if not (math.isfinite(ak) and math.isfinite(bk)) or abs(ak) + abs(bk) >= 1.0:
                raise InvalidParameterError(f"ripple.a/b[{i}]", (ak, bk), "must be finite with |a|+|b| < 1")
        return self

    def factor(self, y_m: FloatArray) -> FloatArray:
        """``sum_k a_k sin(k w0 y) + b_k cos(k w0 y)``, dimensionless, shape like ``y_m``."""
        y = np.asarray(y_m, dtype=float)
        out = np.zeros_like(y)
        for k, (ak, bk) in enumerate(zip(self.a, self.b, strict=True), start=1):
            out += ak * np.sin(k * self.w0_rad_per_m * y) + bk * np.cos(k * self.w0_rad_per_m * y)
        return out


@dataclass(frozen=True)
class CableForce:
    """Cable-slab force on the mover: ``F = offset_n + slope_n_per_m * y`` (N)."""

    offset_n: float = 0.0
    slope_n_per_m: float = 0.0

    def validated(self) -> CableForce:
        for name, v in (("cable.offset_n", self.offset_n), ("cable.slope_n_per_m", self.slope_n_per_m)):
            if not math.isfinite(v):
                raise InvalidParameterError(name, v, "must be finite")
        return self

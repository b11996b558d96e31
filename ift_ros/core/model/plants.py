"""Stage plants, discrete at the testbed's sample time (10 kHz by default).

A plant maps force in N to position in m. Every plant here is strictly proper in discrete time (no direct
feedthrough), which is what lets the closed loop be simulated sample by sample without an algebraic loop.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ift_ros.core.model.lti import ComplexArray, FloatArray, StateSpace, ss_from_z, zoh_from_s
from ift_ros.errors import InvalidParameterError

TS_DEFAULT_S = 1e-4
"""The testbed's sample time in s (10 kHz)."""


def _positive(name: str, value: float) -> float:
    if not np.isfinite(value) or value <= 0.0:
        raise InvalidParameterError(name, value, "must be a finite number > 0")
    return float(value)


@dataclass(frozen=True)
class DiscretePlant:
    """A SISO plant, force (N) to position (m), as a discrete state-space model.

    Attributes
    ----------
    name : str
        What the plant is, for logs and reports.
    ss : StateSpace
        The realisation the simulator runs; ``ss.d`` is 0.
    """

    name: str
    ss: StateSpace
    description: dict[str, float | str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.ss.d != 0.0:
            raise InvalidParameterError("plant.d", self.ss.d, "the discrete plant must be strictly proper")

    @property
    def ts_s(self) -> float:
        return self.ss.ts_s

    def response(self, f_hz: FloatArray) -> ComplexArray:
        """True frequency response P(exp(j w ts)) in m/N at ``f_hz``, shape (len(f_hz),)."""
        return self.ss.response(f_hz)


def wafer_stage_eq27(
    *,
    beta: float = 4.42e9,
    omega_n_rad_s: float = 6.6e3,
    damping: float = 0.0,
    ts_s: float = TS_DEFAULT_S,
) -> DiscretePlant:
    """Paper 1's 4th-order wafer-stage model, eq. (27)::

        P(z) = (0.5 z^-2 + 0.5 z^-3) / (beta (1 - 2 cos(wn T) z^-1 + z^-2) (1 - 2 z^-1 + z^-2))

    Parameters
    ----------
    beta : float
        Gain constant in kg s^-2 (paper: 4.42e9).
    omega_n_rad_s : float
        Resonance frequency in rad/s (paper: 6.6e3).
    damping : float
        Dimensionless damping of the resonance. 0 gives eq. (27) exactly (the paper neglects the fitted 0.009);
        ``> 0`` replaces the resonant factor by ``1 - 2 exp(-zeta wn T) cos(wd T) z^-1 + exp(-2 zeta wn T) z^-2``,
        with ``wd = wn sqrt(1 - zeta^2)``, normalised to the same DC gain.
    ts_s : float
        Sample time in s.
    """
    beta = _positive("beta", beta)
    wn = _positive("omega_n_rad_s", omega_n_rad_s)
    ts_s = _positive("ts_s", ts_s)
    if not np.isfinite(damping) or not 0.0 <= damping < 1.0:
        raise InvalidParameterError("damping", damping, "must lie in [0, 1)")
    if wn * ts_s >= np.pi:
        raise InvalidParameterError("omega_n_rad_s", omega_n_rad_s, f"must be below Nyquist, pi/ts = {np.pi / ts_s:g}")
    if damping == 0.0:
        res = np.array([1.0, -2.0 * np.cos(wn * ts_s), 1.0])
        dc_fix = 1.0
    else:
        rad = np.exp(-damping * wn * ts_s)
        wd = wn * np.sqrt(1.0 - damping**2)
        res = np.array([1.0, -2.0 * rad * np.cos(wd * ts_s), rad**2])
        dc_fix = res.sum() / (2.0 - 2.0 * np.cos(wn * ts_s))
    rigid = np.array([1.0, -2.0, 1.0])
    den = beta * np.convolve(res, rigid)
    num = np.array([0.0, 0.0, 0.5, 0.5]) * dc_fix
    return DiscretePlant(
        "wafer stage, paper 1 eq. (27)",
        ss_from_z(num, den, ts_s),
        {"beta": beta, "omega_n_rad_s": wn, "damping": float(damping)},
    )


def mass_damper(*, k: float, m: float, b: float, ts_s: float = TS_DEFAULT_S) -> DiscretePlant:
    """Paper 2's stage ``P(s) = k / (m s^2 + b s)``, zero-order-hold discretised.

    Parameters
    ----------
    k : float
        Input gain (N per input unit).
    m : float
        Mass in kg.
    b : float
        Viscous damping in N s/m (``>= 0``).
    """
    k = _positive("k", k)
    m = _positive("m", m)
    if not np.isfinite(b) or b < 0.0:
        raise InvalidParameterError("b", b, "must be a finite number >= 0")
    ss = zoh_from_s(np.array([k]), np.array([m, b, 0.0]), _positive("ts_s", ts_s))
    return DiscretePlant(f"mass-damper {k:g}/({m:g} s^2 + {b:g} s)", ss, {"k": k, "m": m, "b": float(b)})


def from_continuous_tf(
    num_s: list[float], den_s: list[float], *, ts_s: float = TS_DEFAULT_S, name: str = "custom plant"
) -> DiscretePlant:
    """Any strictly proper continuous transfer function (descending powers of s), ZOH-discretised."""
    num = np.atleast_1d(np.asarray(num_s, dtype=float))
    den = np.atleast_1d(np.asarray(den_s, dtype=float))
    if num.size == 0 or den.size == 0 or not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise InvalidParameterError("num_s/den_s", (num_s, den_s), "must be non-empty lists of finite numbers")
    den = np.trim_zeros(den, "f")
    num = np.trim_zeros(num, "f")
    if den.size == 0 or num.size == 0:
        raise InvalidParameterError("num_s/den_s", (num_s, den_s), "must not be all zeros")
    if len(num) >= len(den):
        raise InvalidParameterError("num_s", num_s, "the plant must be strictly proper (deg num < deg den)")
    return DiscretePlant(name, zoh_from_s(num, den, _positive("ts_s", ts_s)), {"tf": f"{num.tolist()}/{den.tolist()}"})

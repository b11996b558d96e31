"""The feedback controller's frequency response and its parameter gradient in closed form, on a fixed grid.

:func:`~ift_ros.core.model.controllers.realise` discretises every factor of ``C_fb = C_PID C_LP prod N_i`` by
Tustin's substitution ``s = K (1 - z^-1)/(1 + z^-1)``. On the unit circle ``z = exp(j w Ts)`` that substitution is
``s = j K tan(w Ts / 2)``, so each section's discrete response is its continuous factor evaluated there, exactly:

* ``C_PID C_LP`` (without the integrator) and the integrator ``(Ts/2)(1 + z^-1)/(1 - z^-1)`` use ``K = 2/Ts``:
  together ``kp (wl^2/wd) (s^2 + wd s + wd wi) / (s (s^2 + 2 zl wl s + wl^2))``;
* notch ``i`` uses ``K_i = wz / tan(wz Ts / 2)`` (prewarped at its ``fz_hz``):
  ``g (s^2 + 2 zz wz s + wz^2) / (s^2 + 2 zp wp s + wp^2)`` with ``g = (wp/wz)^power`` (eq. 30).

The gradient is ``dC/drho_m = C d ln C / drho_m``, each factor's log-derivative in closed form (a notch's
``fz_hz`` also moves its ``K_i``). :class:`FeedbackResponse` evaluates both for a vector (or a batch of vectors)
of named parameters without building a :class:`~ift_ros.core.model.controllers.ControllerParams` per evaluation;
what it computes is the response of the realisation, to rounding. It does not validate a vector beyond its
declared ranges (:meth:`FeedbackResponse.admissible`): a design validates the vector it accepts
(:meth:`FeedbackResponse.params`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from ift_ros.core.declare import Setting, declaration
from ift_ros.core.model.controllers import (
    ControllerParams,
    LowPass,
    Notch,
    feedback_names,
)
from ift_ros.core.model.lti import BoolArray, ComplexArray, FloatArray
from ift_ros.errors import InvalidParameterError

TWO_PI = 2.0 * math.pi
DB_PER_NEPER = 20.0 / math.log(10.0)
_TOP = ("kp", "fd_hz", "fi_hz", "lp_f_hz", "lp_zeta")
_NOTCH = ("fz_hz", "fp_hz", "zeta_z", "zeta_p")


def _all_names(n_notches: int) -> tuple[str, ...]:
    return (*_TOP, *(f"notch{i + 1}.{k}" for i in range(n_notches) for k in _NOTCH))


def _declared(name: str) -> Setting:
    if name.startswith("lp_"):
        return declaration(LowPass, name[3:])
    if name.startswith("notch"):
        return declaration(Notch, name.split(".")[1])
    return declaration(ControllerParams, name)


class FeedbackResponse:
    """``C_fb(exp(j 2 pi f Ts))`` and ``dC_fb/drho`` on the grid ``f_hz`` for the feedback rho named by ``names``,
    every other parameter (and the sample time, the notch-gain reading, the number of notches) taken from ``base``.

    Parameters
    ----------
    base : ControllerParams
        The controller whose unnamed parameters are kept.
    names : sequence of str
        The varied parameters (:func:`~ift_ros.core.model.controllers.feedback_names`; empty: ``kp, fd_hz, fi_hz``).
    f_hz : array_like, shape (M,)
        The grid, Hz, each point in ``(0, Nyquist)``.

    Raises
    ------
    InvalidParameterError
        ``feedback_parameters`` for a bad name; ``f_hz`` for a grid that is empty, not one-dimensional, not finite
        or not inside ``(0, Nyquist)``.
    """

    def __init__(self, base: ControllerParams, names: Sequence[str], f_hz: ArrayLike) -> None:
        self.base = base
        self.names = feedback_names(names, len(base.notches))
        f = np.asarray(f_hz, dtype=float)
        ts = base.ts_s
        nyq = 0.5 / ts
        if f.ndim != 1 or f.size == 0 or not np.all(np.isfinite(f)) or f.min() <= 0.0 or f.max() >= nyq:
            shown = f.tolist() if f.size <= 8 else f"{f.size} points in [{np.min(f):g}, {np.max(f):g}]"
            raise InvalidParameterError("f_hz", shown, f"must be a non-empty 1-D grid inside (0, {nyq:g}) Hz")
        self.f_hz = f
        self._tan = np.tan(np.pi * f * ts)  # s = j K tan(w Ts / 2) on the unit circle
        self._s = 1j * (2.0 / ts) * self._tan
        self._s2 = self._s * self._s
        self._n_notches = len(base.notches)
        self._power = 1.0 if base.notch_gain == "literal" else 2.0
        full = _all_names(self._n_notches)
        self._full0 = base.feedback_vector(full)
        self._index = np.array([full.index(n) for n in self.names], dtype=int)
        decl = [_declared(n) for n in self.names]
        inf = math.inf
        self._lo = np.array([-inf if d.lo is None else float(d.lo) for d in decl])
        self._hi = np.array([inf if (h := d.upper(nyq)) is None else h for d in decl])
        self._lo_open = np.array([d.lo_open for d in decl])
        self._hi_open = np.array([d.hi_open for d in decl])

    @property
    def rho0(self) -> FloatArray:
        """The named parameters' values in ``base``, shape (m,)."""
        return np.asarray(self._full0[self._index].copy())

    def _checked(self, rho: ArrayLike) -> FloatArray:
        r = np.asarray(rho, dtype=float)
        if r.ndim == 0 or r.shape[-1] != len(self.names):
            raise InvalidParameterError(
                "rho", np.shape(rho), f"needs shape (..., {len(self.names)}) {list(self.names)}"
            )
        if not np.all(np.isfinite(r)):
            raise InvalidParameterError("rho", r.tolist(), "must be finite")
        return r

    def admissible(self, rho: ArrayLike) -> BoolArray:
        """Whether each vector lies in its parameters' declared ranges (``kp > 0``, frequencies in
        ``(0, Nyquist)``, dampings in ``(0, 10)``); shape ``rho.shape[:-1]`` (0-d for one vector).

        The realisation's own checks (strictly stable sections) are :meth:`params`'s.
        """
        r = self._checked(rho)
        above = np.where(self._lo_open, r > self._lo, r >= self._lo)
        below = np.where(self._hi_open, r < self._hi, r <= self._hi)
        return np.asarray(np.all(above & below, axis=-1))

    def params(self, rho: ArrayLike) -> ControllerParams:
        """``base`` with the named parameters set to ``rho`` (shape (m,)), validated.

        Raises
        ------
        InvalidParameterError
            If the result is not a valid controller.
        """
        return self.base.with_feedback_vector(self.names, self._checked(rho))

    def response(self, rho: ArrayLike) -> ComplexArray:
        """``C_fb`` in N/m on the grid for ``rho`` of shape (..., m): shape (..., M)."""
        c, _ = self._evaluate(self._checked(rho), gradient=False)
        return c

    def response_and_gradient(self, rho: ArrayLike) -> tuple[ComplexArray, ComplexArray]:
        """``C_fb`` (shape (..., M), N/m) and ``dC_fb/drho`` (shape (..., m, M), N/m per unit of each parameter)."""
        c, dc = self._evaluate(self._checked(rho), gradient=True)
        assert dc is not None
        return c, dc

    def sensitivity_db(self, rho: ArrayLike, plant: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """``|S|_dB = -20 log10 |1 + C P|`` on the grid and its gradient, for the plant response ``plant`` (m/N,
        shape (M,)) there.

        Returns
        -------
        s_db : ndarray, shape (..., M)
            dB.
        ds_db : ndarray, shape (..., m, M)
            dB per unit of each parameter: ``-20/ln(10) Re(P dC/drho / (1 + C P))``.
        """
        p = np.asarray(plant, dtype=complex)
        if p.shape != self.f_hz.shape:
            raise InvalidParameterError("plant", p.shape, f"needs shape {self.f_hz.shape} (the grid's)")
        c, dc = self.response_and_gradient(rho)
        loop = 1.0 + c * p
        s_db = -DB_PER_NEPER * np.log(np.abs(loop))
        dc *= (p / loop)[..., None, :]  # in place: the (m, M) gradient is this call's own
        ds_db = -DB_PER_NEPER * dc.real
        return np.asarray(s_db), np.asarray(ds_db)

    def _evaluate(self, rho: FloatArray, *, gradient: bool) -> tuple[ComplexArray, ComplexArray | None]:
        full = np.broadcast_to(self._full0, (*rho.shape[:-1], len(self._full0))).copy()
        full[..., self._index] = rho
        col = full[..., :, None]  # each parameter as shape (..., 1), broadcast against the grid
        ts = self.base.ts_s
        s, s2 = self._s, self._s2
        kp, zl = col[..., 0, :], col[..., 4, :]
        wd, wi, wl = TWO_PI * col[..., 1, :], TWO_PI * col[..., 2, :], TWO_PI * col[..., 3, :]
        pid = s2 + wd * s + wd * wi
        lp = s2 + (2.0 * zl * wl) * s + wl * wl
        c = kp * (wl * wl / wd) * pid / (s * lp)
        want = set(self.names) if gradient else set()
        dlog: dict[str, ComplexArray] = {}
        if "kp" in want:
            dlog["kp"] = (1.0 / kp) + 0j * s
        if "fd_hz" in want:
            dlog["fd_hz"] = TWO_PI * (-1.0 / wd + (s + wi) / pid)
        if "fi_hz" in want:
            dlog["fi_hz"] = TWO_PI * wd / pid
        if "lp_f_hz" in want:
            dlog["lp_f_hz"] = TWO_PI * (2.0 / wl - (2.0 * zl * s + 2.0 * wl) / lp)
        if "lp_zeta" in want:
            dlog["lp_zeta"] = -2.0 * wl * s / lp
        power = self._power
        for i in range(self._n_notches):
            j = len(_TOP) + 4 * i
            wz, wp = TWO_PI * col[..., j, :], TWO_PI * col[..., j + 1, :]
            zz, zp = col[..., j + 2, :], col[..., j + 3, :]
            x = 0.5 * wz * ts
            k = wz / np.tan(x)  # the prewarp at fz_hz
            sn = (0.5 * ts * k) * s  # this section's own Tustin K
            sn2 = sn * sn
            num = sn2 + (2.0 * zz * wz) * sn + wz * wz
            den = sn2 + (2.0 * zp * wp) * sn + wp * wp
            c = c * ((wp / wz) ** power) * num / den
            key = f"notch{i + 1}."
            if key + "fz_hz" in want:
                dk_dwz = 1.0 / np.tan(x) - x / np.sin(x) ** 2
                dlog_ds = (2.0 * sn + 2.0 * zz * wz) / num - (2.0 * sn + 2.0 * zp * wp) / den
                direct = -power / wz + (2.0 * zz * sn + 2.0 * wz) / num
                dlog[key + "fz_hz"] = TWO_PI * (direct + dlog_ds * sn * (dk_dwz / k))
            if key + "fp_hz" in want:
                dlog[key + "fp_hz"] = TWO_PI * (power / wp - (2.0 * zp * sn + 2.0 * wp) / den)
            if key + "zeta_z" in want:
                dlog[key + "zeta_z"] = 2.0 * wz * sn / num
            if key + "zeta_p" in want:
                dlog[key + "zeta_p"] = -2.0 * wp * sn / den
        c = np.asarray(c, dtype=complex)
        if not gradient:
            return c, None
        dc = np.empty((*c.shape[:-1], len(self.names), c.shape[-1]), dtype=complex)
        for row, n in enumerate(self.names):
            dc[..., row, :] = dlog[n]  # the log-derivative, broadcast over the grid where it is constant
        dc *= c[..., None, :]
        return c, dc

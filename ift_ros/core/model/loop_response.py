"""The feedback controller's frequency response and its parameter gradient in closed form, on a fixed grid.

:func:`~ift_ros.core.model.controllers.realise` discretises every factor of ``C_fb = C_PID C_LP prod N_i`` by
Tustin's substitution ``s = K (1 - z^-1)/(1 + z^-1)``. On the unit circle ``z = exp(j w Ts)`` that substitution is
``s = j K tan(w Ts / 2)``, so each section's discrete response is its continuous factor evaluated there, exactly:

* ``C_PID C_LP`` (without the integrator) and the integrator ``(Ts/2)(1 + z^-1)/(1 - z^-1)`` use ``K = 2/Ts``:
  together ``kp (wl^2/wd) (s^2 + wd s + wd wi) / (s (s^2 + 2 zl wl s + wl^2))``;
* notch ``i`` uses ``K_i = wz / tan(wz Ts / 2)`` (prewarped at its ``fz_hz``):
  ``g (s^2 + 2 zz wz s + wz^2) / (s^2 + 2 zp wp s + wp^2)`` with ``g = (wp/wz)^power`` (eq. 30).

The gradient is ``dC/drho_m = C d ln C / drho_m``, each factor's log-derivative in closed form (a notch's
``fz_hz`` also moves its ``K_i``). :class:`FeedbackResponse` evaluates both for a vector (or a batch of vectors) of
named parameters without building a :class:`~ift_ros.core.model.controllers.ControllerParams` per evaluation; what
it computes is the response of the realisation, to rounding. It does not validate a vector beyond its declared
ranges (:meth:`FeedbackResponse.admissible`): a design validates the vector it accepts
(:meth:`FeedbackResponse.params`).

Each log-derivative is a real combination of ``1`` and of ``s^p / D`` (``p`` 0 or 1) over the factors' polynomials
``D`` (the PID's and the low-pass's, each notch's numerator and denominator). A design that needs only sums of the
gradient over the grid (a weighted objective, a soft minimum of margins per group of points) gets them from a few
sums of ``s^p w / D`` (:meth:`FeedbackResponse.sensitivity`, :meth:`Sensitivity.contract`) without forming the
``(m, M)`` gradient.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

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


def _complex(re: FloatArray, im: FloatArray) -> ComplexArray:
    """``re + j im`` (shape (M,)) without complex arithmetic."""
    out = np.empty((re.size, 2))
    out[:, 0], out[:, 1] = re, im
    return np.asarray(out.view(complex)[:, 0])


def _reciprocal(re: FloatArray, im: FloatArray, abs2: FloatArray | None = None) -> ComplexArray:
    """``1 / (re + j im)`` (shape (M,)) in real arithmetic; ``abs2`` is ``re^2 + im^2`` when the caller has it."""
    d = re * re + im * im if abs2 is None else abs2
    out = np.empty((re.size, 2))
    np.divide(re, d, out=out[:, 0])
    np.divide(im, d, out=out[:, 1])
    np.negative(out[:, 1], out=out[:, 1])
    return np.asarray(out.view(complex)[:, 0])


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
        self._inv_s = 1.0 / self._s
        self._w = (2.0 / ts) * self._tan  # s = j w
        self._w2 = self._w * self._w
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
        ds_db = -DB_PER_NEPER * np.real(dc * (p / loop)[..., None, :])
        return np.asarray(s_db), np.asarray(ds_db)

    def sensitivity(self, rho: ArrayLike, plant: ArrayLike) -> Sensitivity:
        """``|S|_dB`` on the grid at one vector ``rho`` (shape (m,)) for the plant response ``plant`` (m/N, shape
        (M,)), with the sums of its gradient a design needs (:meth:`Sensitivity.contract`)."""
        r = self._checked(rho)
        if r.ndim != 1:
            raise InvalidParameterError("rho", r.shape, f"needs shape ({len(self.names)},): one vector")
        p = np.asarray(plant, dtype=complex)
        if p.shape != self.f_hz.shape:
            raise InvalidParameterError("plant", p.shape, f"needs shape {self.f_hz.shape} (the grid's)")
        full = self._full0.copy()
        full[self._index] = r
        ts, s, w, w2 = self.base.ts_s, self._s, self._w, self._w2
        kp, wd, wi, wl, zl = full[0], TWO_PI * full[1], TWO_PI * full[2], TWO_PI * full[3], full[4]
        n_d = 2 + 2 * self._n_notches
        # s = j w on the unit circle, so each factor's polynomial a s^2 + b s + c is (c - a w^2) + j b w: its real
        # and imaginary parts, its reciprocal and |.|^2 in real arithmetic (numpy's complex division is slower)
        inv = np.empty((n_d, s.size), dtype=complex)  # 1/D of each factor's polynomial D, in the order below
        pid_re, pid_im = wd * wi - w2, wd * w
        inv[0] = _reciprocal(pid_re, pid_im)
        inv[1] = _reciprocal(wl * wl - w2, (2.0 * zl * wl) * w)
        c = (kp * wl * wl / wd) * (_complex(pid_re, pid_im) * self._inv_s * inv[1])
        # d ln C / d rho_m = K[m, 0] + sum_d (K[m, 1 + 2 d] + K[m, 2 + 2 d] s) / D_d
        k = np.zeros((len(_all_names(self._n_notches)), 1 + 2 * n_d))
        k[0, 0] = 1.0 / kp
        k[1, [0, 1, 2]] = TWO_PI * np.array([-1.0 / wd, wi, 1.0])  # fd: -1/wd + (s + wi)/pid
        k[2, 1] = TWO_PI * wd  # fi: wd/pid
        k[3, [0, 3, 4]] = TWO_PI * np.array([2.0 / wl, -2.0 * wl, -2.0 * zl])  # lp_f: 2/wl - (2 zl s + 2 wl)/lp
        k[4, 4] = -2.0 * wl  # lp_zeta: -2 wl s/lp
        power = self._power
        for i in range(self._n_notches):
            j = len(_TOP) + 4 * i
            wz, wp, zz, zp = TWO_PI * full[j], TWO_PI * full[j + 1], full[j + 2], full[j + 3]
            x = 0.5 * wz * ts
            kw = wz / math.tan(x)  # the prewarp at fz_hz
            kap = 0.5 * ts * kw  # sn = kap s, this section's own Tustin K
            num_re, num_im = wz * wz - (kap * kap) * w2, (2.0 * zz * wz * kap) * w
            dn, dd = 2 + 2 * i, 3 + 2 * i
            inv[dn] = _reciprocal(num_re, num_im)
            inv[dd] = _reciprocal(wp * wp - (kap * kap) * w2, (2.0 * zp * wp * kap) * w)
            c = c * (((wp / wz) ** power) * _complex(num_re, num_im) * inv[dd])
            bn, bd = 1 + 2 * dn, 1 + 2 * dd
            r_k = (1.0 / math.tan(x) - x / math.sin(x) ** 2) / kw  # d ln K / d wz
            # fz: -power/wz + (2 zz sn + 2 wz)/num, and through K: r_k sn d ln(num/den)/d sn, which is
            # r_k ((2 zp wp sn + 2 wp^2)/den - (2 zz wz sn + 2 wz^2)/num) (the s^2 terms cancel exactly)
            k[j, [0, bn, bn + 1, bd, bd + 1]] = TWO_PI * np.array(
                [
                    -power / wz,
                    2.0 * wz * (1.0 - r_k * wz),
                    2.0 * zz * kap * (1.0 - r_k * wz),
                    r_k * 2.0 * wp * wp,
                    r_k * 2.0 * zp * wp * kap,
                ]
            )
            k[j + 1, [0, bd, bd + 1]] = TWO_PI * np.array([power / wp, -2.0 * wp, -2.0 * zp * kap])
            k[j + 2, bn + 1] = 2.0 * wz * kap
            k[j + 3, bd + 1] = -2.0 * wp * kap
        cp = c * p
        loop_re, loop_im = 1.0 + cp.real, cp.imag
        abs2 = loop_re * loop_re + loop_im * loop_im
        s_db = (-0.5 * DB_PER_NEPER) * np.log(abs2)
        return Sensitivity(np.asarray(s_db), cp * _reciprocal(loop_re, loop_im, abs2), inv, k[self._index], s)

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
        dc = np.stack([np.broadcast_to(dlog[n], c.shape) for n in self.names], axis=-2) * c[..., None, :]
        return c, np.asarray(dc, dtype=complex)


@dataclass(frozen=True)
class Sensitivity:
    """``|S|_dB`` of one loop on a grid and what contracting its gradient needs (:meth:`FeedbackResponse.sensitivity`).

    ``d|S_k|_dB / drho_m = -20/ln(10) Re(q_k d ln C_k / drho_m)`` with ``q = C P / (1 + C P)``, and
    ``d ln C / drho_m = K[m, 0] + sum_d (K[m, 1 + 2 d] + K[m, 2 + 2 d] s) / D_d`` (the module docstring).

    Attributes
    ----------
    s_db : ndarray, shape (M,)
        dB.
    q : ndarray of complex, shape (M,)
    inv_d : ndarray of complex, shape (n_d, M)
        ``1 / D_d`` of each factor's polynomial.
    k : ndarray, shape (m, 1 + 2 n_d)
        The real coefficients of each named parameter's log-derivative (per unit of the parameter).
    s : ndarray of complex, shape (M,)
        ``s`` on the grid (rad/s, the PID's Tustin ``K``).
    """

    s_db: FloatArray
    q: ComplexArray
    inv_d: ComplexArray
    k: FloatArray
    s: ComplexArray

    def contract(self, weights: FloatArray, starts: np.ndarray | None = None) -> FloatArray:
        """``sum_k w_k d|S_k|_dB / drho``, dB per unit of each parameter: shape (m,), or with ``starts`` (the first
        point of each group of adjacent points, increasing) one row per group, shape (G, m).

        Parameters
        ----------
        weights : ndarray, shape (M,)
            ``w_k``.
        starts : ndarray of int, shape (G,), optional
        """
        wq = np.asarray(weights, dtype=float) * self.q
        u = wq * self.inv_d  # (n_d, M)
        if starts is None:
            sums = np.empty(self.k.shape[1], dtype=complex)
            sums[0] = wq.sum()
            sums[1::2], sums[2::2] = u.sum(axis=1), (u * self.s).sum(axis=1)
        else:
            sums = np.empty((len(starts), self.k.shape[1]), dtype=complex)
            sums[:, 0] = np.add.reduceat(wq, starts)
            sums[:, 1::2] = np.add.reduceat(u, starts, axis=1).T
            sums[:, 2::2] = np.add.reduceat(u * self.s, starts, axis=1).T
        return np.asarray(-DB_PER_NEPER * (sums.real @ self.k.T))

    def rows(self, index: np.ndarray) -> FloatArray:
        """``d|S_k|_dB / drho`` at the points ``index`` (shape (R,)): shape (R, m), dB per unit of each parameter."""
        q = self.q[index]
        u = self.inv_d[:, index] * q  # (n_d, R)
        basis = np.empty((len(q), self.k.shape[1]), dtype=complex)
        basis[:, 0] = q
        basis[:, 1::2] = u.T
        basis[:, 2::2] = (u * self.s[index]).T
        return np.asarray(-DB_PER_NEPER * (basis.real @ self.k.T))

"""Linear time-invariant building blocks: continuous rational functions, their discretisation, and discrete
filters as second-order sections.

Conventions
-----------
* Continuous polynomials are coefficient arrays in *descending* powers of ``s`` (as ``numpy.polyval``).
* Discrete polynomials are coefficient arrays in *ascending* powers of ``z^-1`` (as ``scipy.signal.lfilter``).
* A cascade of second-order sections is an array of shape ``(n_sections, 6)`` with rows
  ``[b0, b1, b2, 1, a1, a2]`` (scipy's ``sos`` layout).

Tustin's map ``s = K (1 - z^-1) / (1 + z^-1)`` is a substitution, so the Tustin image of a product is the product
of the Tustin images when all factors use the same ``K``. The controller relies on this so that the IFT filters
``C_m = (1/C) dC/drho_m`` are exact in discrete time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ift_ros.errors import InvalidParameterError

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
ComplexArray = NDArray[np.complex128]


def tustin_k(ts_s: float, prewarp_hz: float | None = None) -> float:
    """Return Tustin's ``K`` so that ``s = K (1 - z^-1)/(1 + z^-1)``.

    Parameters
    ----------
    ts_s : float
        Sample time in s.
    prewarp_hz : float, optional
        Frequency in Hz at which the discrete response matches the continuous one exactly. ``None`` gives
        plain Tustin, ``K = 2 / ts_s``.
    """
    if prewarp_hz is None:
        return 2.0 / ts_s
    w = 2.0 * np.pi * prewarp_hz
    if not 0.0 < w * ts_s < np.pi:
        raise InvalidParameterError("prewarp_hz", prewarp_hz, f"must lie in (0, {0.5 / ts_s:g}) Hz")
    return float(w / np.tan(w * ts_s / 2.0))


def tustin(num_s: FloatArray, den_s: FloatArray, k: float) -> tuple[FloatArray, FloatArray]:
    """Map a proper continuous rational function to ``z^-1`` polynomials with Tustin's substitution.

    Parameters
    ----------
    num_s, den_s : array_like, shape (n+1,), (m+1,)
        Descending powers of ``s``; ``n <= m`` is not required (an improper function gives a discrete
        function with poles at ``z = -1``).
    k : float
        Tustin's constant from :func:`tustin_k`.

    Returns
    -------
    num_z, den_z : ndarray, shape (N+1,)
        Ascending powers of ``z^-1`` with ``N = max(n, m)``, normalised so ``den_z[0] == 1``.
    """
    num_s = np.atleast_1d(np.asarray(num_s, dtype=float))
    den_s = np.atleast_1d(np.asarray(den_s, dtype=float))
    order = max(len(num_s), len(den_s)) - 1
    # s^i -> k^i (1 - q)^i (1 + q)^(order - i) with q = z^-1, after multiplying through by (1 + q)^order;
    # basis[i] holds that polynomial's ascending coefficients (plain convolutions: this runs per controller).
    minus = [np.ones(1)]
    plus = [np.ones(1)]
    for _ in range(order):
        minus.append(np.convolve(minus[-1], (1.0, -1.0)))
        plus.append(np.convolve(plus[-1], (1.0, 1.0)))
    basis = [k**i * np.convolve(minus[i], plus[order - i]) for i in range(order + 1)]

    def _map(p: FloatArray) -> FloatArray:
        coef = np.zeros(order + 1)
        for i, c in enumerate(p[::-1]):  # c multiplies s^i
            coef += c * basis[i]
        return coef

    nz, dz = _map(num_s), _map(den_s)
    if dz[0] == 0.0:
        raise InvalidParameterError("den_s", den_s.tolist(), "Tustin image has a zero leading coefficient")
    return nz / dz[0], dz / dz[0]


def biquad_from_z(num_z: FloatArray, den_z: FloatArray) -> FloatArray:
    """Pad ``z^-1`` polynomials of order <= 2 into one sos row ``[b0, b1, b2, 1, a1, a2]``."""
    b = np.zeros(3)
    a = np.zeros(3)
    b[: len(num_z)] = num_z
    a[: len(den_z)] = den_z
    if a[0] != 1.0:
        b, a = b / a[0], a / a[0]
    return np.concatenate([b, a])


def sos_response(sos: FloatArray, f_hz: FloatArray, ts_s: float) -> ComplexArray:
    """Frequency response of a cascade of sections at ``f_hz``.

    The same arithmetic as ``scipy.signal.sosfreqz`` at these frequencies (each section's numerator and
    denominator by Horner's rule in ``z^-1``, divided, the sections multiplied in order), so the same numbers bit for
    bit, written out with NumPy because the safety gate runs it in the controller, whose process then need not
    import ``scipy.signal`` (about 1 s of CPU).

    Parameters
    ----------
    sos : ndarray, shape (n_sections, 6)
        ``b0, b1, b2, a0, a1, a2`` per section (``a0`` 1).
    f_hz : ndarray, shape (n,)
        Frequencies, Hz.
    ts_s : float
        Sample time, s.

    Returns
    -------
    ndarray of complex, shape (n,)
    """
    if len(sos) == 0:
        return np.ones(np.shape(f_hz), dtype=complex)
    w = 2 * math.pi * np.atleast_1d(np.asarray(f_hz, dtype=float)) / float(1.0 / ts_s)
    zm1 = np.exp(-1j * w)
    sections = np.asarray(sos, dtype=float)
    h = 1.0 * (_horner(sections[0, :3], zm1) / _horner(sections[0, 3:], zm1))
    for row in sections[1:]:
        h *= _horner(row[:3], zm1) / _horner(row[3:], zm1)  # in place, as scipy: its loop rounds as scipy's does
    return np.asarray(h, dtype=complex)


def _horner(c: FloatArray, x: ComplexArray) -> ComplexArray:
    """``c[0] + c[1] x + c[2] x^2`` by Horner's rule, from a complex start as ``scipy.signal``'s ``freqz`` does."""
    acc = np.full(x.shape, c[-1], dtype=complex)
    for coefficient in c[-2::-1]:
        acc = coefficient + acc * x
    return acc


def sos_is_stable(sos: FloatArray, *, margin: float = 0.0) -> bool:
    """True when every section's poles lie strictly inside the circle of radius ``1 - margin``."""
    for row in np.atleast_2d(sos):
        poles = np.roots(row[3:])
        if poles.size and np.max(np.abs(poles)) >= 1.0 - margin:
            return False
    return True


def sos_inverse(sos: FloatArray) -> FloatArray:
    """Causal stable inverse of a minimum-phase cascade, ``1/H``.

    Zeros exactly on ``z = -1`` (Tustin's image of zeros at infinity) cannot be inverted; each factor
    ``(1 + z^-1)`` is replaced by its DC gain ``2`` so the inverse stays bounded. The result is the exact inverse
    times ``(1 + z^-1)/2`` per such zero: a gain ``cos(w Ts/2)`` (1 at DC, 0 at Nyquist) and a half-sample *delay*
    at every frequency, which a caller that filters recorded data can undo by reading its output half a sample
    later (the feedforward tuners do).

    Raises
    ------
    InvalidParameterError
        If a zero lies outside the unit circle (the inverse would be unstable).
    """
    rows = []
    for row in np.atleast_2d(sos):
        b = np.trim_zeros(row[:3], "b")
        roots = np.roots(b) if len(b) > 1 else np.array([])
        kept = []
        gain = b[0]
        for r in roots:
            if abs(r + 1.0) < 1e-6:
                gain *= 2.0  # (1 + z^-1) -> its DC gain
            elif abs(r) >= 1.0:
                raise InvalidParameterError("sos", row.tolist(), "zero outside the unit circle, no stable inverse")
            else:
                kept.append(r)
        new_den = np.real(np.poly(kept)) if kept else np.array([1.0])
        rows.append(biquad_from_z(row[3:] / gain, new_den))
    return np.array(rows)


@dataclass(frozen=True)
class StateSpace:
    """Discrete state-space model ``x[k+1] = A x[k] + B u[k]``, ``y[k] = C x[k] + D u[k]``.

    Attributes
    ----------
    a : ndarray, shape (n, n)
    b : ndarray, shape (n,)
    c : ndarray, shape (n,)
    d : float
    ts_s : float
        Sample time in s.
    """

    a: FloatArray
    b: FloatArray
    c: FloatArray
    d: float
    ts_s: float

    @property
    def order(self) -> int:
        return int(self.a.shape[0])

    def response(self, f_hz: FloatArray) -> ComplexArray:
        """Frequency response ``C (zI - A)^-1 B + D`` at ``z = exp(j 2 pi f ts)``, shape (len(f_hz),)."""
        z = np.exp(1j * 2.0 * np.pi * np.asarray(f_hz, dtype=float) * self.ts_s)
        eye = np.eye(self.order)
        out = np.empty(z.shape, dtype=complex)
        for i, zi in enumerate(z):
            out[i] = self.c @ np.linalg.solve(zi * eye - self.a, self.b) + self.d
        return out


def ss_from_z(num_z: FloatArray, den_z: FloatArray, ts_s: float) -> StateSpace:
    """Controllable-canonical state-space realisation of ``num(z^-1)/den(z^-1)``.

    With ``H = (b0 + b1 q + ... + bn q^n) / (1 + a1 q + ... + an q^n)``, ``q = z^-1``:
    ``A = [[-a1 ... -an], [I 0]]``, ``B = e1``, ``C = [b_i - a_i b0]``, ``D = b0``.
    """
    num_z = np.asarray(num_z, dtype=float)
    den_z = np.asarray(den_z, dtype=float)
    n = max(len(num_z), len(den_z))
    b = np.zeros(n)
    a = np.zeros(n)
    b[: len(num_z)] = num_z
    a[: len(den_z)] = den_z
    if a[0] == 0.0:
        raise InvalidParameterError("den_z", den_z.tolist(), "leading coefficient must be non-zero")
    b, a = b / a[0], a / a[0]
    order = n - 1
    am = np.zeros((order, order))
    am[0, :] = -a[1:]
    am[1:, :-1] = np.eye(order - 1)
    bm = np.zeros(order)
    bm[0] = 1.0
    cm = b[1:] - a[1:] * b[0]
    return StateSpace(am, bm, cm, float(b[0]), ts_s)


def zoh_from_s(num_s: FloatArray, den_s: FloatArray, ts_s: float) -> StateSpace:
    """Zero-order-hold discretisation of a continuous transfer function (descending powers of ``s``).

    ``scipy.signal``'s ``tf2ss`` and ``cont2discrete(method="zoh")`` written out (:func:`_controllable_s` and
    :func:`zoh`), the same numbers bit for bit, so that loading a scenario needs no ``scipy.signal`` (about 1 s of
    CPU in every node process that loads one).
    """
    num_s = np.atleast_1d(np.asarray(num_s, dtype=float))
    den_s = np.atleast_1d(np.asarray(den_s, dtype=float))
    if len(num_s) > len(den_s):
        raise InvalidParameterError("num_s", num_s.tolist(), "the transfer function must be proper")
    am, bm, cm, dm = _controllable_s(num_s, den_s)
    ad, bd = zoh(am, bm, ts_s)
    return StateSpace(ad, bd.ravel(), cm.ravel(), float(dm), ts_s)


def _controllable_s(num_s: FloatArray, den_s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, float]:
    """``A, B (n, 1), C (1, n), D`` of ``num/den`` in ``s`` as ``scipy.signal.tf2ss`` builds them: leading zeros of
    ``den`` trimmed, both divided by its first coefficient, leading numerator coefficients of magnitude up to 1e-14
    taken as zeros, the numerator padded to the denominator's length."""
    nonzero = np.flatnonzero(den_s)
    if nonzero.size == 0:
        raise InvalidParameterError("den_s", den_s.tolist(), "must have a non-zero coefficient")
    den = den_s[nonzero[0] :]
    num, den = num_s / den[0], den / den[0]
    small = np.abs(num) <= 1e-14
    lead = int(np.argmin(small)) if not small.all() else len(num) - 1
    num = num[lead:]
    k = len(den)
    if len(num) > k:
        raise InvalidParameterError("num_s", num_s.tolist(), "the transfer function must be proper")
    num = np.concatenate([np.zeros(k - len(num)), num])
    if k == 1:
        return np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)), float(num[0])
    a = np.vstack([-den[None, 1:], np.eye(k - 2, k - 1)])
    b = np.eye(k - 1, 1)
    c = num[None, 1:] - np.outer(num[:1], den[1:])
    return a, b, c, float(num[0])


def zoh(a: FloatArray, b: FloatArray, ts_s: float) -> tuple[FloatArray, FloatArray]:
    """``A_d, B_d`` of the zero-order-hold discretisation of ``x' = A x + B u`` over ``ts_s`` (s): the matrix
    exponential of ``[[A, B], [0, 0]] ts_s``, as ``scipy.signal.cont2discrete(method="zoh")`` computes it.

    Parameters
    ----------
    a : ndarray, shape (n, n)
    b : ndarray, shape (n, m)

    Returns
    -------
    a_d : ndarray, shape (n, n)
    b_d : ndarray, shape (n, m)
    """
    from scipy import linalg

    n, m = a.shape[0], b.shape[1]
    em = np.vstack((np.hstack((a, b)), np.hstack((np.zeros((m, n)), np.zeros((m, m))))))
    ms = linalg.expm(ts_s * em)[:n, :]
    return np.asarray(ms[:, :n]), np.asarray(ms[:, n:])

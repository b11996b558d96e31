"""Closed-loop stability from measured FRF data: a Nyquist test that counts encirclements.

Contour (discrete time): the unit circle, counter-clockwise, indented outward around the poles of ``L = C P`` at
``z = 1`` (integrators). By the argument principle the winding number ``W`` of ``1 + L`` around the origin equals
``P - Z``, with ``P`` the open-loop poles outside the unit circle and ``Z`` the closed-loop ones; the loop is
stable iff ``W = P``. By conjugate symmetry ``W = (2 Delta - N pi) / (2 pi)``, with ``Delta`` the change of
``arg(1 + L)`` from ``omega = 0+`` to ``pi`` and ``N`` the number of integrators (each indentation turns ``L`` by
``-pi``).

What is measured and what is assumed: ``C`` is the tuner's own controller, known everywhere (its unstable poles
and integrators are counted from its realisation). ``P`` is the measured FRF between ``f_min`` and ``f_max``;
below ``f_min`` it is extended as the rigid body the FRF shows (its low-frequency slope gives the number of
plant integrators); above ``f_max`` the loop gain must be small, else the test says it cannot certify. The plant
is assumed to have no poles outside the unit circle (a motion stage is open-loop stable apart from its rigid
body).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.model.controllers import ControllerParams, ControllerRealisation, realise
from ift_ros.core.model.lti import ComplexArray, FloatArray, sos_response

MAX_TAIL_LOOP_GAIN = 0.3
"""|L| allowed at the FRF's upper edge for the rest of the band to be taken as encirclement-free."""


@dataclass(frozen=True)
class StabilityVerdict:
    """Result of :func:`nyquist_stability`.

    Attributes
    ----------
    stable : bool
        True only when the test is certain and ``winding == open_loop_unstable``.
    certain : bool
        False when the FRF cannot support a verdict (``reason`` says why); then ``stable`` is False.
    winding : int
        Counter-clockwise encirclements of -1 by ``L`` over the full contour.
    open_loop_unstable : int
        Poles of ``L`` outside the unit circle (the controller's; the plant's are assumed zero).
    integrators : int
        Poles of ``L`` at ``z = 1``: the controller's plus the plant's rigid body (from the FRF slope).
    modulus_margin : float
        ``min |1 + L|`` over the measured band (the distance to -1).
    """

    stable: bool
    certain: bool
    winding: int
    open_loop_unstable: int
    integrators: int
    modulus_margin: float
    reason: str = ""


def _controller_poles(real: ControllerRealisation) -> tuple[int, int]:
    """(poles outside the unit circle, poles at z = 1) of the controller."""
    outside = at_one = 0
    for row in real.sos:
        for p in np.roots(row[3:]):
            if abs(p - 1.0) < 1e-9:
                at_one += 1
            elif abs(p) > 1.0 + 1e-12:
                outside += 1
    return outside, at_one


def plant_integrators(frf: FrequencyResponse, *, decades: float = 0.5) -> int:
    """Number of rigid-body integrators the FRF shows: minus its low-frequency slope in dB/decade over 20."""
    f = frf.f_hz
    m = f <= f[0] * 10**decades
    if m.sum() < 3:
        m = np.arange(len(f)) < 3
    slope = np.polyfit(np.log10(f[m]), 20 * np.log10(np.abs(frf.response[m])), 1)[0]
    return max(0, round(float(-slope) / 20.0))


def nyquist_stability(params: ControllerParams, frf: FrequencyResponse) -> StabilityVerdict:
    """Is the loop of ``params`` with the measured plant ``frf`` stable? (see the module docstring)."""
    return loop_stability(realise(params), frf)


def loop_stability(real: ControllerRealisation, frf: FrequencyResponse) -> StabilityVerdict:
    """:func:`nyquist_stability` for any discrete controller realisation (which may have unstable poles)."""
    return loop_stability_and_response(real, frf)[0]


def loop_stability_and_response(
    real: ControllerRealisation, frf: FrequencyResponse
) -> tuple[StabilityVerdict, ComplexArray]:
    """:func:`loop_stability`, and the controller's response at the FRF's frequencies that the test computed,
    shape (M,): equal to ``real.response(frf.f_hz)`` bit for bit (each frequency is evaluated on its own), for a
    check of ``|S|`` that follows (the safety gate, a candidate's judgement) without computing it again."""
    ts = real.ts_s
    p_ol, n_c = _controller_poles(real)
    n_p = plant_integrators(frf)
    n_int = n_c + n_p
    f = frf.f_hz
    # Extension below the FRF: the rigid body, exact for discrete integrators times a constant.
    f_lo = f[0]
    f_ext = np.logspace(np.log10(f_lo) - 4.0, np.log10(f_lo), 400)[:-1]
    w_lo, w_ext = 2 * np.pi * f_lo * ts, 2 * np.pi * f_ext * ts
    p_ext = frf.response[0] * ((np.exp(1j * w_lo) - 1.0) / (np.exp(1j * w_ext) - 1.0)) ** n_p
    f_all = np.concatenate([f_ext, f])
    p_all: ComplexArray = np.concatenate([p_ext, frf.response])
    c_all = sos_response(real.sos, f_all, ts)
    c_f: ComplexArray = c_all[len(f_ext) :]
    loop = c_all * p_all
    one_plus = 1.0 + loop
    mm = float(np.min(np.abs(one_plus[len(f_ext) :])))
    tail = float(abs(loop[-1]))

    def uncertain(winding: int, reason: str) -> tuple[StabilityVerdict, ComplexArray]:
        return StabilityVerdict(False, False, winding, p_ol, n_int, mm, reason), c_f

    if tail > MAX_TAIL_LOOP_GAIN:
        return uncertain(0, f"|L| = {tail:.2f} at the FRF's upper edge {f[-1]:g} Hz: the band above is not covered")
    if np.abs(loop[0]) < 10.0:
        return uncertain(0, "no high loop gain below the FRF: cannot close the contour")
    phase = np.unwrap(np.angle(one_plus))
    # Above the FRF |L| < MAX_TAIL_LOOP_GAIN: arg(1 + L) returns to that of a point near 1, i.e. near 0 mod 2 pi.
    end = phase[-1] - np.angle(one_plus[-1])
    delta = float(end - phase[0])
    w_real = (2.0 * delta - n_int * np.pi) / (2.0 * np.pi)
    w = round(w_real)
    if abs(w_real - w) > 0.25:
        return uncertain(
            w, f"winding number {w_real:.2f} is not an integer: the FRF is too coarse or too noisy near -1"
        )
    stable = w == p_ol
    reason = "" if stable else f"{p_ol - w} closed-loop pole(s) outside the unit circle (W = {w}, P = {p_ol})"
    return StabilityVerdict(stable, True, w, p_ol, n_int, mm, reason), c_f


def closed_loop_poles(
    plant_ss_a: FloatArray, plant_ss_b: FloatArray, plant_ss_c: FloatArray, real: ControllerRealisation
) -> ComplexArray:
    """Eigenvalues of the closed loop ``u = C(r - y)``, ``y = P u`` from state-space data (the true-plant check)."""
    # controller as one state-space cascade (transposed direct form II per section)
    a_c = np.zeros((0, 0))
    b_c = np.zeros(0)
    c_c = np.zeros(0)
    d_c = 1.0
    for row in real.sos:
        b0, b1, b2, _, a1, a2 = row
        a_s = np.array([[-a1, 1.0], [-a2, 0.0]])
        b_s = np.array([b1 - a1 * b0, b2 - a2 * b0])
        c_s = np.array([1.0, 0.0])
        d_s = b0
        n = len(b_c)
        a_new = np.zeros((n + 2, n + 2))
        a_new[:n, :n] = a_c
        a_new[n:, :n] = np.outer(b_s, c_c)
        a_new[n:, n:] = a_s
        b_c = np.concatenate([b_c, b_s * d_c])
        c_c = np.concatenate([d_s * c_c, c_s])
        d_c = d_s * d_c
        a_c = a_new
    # loop: e = -y; u = C e; x_p+ = A_p x_p + B_p u; y = C_p x_p
    nx = len(plant_ss_b)
    a_cl = np.zeros((nx + len(b_c), nx + len(b_c)))
    a_cl[:nx, :nx] = plant_ss_a - d_c * np.outer(plant_ss_b, plant_ss_c)
    a_cl[:nx, nx:] = np.outer(plant_ss_b, c_c)
    a_cl[nx:, :nx] = -np.outer(b_c, plant_ss_c)
    a_cl[nx:, nx:] = a_c
    return np.asarray(np.linalg.eigvals(a_cl))

"""Closed-loop simulation of paper 1's Fig. 1 at the testbed rate, sample by sample.

Per sample ``k`` (the order a real servo target runs in)::

    y_true = C x                      plant position (m)
    y      = y_true + v[k] + n[k]     measured position (m)
    e      = r[k] - u_aux[k] - y      servo error (m)
    u_fb   = C_fb(e)                  feedback, second-order sections, transposed direct form II (N)
    u      = u_fb + u_ff[k]           commanded force, u_ff = feedforward + ripple compensation (N)
    F      = u (1 + ripple(y_true)) + cable(y_true)
    x      = A x + B F

The loop is compiled with numba (``cache=True``, IEEE semantics, no fastmath) because the 10 kHz emulator must run
campaigns far faster than real time; numba is imported by the first simulation only. It is bound by the latency of one
sample's dependency chain, so what does not need this sample's force is computed beside it (see ``_loop``).
:func:`simulate_python` is the same loop, the same operations in the same order, in plain Python: the reference
implementation (they agree bit for bit) and the per-sample step of the lockstep mode. Fusing ``a * b + c`` (fastmath
``contract``) made the loop another 10 % faster but the Python steps could no longer follow it to 1e-12 (the tracking
error, a small difference of large positions, differed by 4e-10 relative); it is not used.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ift_ros.core.declare import check_declared, setting
from ift_ros.core.emulate.trace import Trace
from ift_ros.core.model.controllers import ControllerRealisation
from ift_ros.core.model.disturbances import CableForce, ForceRipple
from ift_ros.core.model.lti import FloatArray
from ift_ros.core.model.plants import DiscretePlant
from ift_ros.errors import InvalidParameterError

ABORT_NONE = 0
ABORT_FOLLOWING_ERROR = 1
ABORT_FORCE = 2
ABORT_NON_FINITE = 3
ABORT_REASONS = {
    ABORT_FOLLOWING_ERROR: "following error above limit",
    ABORT_FORCE: "force above actuator limit",
    ABORT_NON_FINITE: "non-finite value in the loop",
}


def _loop(  # pragma: no cover - compiled (_compiled_loop)
    sos: FloatArray,
    a: FloatArray,
    b: FloatArray,
    c: FloatArray,
    ca: FloatArray,
    cb: float,
    r: FloatArray,
    u_aux: FloatArray,
    u_ff: FloatArray,
    v: FloatArray,
    noise: FloatArray,
    rip_w0: float,
    rip_a: FloatArray,
    rip_b: FloatArray,
    cable_off: float,
    cable_slope: float,
    e_limit: float,
    f_limit: float,
    y_out: FloatArray,
    e_out: FloatArray,
    ufb_out: FloatArray,
    f_out: FloatArray,
) -> tuple[int, int]:
    n_sec = sos.shape[0]
    nx = a.shape[0]
    nh = rip_a.shape[0]
    # Coefficients as contiguous columns and states as two vectors keep the hot loop in registers.
    b0, b1, b2 = sos[:, 0].copy(), sos[:, 1].copy(), sos[:, 2].copy()
    a1, a2 = sos[:, 4].copy(), sos[:, 5].copy()
    z0 = np.zeros(n_sec)
    z1 = np.zeros(n_sec)
    x = np.zeros(nx)
    xn = np.zeros(nx)
    n = r.shape[0]
    # The loop is bound by the latency of one sample's dependency chain (y -> e -> sections -> force -> next y), so
    # everything that does not need this sample's force is computed beside it: the next position is
    # ``(c A) x + (c b) f`` (not ``c (A x + b f)``), the disturbances and cable force are summed first.
    yt = 0.0
    for i in range(nx):
        yt += c[i] * x[i]
    for k in range(n):
        dn = v[k] + noise[k]
        y = yt + dn
        e = (r[k] - u_aux[k] - dn) - yt
        s = e
        for j in range(n_sec):
            o = b0[j] * s + z0[j]
            z0[j] = b1[j] * s - a1[j] * o + z1[j]
            z1[j] = b2[j] * s - a2[j] * o
            s = o
        u = s + u_ff[k]
        rip = 0.0
        if nh > 0:
            s1 = math.sin(rip_w0 * yt)
            c1 = math.cos(rip_w0 * yt)
            sk, ck = s1, c1
            for h in range(nh):
                rip += rip_a[h] * sk + rip_b[h] * ck
                sk, ck = sk * c1 + ck * s1, ck * c1 - sk * s1
        f = u * (1.0 + rip) + (cable_off + cable_slope * yt)
        y_out[k] = y
        e_out[k] = e
        ufb_out[k] = s
        f_out[k] = f
        # One test on the hot path: NaN compares false, and a non-finite y makes e non-finite.
        if not (abs(e) <= e_limit and abs(f) <= f_limit):
            if not (math.isfinite(f) and math.isfinite(e)):
                return ABORT_NON_FINITE, k
            if abs(e) > e_limit:
                return ABORT_FOLLOWING_ERROR, k
            return ABORT_FORCE, k
        acc = 0.0
        for jj in range(nx):
            acc += ca[jj] * x[jj]
        yt = acc + cb * f
        for i in range(nx):
            acc = 0.0
            for jj in range(nx):
                acc += a[i, jj] * x[jj]
            xn[i] = acc + b[i] * f
        x, xn = xn, x
    return ABORT_NONE, n


@functools.cache
def _compiled_loop() -> Any:
    """``_loop`` compiled, on the first simulation: numba is imported here, so that a process that never simulates
    (every node but the stage) does not pay its import (0.6 s of CPU)."""
    import numba

    return numba.njit(cache=True, nogil=True)(_loop)


@dataclass(frozen=True)
class LoopInputs:
    """Everything one experiment feeds the loop; arrays have shape (N,).

    Attributes
    ----------
    t_s, r_m : time (s) and reference position (m).
    u_aux_m : auxiliary input (m). u_ff_n : feedforward plus ripple compensation (N).
    v_m, noise_m : output disturbance and sensor noise (m).
    """

    t_s: FloatArray
    r_m: FloatArray
    u_aux_m: FloatArray
    u_ff_n: FloatArray
    v_m: FloatArray
    noise_m: FloatArray


@dataclass(frozen=True)
class Interlocks:
    """Stage interlocks: an experiment aborts when ``|e|`` or ``|F|`` exceeds its limit or a value is not finite."""

    following_error_limit_m: float = setting(
        math.inf, unit="m", lo=0.0, lo_open=True, allow_inf=True, description="largest |e| before the experiment aborts"
    )
    force_limit_n: float = setting(
        math.inf, unit="N", lo=0.0, lo_open=True, allow_inf=True, description="largest |F| before the experiment aborts"
    )

    def __post_init__(self) -> None:
        check_declared(self)

    def tightened(self, limits: Mapping[str, Any], *, prefix: str = "interlocks.") -> Interlocks:
        """These interlocks (the machine's) with some limits tightened: each in ``(0, this one's]``, never raised.

        Raises
        ------
        InvalidParameterError
            Naming ``prefix + name`` and its allowed range.
        """
        out = {}
        for name, v in limits.items():
            machine = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not 0.0 < v <= machine:
                raise InvalidParameterError(
                    prefix + name,
                    v,
                    f"must lie in (0, {machine:g}] (the scenario's machine limit; interlocks can be tightened, "
                    "never raised)",
                )
            out[name] = float(v)
        return replace(self, **out)


def _arrays(
    plant: DiscretePlant, ripple: ForceRipple | None
) -> tuple[FloatArray, FloatArray, FloatArray, float, FloatArray, FloatArray]:
    ss = plant.ss
    rw0 = ripple.w0_rad_per_m if ripple is not None else 0.0
    ra = np.asarray(ripple.a if ripple is not None else (), dtype=float)
    rb = np.asarray(ripple.b if ripple is not None else (), dtype=float)
    return np.ascontiguousarray(ss.a), np.ascontiguousarray(ss.b), np.ascontiguousarray(ss.c), rw0, ra, rb


def simulate(
    plant: DiscretePlant,
    controller: ControllerRealisation,
    inputs: LoopInputs,
    *,
    ripple: ForceRipple | None = None,
    cable: CableForce | None = None,
    interlocks: Interlocks | None = None,
    experiment_id: int = 0,
    kind: str = "nominal",
) -> Trace:
    """Run the closed loop (compiled) and return the trace.

    On an interlock the trace ends at the aborting sample (it is kept, so the abort is on record) with
    ``status="aborted"``; no non-finite value is ever stored.
    """
    a, b, c, rw0, ra, rb = _arrays(plant, ripple)
    n = inputs.r_m.shape[0]
    y, e, ufb, f = (np.empty(n) for _ in range(4))  # every sample up to an abort is written by the loop
    cab = cable or CableForce()
    lim = interlocks or Interlocks()
    loop = _compiled_loop()
    code, k_end = loop(
        np.ascontiguousarray(controller.sos, dtype=float),
        a,
        b,
        c,
        np.ascontiguousarray(c @ a),
        float(c @ b),
        *(np.ascontiguousarray(x, dtype=float) for x in (inputs.r_m, inputs.u_aux_m, inputs.u_ff_n)),
        *(np.ascontiguousarray(x, dtype=float) for x in (inputs.v_m, inputs.noise_m)),
        rw0,
        ra,
        rb,
        float(cab.offset_n),
        float(cab.slope_n_per_m),
        float(lim.following_error_limit_m),
        float(lim.force_limit_n),
        y,
        e,
        ufb,
        f,
    )
    return _trace(inputs, y, e, ufb, f, int(code), int(k_end), controller, experiment_id, kind)


def _trace(
    inputs: LoopInputs,
    y: FloatArray,
    e: FloatArray,
    ufb: FloatArray,
    f: FloatArray,
    code: int,
    k_end: int,
    controller: ControllerRealisation,
    experiment_id: int,
    kind: str,
) -> Trace:
    status, message, stop = "ok", "", len(y)
    if code != ABORT_NONE:
        status = "aborted"
        message = f"{ABORT_REASONS[code]} at t={inputs.t_s[k_end]:.6f} s (sample {k_end})"
        stop = k_end if code == ABORT_NON_FINITE else k_end + 1
    cut = slice(0, stop)
    return Trace(
        t_s=inputs.t_s[cut].copy(),
        r_m=inputs.r_m[cut],
        y_m=y[cut],
        e_m=e[cut],
        u_aux_m=inputs.u_aux_m[cut],
        u_fb_n=ufb[cut],
        u_ff_n=inputs.u_ff_n[cut],
        force_n=f[cut],
        v_m=inputs.v_m[cut],
        noise_m=inputs.noise_m[cut],
        ts_s=controller.ts_s,
        experiment_id=experiment_id,
        kind=kind,
        status=status,
        message=message,
    )


class SosState:
    """Per-sample second-order-section filter (transposed direct form II): ``_loop``'s operations, in its order."""

    def __init__(self, sos: FloatArray) -> None:
        self.sos = [tuple(float(x) for x in row) for row in np.atleast_2d(sos)]
        self.z = [[0.0, 0.0] for _ in self.sos]

    def step(self, e: float) -> float:
        s = e
        for row, z in zip(self.sos, self.z, strict=True):
            o = row[0] * s + z[0]
            z[0] = row[1] * s - row[4] * o + z[1]
            z[1] = row[2] * s - row[5] * o
            s = o
        return s


class PlantState:
    """Per-sample plant with ripple and cable force: ``_loop``'s operations, in its order."""

    def __init__(self, plant: DiscretePlant, ripple: ForceRipple | None, cable: CableForce | None) -> None:
        a, b, c, rw0, ra, rb = _arrays(plant, ripple)
        self.a = [[float(x) for x in row] for row in a]
        self.b = [float(x) for x in b]
        self.c = [float(x) for x in c]
        self.rw0, self.ra, self.rb = rw0, [float(x) for x in ra], [float(x) for x in rb]
        cab = cable or CableForce()
        self.cable_off, self.cable_slope = float(cab.offset_n), float(cab.slope_n_per_m)
        self.ca = [float(x) for x in c @ a]
        self.cb = float(c @ b)
        self.x = [0.0] * len(self.b)
        self.yt = 0.0
        for ci, xi in zip(self.c, self.x, strict=True):
            self.yt += ci * xi

    def position(self) -> float:
        """The plant output ``c x`` at this sample, m (without disturbance and noise)."""
        return self.yt

    def force(self, u: float, yt: float) -> float:
        rip = 0.0
        if self.ra:
            s1, c1 = math.sin(self.rw0 * yt), math.cos(self.rw0 * yt)
            sk, ck = s1, c1
            for ah, bh in zip(self.ra, self.rb, strict=True):
                rip += ah * sk + bh * ck
                sk, ck = sk * c1 + ck * s1, ck * c1 - sk * s1
        return u * (1.0 + rip) + (self.cable_off + self.cable_slope * yt)

    def advance(self, f: float) -> None:
        acc = 0.0
        for caj, xj in zip(self.ca, self.x, strict=True):
            acc += caj * xj
        self.yt = acc + self.cb * f
        xn = []
        for bi, row in zip(self.b, self.a, strict=True):
            acc = 0.0
            for aij, xj in zip(row, self.x, strict=True):
                acc += aij * xj
            xn.append(acc + bi * f)
        self.x = xn


def simulate_python(
    plant: DiscretePlant,
    controller: ControllerRealisation,
    inputs: LoopInputs,
    *,
    ripple: ForceRipple | None = None,
    cable: CableForce | None = None,
    experiment_id: int = 0,
    kind: str = "nominal",
) -> Trace:
    """The loop of :func:`simulate` in plain Python, one sample at a time (reference implementation)."""
    ps = PlantState(plant, ripple, cable)
    cs = SosState(controller.sos)
    n = inputs.r_m.shape[0]
    y, e, ufb, f = (np.zeros(n) for _ in range(4))
    r, ua, uf, v, nz = (x.tolist() for x in (inputs.r_m, inputs.u_aux_m, inputs.u_ff_n, inputs.v_m, inputs.noise_m))
    for k in range(n):
        yt = ps.position()
        dn = v[k] + nz[k]
        yk = yt + dn
        ek = (r[k] - ua[k] - dn) - yt
        uk = cs.step(ek)
        fk = ps.force(uk + uf[k], yt)
        y[k], e[k], ufb[k], f[k] = yk, ek, uk, fk
        ps.advance(fk)
    return _trace(inputs, y, e, ufb, f, ABORT_NONE, n, controller, experiment_id, kind)

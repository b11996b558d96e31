"""An independent judge of a controller on a modal stage: python-control and the stage's numbers only.

It rebuilds the controller from its parameters (PID x low-pass and the integrator with plain Tustin, each notch
with Tustin prewarped at its zero, eq. (30)'s gain as the parameters say) and the plant from the modal description
(each term ZOH-discretised by python-control, times the delay), without the project's plant or controller code.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import control
import numpy as np

from ift_ros.core.model.controllers import ControllerParams
from ift_ros.core.model.modal import ModalStage


def controller_tf(p: ControllerParams) -> Any:
    """``C_fb(z)`` as a python-control discrete transfer function."""
    ts = p.ts_s
    s = control.tf("s")
    wd, wi, wl = 2 * np.pi * p.fd_hz, 2 * np.pi * p.fi_hz, 2 * np.pi * p.lowpass.f_hz
    c = p.kp * wl**2 / wd * (s**2 + wd * s + wd * wi) / (s * (s**2 + 2 * p.lowpass.zeta * wl * s + wl**2))
    cd = control.c2d(c, ts, "tustin")
    power = 1.0 if p.notch_gain == "literal" else 2.0
    for n in p.notches:
        wz, wp = 2 * np.pi * n.fz_hz, 2 * np.pi * n.fp_hz
        nt = (wp / wz) ** power * (s**2 + 2 * n.zeta_z * wz * s + wz**2) / (s**2 + 2 * n.zeta_p * wp * s + wp**2)
        cd = cd * control.c2d(nt, ts, "tustin", prewarp_frequency=wz)
    return cd


def plant_response(stage: ModalStage, f_hz: np.ndarray, ts_s: float) -> np.ndarray:
    """``P(exp(j w ts))`` of the modal stage, each term ZOH-discretised by python-control."""
    s = control.tf("s")
    terms = [1.0 / (stage.mass_kg * s**2 + stage.viscous_n_s_m * s)]
    for md in stage.modes:
        w = 2 * np.pi * md.f_hz
        sign = 1.0 if md.collocated else -1.0
        terms.append(sign * md.gain / (stage.mass_kg * (s**2 + 2 * md.damping * w * s + w**2)))
    z = np.exp(1j * 2 * np.pi * np.asarray(f_hz) * ts_s)
    total = sum(np.asarray(control.c2d(t, ts_s, "zoh")(z)) for t in terms)
    return np.asarray(np.asarray(total) * z ** (-round(stage.delay_s / ts_s)))


def plant_ss(stage: ModalStage, ts_s: float) -> Any:
    """The modal stage as a python-control discrete state-space model (sum of ZOH terms, times the delay)."""
    s = control.tf("s")
    sys = control.c2d(control.ss(1.0 / (stage.mass_kg * s**2 + stage.viscous_n_s_m * s)), ts_s, "zoh")
    for md in stage.modes:
        w = 2 * np.pi * md.f_hz
        sign = 1.0 if md.collocated else -1.0
        term = sign * md.gain / (stage.mass_kg * (s**2 + 2 * md.damping * w * s + w**2))
        sys = sys + control.c2d(control.ss(term), ts_s, "zoh")
    nd = round(stage.delay_s / ts_s)
    if nd:
        sys = sys * control.ss(control.tf([1.0], [1.0] + [0.0] * nd, ts_s))
    return sys


@dataclass(frozen=True)
class Verdict:
    """``max |S|`` (dB) on a dense grid, and whether every closed-loop pole is inside the unit circle."""

    max_s_db: float
    stable: bool


def judge(stage: ModalStage, p: ControllerParams, *, points: int = 20000) -> Verdict:
    """Judge ``p`` on the true modal ``stage`` with python-control alone."""
    ts = p.ts_s
    f = np.geomspace(0.5, 0.4999 / ts, points)
    cd = controller_tf(p)
    z = np.exp(1j * 2 * np.pi * f * ts)
    loop = np.asarray(cd(z)) * plant_response(stage, f, ts)
    s_db = -20 * np.log10(np.abs(1 + loop))
    cl = control.feedback(plant_ss(stage, ts) * control.ss(cd), 1)
    return Verdict(float(np.max(s_db)), bool(np.max(np.abs(control.poles(cl))) < 1.0))

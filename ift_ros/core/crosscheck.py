"""The closed loop rebuilt in python-control, for independent checks and the benchmark.

python-control is a development dependency; it is imported only when this module's functions run.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ift_ros.core.controllers import ControllerRealisation
from ift_ros.core.lti import FloatArray
from ift_ros.core.plants import DiscretePlant


def python_control_loop(plant: DiscretePlant, controller: ControllerRealisation) -> Any:
    """``control.StateSpace`` of the loop from ``r`` to ``y``: ``feedback(C_fb P, 1)``, at the plant's sample time."""
    import control

    ts = plant.ts_s
    c_sys = None
    for row in controller.sos:
        sec = control.ss(control.tf(list(row[:3]), list(row[3:]), ts))
        c_sys = sec if c_sys is None else control.series(c_sys, sec)
    ss = plant.ss
    p_sys = control.ss(ss.a, ss.b.reshape(-1, 1), ss.c.reshape(1, -1), np.array([[ss.d]]), ts)
    return control.feedback(control.series(c_sys, p_sys), 1)


def python_control_response(loop: Any, r_m: FloatArray) -> FloatArray:
    """``y`` of ``loop`` driven by ``r_m`` from rest, with python-control's ``forced_response``."""
    import control

    resp = control.forced_response(loop, T=np.arange(len(r_m)) * loop.dt, U=r_m)
    return np.asarray(resp.outputs).ravel()

"""What the controller says of its sets in words: the gate's reason for a set it refuses, and the one-line summary
of a set in force that its log gives. Plain functions, no rclpy.
"""

from __future__ import annotations

import math

from ift_ros.core.model.controllers import ControllerParams
from ift_ros.core.tune.safety import SafetyVerdict
from ift_ros.ros import params


def gate_refusal(verdict: SafetyVerdict, *, frf_experiment_id: int, version: int) -> str:
    """The reason a set is refused by the safety gate: ``verdict``'s own, the modulus margin and ``g`` (dB; "n/a"
    when ``safety.check_bound`` is off and ``g`` is NaN), the FRF it was judged on (``frf_experiment_id``) and the
    controller ``version`` kept."""
    g = "n/a (safety.check_bound off)" if math.isnan(verdict.g_db) else f"{verdict.g_db:.3f} dB"
    return (
        f"refused by the safety gate ({params.SAFETY_ENFORCE} is on): {verdict.reason}; "
        f"modulus margin {verdict.stability.modulus_margin:.3f}, g = {g}, "
        f"judged on FRF {frf_experiment_id}; the controller keeps version {version}"
    )


def summary(p: ControllerParams) -> str:
    """``p``'s gains and corners, 6 significant digits each (kp in N/m, the corners in Hz)."""
    return (
        f"kp={p.kp:.6g} N/m, fd={p.fd_hz:.6g} Hz, fi={p.fi_hz:.6g} Hz, "
        f"ff_acc={p.ff_acc:.6g}, ff_vel={p.ff_vel:.6g}, ff_jerk={p.ff_jerk:.6g}, ff_snap={p.ff_snap:.6g}"
    )

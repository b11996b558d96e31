"""Feedforward force the controller adds to the feedback: ``ff_acc a_r + ff_vel v_r + ff_jerk j_r + ff_snap s_r``
plus ripple compensation (``j_r`` the reference's jerk, its 3rd derivative; ``s_r`` its snap, the 4th, non-zero on a
fourth-order reference).

Feedforward uses the reference's analytic acceleration, velocity, jerk and snap evaluated half a sample ahead,
``t_k + Ts/2``: the zero-order hold applies ``u[k]`` over ``[t_k, t_k + Ts)``, so the mid-interval value is what
makes ``F = m a`` exact to second order in ``Ts`` (without it the hold's half-sample delay leaves an error
proportional to velocity that a velocity gain would wrongly absorb).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ift_ros.core.model.controllers import FEEDFORWARD_RHO_NAMES, ControllerParams, feedforward_names
from ift_ros.core.model.lti import FloatArray
from ift_ros.core.model.trajectories import JerkProfile, Samples


def feedforward_samples(trajectory: JerkProfile, t_s: FloatArray, ts_s: float) -> Samples:
    """The reference evaluated at ``t_s + ts_s/2``, where feedforward reads it."""
    return trajectory.sample(np.asarray(t_s) + 0.5 * ts_s)


def feedforward_regressors(
    trajectory: JerkProfile, t_s: FloatArray, ts_s: float, names: Sequence[str] = FEEDFORWARD_RHO_NAMES
) -> FloatArray:
    """The signals the feedforward gains ``names`` scale, at the feedforward instants, shape (len(names), N):
    ``a_r`` (m/s^2) for ``ff_acc``, ``v_r`` (m/s) for ``ff_vel``, ``j_r`` (m/s^3) for ``ff_jerk``, ``s_r`` (m/s^4)
    for ``ff_snap``."""
    s = feedforward_samples(trajectory, t_s, ts_s)
    signal = {"ff_acc": s.acc_m_s2, "ff_vel": s.vel_m_s, "ff_jerk": s.jerk_m_s3, "ff_snap": s.snap_m_s4}
    return np.vstack([signal[n] for n in feedforward_names(names)])


def feedforward_force(params: ControllerParams, trajectory: JerkProfile, t_s: FloatArray) -> FloatArray:
    """Total feedforward force in N, shape (N,): acceleration/velocity/jerk/snap feedforward plus ripple
    compensation."""
    s = feedforward_samples(trajectory, t_s, params.ts_s)
    u = params.ff_acc * s.acc_m_s2 + params.ff_vel * s.vel_m_s + params.ff_snap * s.snap_m_s4
    if params.ff_jerk != 0.0:  # without the gain, the same operations as before it existed: bit for bit
        u = u + params.ff_jerk * s.jerk_m_s3
    if params.ripple is not None:
        u = u + params.ripple.force(s.pos_m, s.vel_m_s)
    return np.asarray(u)

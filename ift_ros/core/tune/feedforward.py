"""Feedforward force the controller adds to the feedback: ``ff_acc a_r + ff_vel v_r`` plus ripple compensation.

Feedforward uses the reference's analytic acceleration and velocity evaluated half a sample ahead,
``t_k + Ts/2``: the zero-order hold applies ``u[k]`` over ``[t_k, t_k + Ts)``, so the mid-interval value is what
makes ``F = m a`` exact to second order in ``Ts`` (without it the hold's half-sample delay leaves an error
proportional to velocity that a velocity gain would wrongly absorb).
"""

from __future__ import annotations

import numpy as np

from ift_ros.core.model.controllers import ControllerParams
from ift_ros.core.model.lti import FloatArray
from ift_ros.core.model.trajectories import JerkProfile, Samples


def feedforward_samples(trajectory: JerkProfile, t_s: FloatArray, ts_s: float) -> Samples:
    """The reference evaluated at ``t_s + ts_s/2``, where feedforward reads it."""
    return trajectory.sample(np.asarray(t_s) + 0.5 * ts_s)


def feedforward_regressors(trajectory: JerkProfile, t_s: FloatArray, ts_s: float) -> FloatArray:
    """``[a_r, v_r]`` at the feedforward instants, shape (2, N): the signals ``ff_acc`` and ``ff_vel`` scale."""
    s = feedforward_samples(trajectory, t_s, ts_s)
    return np.vstack([s.acc_m_s2, s.vel_m_s])


def feedforward_force(params: ControllerParams, trajectory: JerkProfile, t_s: FloatArray) -> FloatArray:
    """Total feedforward force in N, shape (N,): acceleration/velocity feedforward plus ripple compensation."""
    s = feedforward_samples(trajectory, t_s, params.ts_s)
    u = params.ff_acc * s.acc_m_s2 + params.ff_vel * s.vel_m_s
    if params.ripple is not None:
        u = u + params.ripple.force(s.pos_m, s.vel_m_s)
    return np.asarray(u)

"""Iterative tuning of the force-ripple compensation (paper 2, section IV).

The compensation (:class:`~ift_ros.core.model.controllers.RippleCompensation`, section IV.A) adds to the
feedforward::

    F_fr(t) = kc v(t) [sum_k a_k sin(k w0 r(t)) + sum_k b_k cos(k w0 r(t)) + gamma0 + gamma1 r(t)]

and is linear in ``theta = [a_1..a_n, b_1..b_n, gamma0, gamma1]``: ``F_fr = theta^T phi(t)`` with ``phi``
the regressors of :meth:`RippleCompensation.basis`. ``F_fr`` enters the loop where the feedforward does, so
the exact sensitivity is ``dy/dtheta = S P phi``. Paper 2 (section IV.A) assumes the ripple lies well inside
the loop's bandwidth, ``P C / (1 + P C) ~ 1`` there, and uses::

    dy/dtheta ~ (1/C) phi = (1/C) kc v(t) [sin(k w0 r), cos(k w0 r), 1, r]        section IV.A

which needs no extra experiment. The cost and the update are those of section II::

    J(theta)       = sum_{k in window} e[k]^2                      eq. (1), discrete, m^2
    dJ/dtheta      = -2 sum_{k in window} e[k] psi[k]               eq. (2)
    theta_{k+1}    = theta_k - gamma R^{-1} dJ/dtheta,  R = 2 sum psi psi^T (+ ridge)

The window defaults to the two constant-velocity scans, where the paper measures the ripple and where the
assumption ``u ~ kc v`` behind ``F_fr`` holds.

What the tuner uses
-------------------
The measured ``y`` (``e = r - y``), the reference it commands and its analytic velocity at the feedforward
instants ``t + Ts/2`` (the compensation is computed from them), and the feedback controller ``C_fb``. Never
the plant, the stage's ripple or cable force, or the force on the plant.

Choosing ``kc``
---------------
``kc`` scales the regressors only; ``theta`` absorbs any scale, so ``kc`` sets the units of ``a_k, b_k``
(not the result). With ``kc`` equal to the scan-phase ``u / v`` -- for paper 2's mass-damper ``P = k/(m s^2 +
b s)`` that is ``b/k``, because at constant velocity the plant input is ``b v / k`` (less the cable force,
which the feedback carries and which is not proportional to ``v``) -- the tuned ``a_k, b_k`` approximate minus
the stage's own ripple coefficients.

Why ``R`` is Gauss-Newton, and where the approximation bites
-----------------------------------------------------------
With ``psi`` exact, ``R = 2 sum psi psi^T`` and ``gamma = 1`` would solve the (linear) problem in one step.
With paper 2's ``psi = (1/C) phi`` the relative error is ``T - 1`` at the ripple frequencies ``k w0 v`` (``T``
the complementary sensitivity, which peaks above 1 below crossover): a full step then overshoots (``theta``
oscillates, as the paper reports for ``gamma0, gamma1``), and the ripple multiplies the compensation too
(``F = u (1 + ripple)``). The default ``gamma = 0.7`` converges monotonically in paper 2's scenario. The
cable force that ``gamma0, gamma1`` stand for is not ``~ v`` and flips sign against ``kc v`` between scan
and return scan, so those two are the least determined. ``ridge`` adds ``ridge * trace(R)/p`` to the
diagonal; it is 0 by default because ``R`` is well conditioned when the window spans more than a magnet
pitch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ift_ros.core.declare import check_declared, setting
from ift_ros.core.emulate.trace import Trace
from ift_ros.core.model.controllers import ControllerParams, RippleCompensation, realise
from ift_ros.core.model.lti import FloatArray, sos_inverse
from ift_ros.core.model.trajectories import JerkProfile
from ift_ros.core.tune.ff_tuning import (
    check_window,
    checked_tracking_error,
    zeros_at_nyquist,
)
from ift_ros.core.tune.linear_tuning import LinearModel, linear_update
from ift_ros.core.tune.tuning import TuningStep, window_mask
from ift_ros.errors import InvalidParameterError


@dataclass(frozen=True)
class RippleSettings:
    """How the ripple-compensation tuner steps; validates itself with :meth:`validated`.

    Attributes
    ----------
    gamma : float
        Step size in ``(0, 1e12]``, dimensionless (Gauss-Newton ``R``).
    window : tuple of str
        Trajectory phases in the cost; ``()`` = the whole trace. Default: the forward and return scans.
    ridge : float
        Levenberg term, ``R + ridge * trace(R)/p * I``, ``>= 0`` (0: none).
    """

    gamma: float = setting(0.7, lo=0.0, hi=1e12, lo_open=True, description="step size (Gauss-Newton R)")
    window: tuple[str, ...] = setting(
        ("scan", "return_scan"), description="trajectory phases in the cost (empty: the whole trace)"
    )
    ridge: float = setting(0.0, lo=0.0, description="Levenberg term: R + ridge trace(R)/p I")

    def validated(self) -> RippleSettings:
        check_window(self.window)
        check_declared(self)
        return self


def ripple_parameter_names(ripple: RippleCompensation) -> tuple[str, ...]:
    """``("a_1", .., "a_n", "b_1", .., "b_n", "gamma0", "gamma1")``, the order of ``theta``."""
    n = len(ripple.a)
    return (
        *(f"a_{k}" for k in range(1, n + 1)),
        *(f"b_{k}" for k in range(1, n + 1)),
        "gamma0",
        "gamma1",
    )


def ripple_sensitivity(params: ControllerParams, trajectory: JerkProfile, t_s: FloatArray) -> FloatArray:
    """Paper 2's approximation ``dy/dtheta ~ (1/C) kc v [sin(k w0 r), cos(k w0 r), 1, r]`` (section IV.A).

    The regressors are evaluated on the reference at the feedforward instants, ``t + Ts/2``, plus half a
    sample per ``(1 + z^-1)`` factor that :func:`~ift_ros.core.model.lti.sos_inverse` drops from ``1/C`` (that
    replacement delays by half a sample; see :mod:`ift_ros.core.tune.ff_tuning`).

    Parameters
    ----------
    params : ControllerParams
        Must carry a :class:`RippleCompensation` (its ``kc``, ``w0`` and number of harmonics).
    trajectory : JerkProfile
    t_s : ndarray, shape (N,)
        Sample times of the experiment (s), from rest at ``t_s[0]``.

    Returns
    -------
    ndarray, shape (2 n + 2, N)
        m per unit of each ``theta`` component.
    """
    import scipy.signal as sig

    if params.ripple is None:
        raise InvalidParameterError("ripple", None, "no ripple compensation is configured")
    sos_c = realise(params).sos
    ahead_s = 0.5 * params.ts_s * (1 + zeros_at_nyquist(sos_c))
    s = trajectory.sample(np.asarray(t_s) + ahead_s)
    phi = params.ripple.basis(s.pos_m, s.vel_m_s)
    return np.asarray(sig.sosfilt(sos_inverse(sos_c), phi, axis=-1))


def ripple_update(
    params: ControllerParams,
    trace: Trace,
    trajectory: JerkProfile,
    settings: RippleSettings,
    *,
    iteration: int = 0,
) -> tuple[TuningStep, ControllerParams]:
    """One iteration of paper 2's ripple tuning: ``theta_{k+1} = theta_k - gamma R^{-1} dJ/dtheta``.

    Parameters
    ----------
    params : ControllerParams
        The controller the experiment ran with; ``theta_k = params.ripple.theta``.
    trace : Trace
        One nominal experiment on ``trajectory`` (N samples covering it).
    trajectory : JerkProfile
        The tuning reference (gives ``r``, ``v`` and the window phases).
    settings : RippleSettings
    iteration : int
        0-based iteration number, recorded in the step.

    Returns
    -------
    step : TuningStep
        ``theta`` (as ``rho``), ``theta_next``, ``J`` on the window (m^2), ``dJ/dtheta``, ``R`` (``hessian``);
        ``extra`` holds the peak ``|e|`` on the window (m) and the cost the linear model predicts (m^2).
    params_next : ControllerParams
        ``params`` with ``theta_next`` applied.

    Raises
    ------
    InvalidParameterError
        No ripple compensation configured, bad settings, an unknown window phase, or a trace that is aborted,
        truncated, non-finite or not on ``trajectory``. Nothing is updated.
    TuningError
        If ``R`` cannot be inverted on the window (e.g. a window shorter than a ripple period).
    """
    s = settings.validated()
    if params.ripple is None:
        raise InvalidParameterError("ripple", None, "no ripple compensation is configured")
    e = checked_tracking_error(trace, trajectory, params)
    mask = window_mask(trace, trajectory, s.window)
    psi = ripple_sensitivity(params, trajectory, trace.t_s)
    # The ridge is relative to trace(R) so it is independent of kc and of the error's scale.
    ridge_abs = 0.0
    if s.ridge > 0.0:
        pm = psi[:, mask]
        ridge_abs = s.ridge * float(np.sum(pm * pm)) * 2.0 / len(params.ripple.theta)

    def theta_of(p: ControllerParams) -> FloatArray:
        assert p.ripple is not None  # with_ripple_theta keeps the compensation
        return p.ripple.theta

    model = LinearModel(
        names=ripple_parameter_names(params.ripple),
        rho=params.ripple.theta,
        psi=psi,
        apply=lambda theta: params.with_ripple_theta(theta.tolist()),
        read=theta_of,
        note="Gauss-Newton step, psi = (1/C) kc v basis(r) (paper 2 section IV.A)",
    )
    return linear_update(
        model, e, mask, gamma=s.gamma, experiment_id=trace.experiment_id, iteration=iteration, ridge_abs=ridge_abs
    )

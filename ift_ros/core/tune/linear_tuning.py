"""The one linear-in-parameters Gauss-Newton update that paper 2's feedforward and ripple tuners share.

Both tuners model the tracking error as linear in their parameters, ``e(rho + d) = e - psi^T d`` with ``psi`` the
estimated ``dy/drho`` (paper 2 eqs. 2-4), minimise ``J = sum e^2`` over a window and step
``rho_{k+1} = rho_k - gamma R^{-1} dJ/drho``. They differ only in ``psi``, in how ``R`` is regularised and in
where the parameters live in :class:`~ift_ros.core.model.controllers.ControllerParams`: that is a
:class:`LinearModel`, and :func:`linear_update` is the rest.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ift_ros.core.model.controllers import ControllerParams
from ift_ros.core.model.lti import BoolArray, FloatArray
from ift_ros.core.tune.tuning import StepOutcome, TuningStep
from ift_ros.errors import TuningError


def gauss_newton_step(
    e: FloatArray,
    psi: FloatArray,
    mask: BoolArray,
    gamma: float,
    *,
    levenberg: float = 0.0,
    ridge_abs: float = 0.0,
    steepest: bool = False,
) -> tuple[float, FloatArray, FloatArray, FloatArray]:
    """Cost, gradient, ``R`` and the step ``-gamma R^{-1} dJ/drho`` over the masked samples.

    Parameters
    ----------
    e : ndarray, shape (N,)
        Tracking error (m).
    psi : ndarray, shape (m, N)
        Estimate of ``dy/drho`` (m per unit of each parameter).
    mask : ndarray of bool, shape (N,)
    gamma : float
        Step size.
    levenberg : float
        ``R + levenberg diag(R)``.
    ridge_abs : float
        ``R + ridge_abs I`` (in m^2 per unit parameter squared).
    steepest : bool
        ``R = I`` instead of Gauss-Newton.

    Returns
    -------
    cost : float
        ``J = sum e^2`` (m^2).
    gradient : ndarray, shape (m,)
        ``dJ/drho = -2 sum e psi`` (eq. 2).
    r_matrix : ndarray, shape (m, m)
        ``R``: ``2 sum psi psi^T (+ levenberg diag)`` or ``I``.
    step : ndarray, shape (m,)

    Raises
    ------
    TuningError
        If ``R`` is singular or too badly conditioned to invert (the window does not excite every parameter).
    """
    em = e[mask]
    pm = psi[:, mask]
    cost = float(em @ em)
    grad = -2.0 * (pm @ em)
    r_mat: FloatArray
    if steepest:
        r_mat = np.eye(len(grad))
    else:
        r_mat = 2.0 * (pm @ pm.T)
        r_mat = r_mat + levenberg * np.diag(np.diag(r_mat)) + ridge_abs * np.eye(len(grad))
        d = np.sqrt(np.diag(r_mat))
        # Conditioning of the scaled R: independent of the parameters' units.
        if not np.all(np.isfinite(r_mat)) or np.any(d <= 0.0) or np.linalg.cond(r_mat / np.outer(d, d)) > 1e10:
            raise TuningError("R = 2 sum psi psi^T is singular: the cost window does not excite every parameter")
    step: FloatArray = np.asarray(-gamma * np.linalg.solve(r_mat, grad), dtype=np.float64)
    if not np.all(np.isfinite(step)):
        raise TuningError("the update is not finite")
    return cost, grad, r_mat, step


@dataclass(frozen=True)
class LinearModel:
    """One tuner's linear error model at the controller its experiment ran with.

    Attributes
    ----------
    names : tuple of str
        The parameters, in the order of ``rho``.
    rho : ndarray, shape (m,)
        Their values in the experiment's controller.
    psi : ndarray, shape (m, N)
        Estimate of ``dy/drho`` over the experiment (m per unit of each parameter).
    apply : callable
        ``rho -> ControllerParams``: the experiment's controller with new values (validated by the core).
    read : callable
        ``ControllerParams -> rho``: the values a controller holds (what the step records as applied).
    note : str
        How ``psi`` is estimated, for the step's note.
    """

    names: tuple[str, ...]
    rho: FloatArray
    psi: FloatArray
    apply: Callable[[FloatArray], ControllerParams]
    read: Callable[[ControllerParams], FloatArray]
    note: str


def linear_update(
    model: LinearModel,
    e: FloatArray,
    mask: BoolArray,
    *,
    gamma: float,
    experiment_id: int,
    iteration: int = 0,
    levenberg: float = 0.0,
    ridge_abs: float = 0.0,
    steepest: bool = False,
) -> tuple[TuningStep, ControllerParams]:
    """One Gauss-Newton iteration of ``model`` on the error ``e`` of one experiment.

    Parameters
    ----------
    model : LinearModel
    e : ndarray, shape (N,)
        The experiment's tracking error ``r - y`` (m), validated by the caller.
    mask : ndarray of bool, shape (N,)
        The cost window.
    gamma, levenberg, ridge_abs, steepest
        As for :func:`gauss_newton_step`.
    experiment_id : int
        The experiment that fed the step.
    iteration : int
        0-based iteration number, recorded in the step.

    Returns
    -------
    step : TuningStep
        ``rho``, ``rho_next``, ``J`` (m^2), ``dJ/drho``, ``R`` (in ``hessian``); ``extra`` holds the peak ``|e|`` on
        the window (m) and the cost the linear model predicts for ``rho_next`` (m^2).
    params_next : ControllerParams
        The controller with ``rho_next``.

    Raises
    ------
    TuningError
        If ``R`` cannot be inverted on the window, or the step is not finite.
    InvalidParameterError
        If ``rho_next`` is not a valid controller.
    """
    cost, grad, r_mat, step = gauss_newton_step(
        e, model.psi, mask, gamma, levenberg=levenberg, ridge_abs=ridge_abs, steepest=steepest
    )
    rho_next = model.rho + step
    # The linear model e(rho + d) = e - psi^T d predicts the next cost (a check on the step, not used by it).
    e_pred = e[mask] - step @ model.psi[:, mask]
    params_next = model.apply(rho_next)
    tuning_step = TuningStep(
        iteration=iteration,
        parameter_names=model.names,
        rho=model.rho,
        rho_next=model.read(params_next),
        cost=cost,
        cost_e=cost,
        gradient=grad,
        hessian=r_mat,
        g_db=float("nan"),
        g_next_db=float("nan"),
        gamma=float(gamma),
        inner_iterations=0,
        accepted=True,
        note=model.note,
        experiment_ids=(int(experiment_id),),
        extra={
            "peak_abs_e_m": float(np.max(np.abs(e[mask]))),
            "predicted_cost": float(e_pred @ e_pred),
        },
        outcome=StepOutcome.ACCEPTED,
    )
    return tuning_step, params_next

"""Iterative tuning of the acceleration/velocity(/jerk/snap) feedforward (paper 2, section II).

The feedforward is paper 2's ``F(s) = rho1 s^2 + rho2 s`` with ``rho = [ff_acc, ff_vel]``
(:attr:`ControllerParams.rho_feedforward`), by default; ``FeedforwardSettings.parameters`` may add the jerk gain
``ff_jerk`` and the snap gain ``ff_snap`` (``F(s) = rho1 s^2 + rho2 s + rho3 s^3 + rho4 s^4``), whose regressors
are ``(y/C)'''`` and ``(y/C)''''`` by the same argument: the error is linear in every feedforward gain. The jerk
gain compensates the loop's delay (``m s^2 e^{s T} = m s^2 + m T s^3 + ...``), the snap gain the modes' compliance
(and the delay's second-order term). One iteration takes the trace of one experiment on the tuning
reference and returns the update::

    J(rho)       = sum_k e[k]^2                                   eq. (1), discrete, m^2
    dJ/drho      = -2 sum_k e[k] psi[k]                           eq. (2)
    psi          = dy/drho ~ [(y/C)'', (y/C)'(, (y/C)''', (y/C)'''')]  paper 2, section II
    rho_{k+1}    = rho_k - gamma R^{-1} dJ/drho                    paper 2's update equation

with ``e = r - y`` the tracking error, ``y`` the *measured* position and ``C`` the feedback controller.

What the tuner uses
-------------------
Only what a real tuner has: the measured ``y`` of the trace, the reference ``r`` it commanded (from the
trajectory, which also gives the cost windows) and the feedback controller ``C_fb`` it applied. Never the
plant, the disturbance realisation or the force on the plant.

Discrete details (why they are what they are)
---------------------------------------------
* ``1/C`` is :func:`~ift_ros.core.model.lti.sos_inverse` of the realised ``C_fb``. It replaces each zero at
  ``z = -1`` by its DC gain, i.e. multiplies the exact inverse by ``(1 + z^-1)/2``: a half-sample *delay* at
  low frequency. The feedforward reads the reference half a sample *ahead* (:mod:`ift_ros.core.tune.feedforward`).
  The derivatives of ``y/C`` are therefore taken ``(1 + n_-1)/2`` samples ahead (one sample for the usual
  ``C_fb`` with one such zero, from the integrator), with central differences (:func:`derivatives_ahead`).
  Without that shift the one-step estimate of ``rho2`` is biased by ~0.3 %; with it ``psi`` at ``rho = 0``
  matches the re-simulated sensitivity to ~2e-5 (relative).
* ``y/C`` is low-passed (zero phase, ``smoothing_hz``) before it is differentiated twice: ``1/C`` is itself a
  differentiator above the loop's roll-off, so the sensor noise in ``psi`` grows like ``f^3`` and, in
  ``R = sum psi psi^T``, shrinks each step (errors in variables: unsmoothed, 1 nm RMS noise makes the first
  step of paper 2's scenario fall 11 % short in ``rho1``, 10 nm 92 %; smoothed, both land within 0.01 %).
  200 Hz is far above the reference's content and the loop's bandwidth; a lower cut-off starts to blur
  ``psi`` at the jerk switches.
* ``R`` defaults to the Gauss-Newton matrix ``R = 2 sum psi psi^T`` (the Hessian of ``J`` when ``psi`` is
  exact), so ``gamma = 1`` is a Newton step. ``R = I`` (``direction="steepest"``) is the plain gradient
  step and needs ``gamma`` of order ``1 / lambda_max(2 sum psi psi^T)``.

Is ``psi = [(y/C)'', (y/C)']`` exact when ``rho != 0``?
-----------------------------------------------------
No. The exact sensitivity is ``psi_true = S P [a_r, v_r]`` with ``S = 1/(1 + P C)``. The paper's derivation
uses ``y = S P C r``, which holds only at ``F = 0``; with feedforward applied ``y = S P (C + F) r`` and so
``(y/C)'' = (1 + F/C) psi_true_acc``: exact at ``rho = 0``, off by ``F/C`` (tens of percent at the reference's
frequencies) elsewhere. That does not move the fixed point: ``e`` is affine in ``rho``
(``e = S r - psi_true^T rho``), and with the true plant inside the model set ``e -> 0`` at the optimum, where
``sum e psi = 0`` for *any* ``psi``. Starting from ``rho = 0`` the first Gauss-Newton step uses the exact
``psi`` and lands next to the optimum (4e-5 / 2e-5 relative in paper 2's scenario, noise-free); later steps
are small and contract by a factor of order ``|F/C|``. That is fast enough (paper 2's scenario is within
0.01 % after two iterations), so the paper's expression is kept rather than an exact ``1/(C + F)`` filter
(which would also need ``F``'s non-causal half-sample differences inverted).

The snap regressor lives where ``|F/C|`` is largest (a snap-limited reference's snap has content up to
``1/tau``), so ``ff_snap`` converges more slowly. Measured on a 20 kg stage with a 640 Hz mode (no noise), from
``ff_acc`` at the fitted mass: ``ff_snap`` reaches 0.99-1.01 of the compliance optimum in 5 iterations with
``tau = 5 ms`` (``s_max = 2e5 m/s^4``), 0.92 in 10 with ``tau = 1 ms`` (``1e6 m/s^4``, about 0.78 of the
remaining gap kept per iteration).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ift_ros.core.declare import check_declared, setting
from ift_ros.core.emulate.trace import Trace
from ift_ros.core.model.controllers import FEEDFORWARD_RHO_NAMES, ControllerParams, feedforward_names, realise
from ift_ros.core.model.lti import FloatArray, sos_inverse
from ift_ros.core.model.trajectories import JerkProfile, SnapProfile
from ift_ros.core.tune.ff_regressor import exact_feedforward_sensitivity
from ift_ros.core.tune.linear_tuning import LinearModel, linear_update
from ift_ros.core.tune.tuning import TuningStep, window_mask
from ift_ros.errors import InvalidParameterError

DIRECTIONS = ("gauss-newton", "steepest")
REGRESSORS = ("paper", "exact")
_REF_TOL_M = 1e-9
"""How far the trace's reference may be from the trajectory's (m) before the trace is refused."""


def check_feedforward_reference(parameters: Sequence[str], trajectory: JerkProfile) -> tuple[str, ...]:
    """The feedforward gains ``parameters`` names (validated), if ``trajectory`` can excite each of them.

    Raises
    ------
    InvalidParameterError
        ``feedforward_parameters``: a bad name, or ``ff_snap`` on a reference without snap.
    """
    names = feedforward_names(parameters)
    if "ff_snap" in names and not (isinstance(trajectory, SnapProfile) and any(trajectory.snaps_m_s4)):
        # A third-order reference's snap is Dirac pulses the feedforward never applies (it reads s_r = 0).
        raise InvalidParameterError(
            "feedforward_parameters", list(names), "ff_snap needs a fourth-order tuning reference (s_max_m_s4)"
        )
    return names


@dataclass(frozen=True)
class FeedforwardSettings:
    """How the feedforward tuner steps; validates itself with :meth:`validated`.

    Attributes
    ----------
    gamma : float
        Step size in ``(0, 1e12]``: dimensionless with the Gauss-Newton ``R``, (unit of rho)^2 / m^2 for
        ``R = I``.
    window : tuple of str
        Trajectory phases whose samples enter the cost; ``()`` = the whole trace.
    direction : {"gauss-newton", "steepest"}
        ``R = 2 sum psi psi^T`` (default) or ``R = I``.
    smoothing_hz : float
        Corner (Hz) of a zero-phase 4th-order Butterworth low-pass applied to ``y/C`` before it is
        differentiated; 0 turns it off. Differentiating twice after ``1/C`` (itself a differentiator above the
        loop's roll-off) amplifies sensor noise roughly as ``f^3``: even 1 nm RMS noise then inflates
        ``sum psi psi^T`` and shrinks each step (errors in variables). The true ``psi = S P [a_r, v_r]`` lives
        below a few tens of Hz for jerk-limited references, so 200 Hz leaves it intact.
    levenberg : float
        Ridge ``lambda``: ``R + lambda diag(R)`` (Gauss-Newton only), ``>= 0``. Not needed for paper 2's
        scenarios (``R`` is well conditioned on a scan-and-return), so 0 by default.
    parameters : tuple of str
        The feedforward gains tuned, by name (:func:`~ift_ros.core.model.controllers.feedforward_names`):
        paper 2's ``ff_acc, ff_vel`` by default; ``ff_jerk`` for a loop with delay; ``ff_snap`` needs a
        fourth-order tuning reference (a third-order one has no snap to excite it, and ``R`` is then singular).
    regressor : {"paper", "exact"}
        ``psi`` as paper 2 has it, ``(y/C)^(n)`` (:func:`feedforward_sensitivity`, exact without feedforward), or
        ``s^n y / (C + F)``, exact with the feedforward applied
        (:func:`~ift_ros.core.tune.ff_regressor.exact_feedforward_sensitivity`).
    """

    gamma: float = setting(
        1.0, lo=0.0, hi=1e12, lo_open=True, description="step size (dimensionless with the Gauss-Newton R)"
    )
    window: tuple[str, ...] = setting((), description="trajectory phases whose samples enter the cost (empty: all)")
    direction: str = setting("gauss-newton", choices=DIRECTIONS, description="step direction")
    smoothing_hz: float = setting(
        200.0, unit="Hz", lo=0.0, description="zero-phase low-pass of y/C before it is differentiated (0: off)"
    )
    levenberg: float = setting(0.0, lo=0.0, description="Levenberg ridge lambda: R + lambda diag(R)")
    parameters: tuple[str, ...] = setting(
        FEEDFORWARD_RHO_NAMES,
        request="feedforward_parameters",
        description="feedforward rho by name (ff_acc, ff_vel, ff_jerk, ff_snap)",
    )
    regressor: str = setting(
        "paper", choices=REGRESSORS, description="psi: paper 2's (y/C)^(n), or s^n y / (C + F), exact with F applied"
    )

    def validated(self) -> FeedforwardSettings:
        check_window(self.window)
        feedforward_names(self.parameters)
        check_declared(self)
        return self


# -- shared helpers (also used by ripple_tuning) --------------------------------------------------------
def check_window(window: tuple[str, ...]) -> None:
    """Raise :class:`InvalidParameterError` unless ``window`` is a tuple of non-empty phase names."""
    if not isinstance(window, tuple) or not all(isinstance(w, str) and w for w in window):
        raise InvalidParameterError("window", window, "must be a tuple of trajectory phase names")


def smooth(x: FloatArray, f_hz: float, ts_s: float) -> FloatArray:
    """Zero-phase 4th-order Butterworth low-pass at ``f_hz`` along the last axis (``f_hz = 0``: unchanged).

    The record is extended before filtering so the filter's edge transients fall outside it: at the start by
    its first value (every experiment starts at rest), at the end by the cubic least-squares fit of its last
    ``2 / (f_hz ts)`` samples (an experiment may end before the loop has settled, and an odd or even
    reflection would then flip the sign of the second derivative there; a quadratic fit misses its slope).

    Parameters
    ----------
    x : ndarray, shape (N,)
        Samples, any unit.
    f_hz : float
        Corner frequency in Hz, in ``[0, 1/(2 ts))``.
    ts_s : float
        Sample time in s.
    """
    import scipy.signal as sig

    x = np.asarray(x, dtype=float)
    if f_hz == 0.0:
        return x
    nyq = 0.5 / ts_s
    if not f_hz < nyq:
        raise InvalidParameterError("smoothing_hz", f_hz, f"must be below Nyquist ({nyq:g} Hz)")
    n = x.shape[-1]
    pad = math.ceil(2.0 / (f_hz * ts_s))
    fit = max(4, min(n, pad))
    tail = np.arange(fit, dtype=float)
    coef = np.polyfit(tail, x[n - fit :], 3)
    ext = np.polyval(coef, np.arange(fit, fit + pad, dtype=float))
    xe = np.concatenate([np.full(pad, x[0]), x, ext])
    sos = sig.butter(4, f_hz, btype="lowpass", fs=1.0 / ts_s, output="sos")
    return np.asarray(sig.sosfiltfilt(sos, xe, padlen=0)[pad : pad + n])


def checked_tracking_error(trace: Trace, trajectory: JerkProfile, params: ControllerParams) -> FloatArray:
    """Validate a tuning trace against what the tuner commanded and return ``e = r - y`` (m), shape (N,).

    Raises
    ------
    InvalidParameterError
        If the trace was aborted, is not on the tuning reference, is truncated, has signals of different
        lengths or non-finite samples, used an auxiliary input, or its sample time is not the controller's.
    """
    n = len(trace)
    if not trace.ok:
        raise InvalidParameterError("trace.status", trace.status, f"must be 'ok' ({trace.message})")
    for name in ("t_s", "r_m", "y_m", "e_m", "u_aux_m"):
        arr = np.asarray(getattr(trace, name))
        if arr.shape != (n,):
            raise InvalidParameterError(f"trace.{name}", f"shape {arr.shape}", f"must have shape ({n},)")
        if not np.all(np.isfinite(arr)):
            raise InvalidParameterError(f"trace.{name}", "non-finite", "every sample must be finite")
    if abs(trace.ts_s - params.ts_s) > 1e-15:
        raise InvalidParameterError("trace.ts_s", trace.ts_s, f"must equal the controller's {params.ts_s}")
    if n < 8 or trace.t_s[-1] + 0.5 * trace.ts_s < trajectory.duration_s:
        raise InvalidParameterError(
            "trace", f"{n} samples", f"must cover the whole trajectory ({trajectory.duration_s:g} s)"
        )
    if np.any(trace.u_aux_m != 0.0):
        raise InvalidParameterError("trace.u_aux_m", "non-zero", "tuning needs a nominal experiment")
    r = trajectory.sample(trace.t_s).pos_m
    dev = float(np.max(np.abs(r - trace.r_m)))
    if dev > _REF_TOL_M:
        raise InvalidParameterError("trace.r_m", f"max deviation {dev:g} m", "must be the tuning trajectory")
    return np.asarray(r - trace.y_m)


def zeros_at_nyquist(sos: FloatArray) -> int:
    """How many ``(1 + z^-1)`` factors :func:`~ift_ros.core.model.lti.sos_inverse` replaces by their DC gain.

    Each replacement multiplies the exact ``1/C`` by ``(1 + z^-1)/2 = exp(-j w Ts/2) cos(w Ts/2)``, i.e.
    delays the filtered signal by half a sample at low frequency; the tuners undo that delay.
    """
    n = 0
    for row in np.atleast_2d(sos):
        b = np.trim_zeros(row[:3], "b")
        if len(b) > 1:
            n += int(np.sum(np.abs(np.roots(b) + 1.0) < 1e-6))
    return n


def _window_ahead(
    x: FloatArray, half_samples: int, *, reach: int
) -> tuple[int, int, bool, Callable[[int], FloatArray]]:
    """What the differences of :func:`derivatives_ahead` (``reach`` 1) and :func:`higher_derivatives_ahead`
    (``reach`` 2) share: ``N``, ``j`` and whether ``half_samples = 2 j + 1``, and ``at(offset)``, the samples
    ``x[k + offset]`` (``offset >= -reach``; at rest before ``k = 0``: earlier samples are ``x[0]``) for every ``k``
    whose differences lie inside the record.

    Raises
    ------
    InvalidParameterError
        Fewer than ``j + 2 reach + 2`` samples, or ``half_samples < 0``.
    """
    x = np.asarray(x, dtype=float)
    n = x.shape[-1]
    j, odd = divmod(int(half_samples), 2)
    need = j + 2 * reach + 2
    if half_samples < 0 or n < need:
        raise InvalidParameterError("x", f"{n} samples", f"needs at least {need} samples, half_samples >= 0")
    xp = np.concatenate([np.repeat(x[..., :1], reach, axis=-1), x], axis=-1)  # xp[i] = x[i - reach]
    rows = n - (j + reach + 1 if odd else j + reach)

    def at(offset: int) -> FloatArray:
        return xp[..., offset + reach : offset + reach + rows]

    return n, j, bool(odd), at


def _held(v: FloatArray, n: int) -> FloatArray:
    """``v`` padded to ``n`` samples by holding its last value: the derivative is held, not the signal (a held
    signal would put a kink, i.e. a spike in the next derivative, at the end)."""
    pad = [(0, 0)] * (v.ndim - 1) + [(0, n - v.shape[-1])]
    return np.pad(v, pad, mode="edge")


def derivatives_ahead(x: FloatArray, ts_s: float, half_samples: int) -> tuple[FloatArray, FloatArray]:
    """First and second derivative of samples ``x`` at ``t_k + half_samples ts/2`` (non-causal differences).

    Central differences about sample ``k + j`` when ``half_samples = 2 j``; the two-point first difference and
    the mean of the second differences at ``k + j`` and ``k + j + 1`` when ``half_samples = 2 j + 1``. All are
    second-order accurate in ``ts``.

    Parameters
    ----------
    x : ndarray, shape (..., N)
        Samples at ``t_k``, ``N >= half_samples + 4``; where a difference would need samples beyond the
        record, the nearest computable derivative is held.
    ts_s : float
        Sample time in s.
    half_samples : int
        How far ahead, in half samples, ``>= 0``.

    Returns
    -------
    d1, d2 : ndarray, shape (..., N)
        In units of ``x`` per s and per s^2.
    """
    n, j, odd, at = _window_ahead(x, half_samples, reach=1)
    if odd:
        d1v = (at(j + 1) - at(j)) / ts_s
        d2v = (at(j + 2) - at(j + 1) - at(j) + at(j - 1)) / (2.0 * ts_s**2)
    else:
        d1v = (at(j + 1) - at(j - 1)) / (2.0 * ts_s)
        d2v = (at(j + 1) - 2.0 * at(j) + at(j - 1)) / ts_s**2
    return _held(d1v, n), _held(d2v, n)


def higher_derivatives_ahead(x: FloatArray, ts_s: float, half_samples: int) -> tuple[FloatArray, FloatArray]:
    """Third and fourth derivative of samples ``x`` at ``t_k + half_samples ts/2`` (non-causal differences).

    Central differences about sample ``k + j`` when ``half_samples = 2 j``
    (``(x[+2] - 2 x[+1] + 2 x[-1] - x[-2]) / 2 ts^3`` and ``(x[+2] - 4 x[+1] + 6 x[0] - 4 x[-1] + x[-2]) / ts^4``);
    about ``k + j + 1/2`` when ``half_samples = 2 j + 1`` (the four-point third difference, and the mean of the
    fourth differences at ``k + j`` and ``k + j + 1``). All are second-order accurate in ``ts``, like
    :func:`derivatives_ahead`.

    Parameters
    ----------
    x : ndarray, shape (..., N)
        Samples at ``t_k``, at rest before ``k = 0`` (samples before it are taken as ``x[0]``),
        ``N >= half_samples + 6``; where a difference would need samples beyond the record, the nearest
        computable derivative is held.
    ts_s : float
        Sample time in s.
    half_samples : int
        How far ahead, in half samples, ``>= 0``.

    Returns
    -------
    d3, d4 : ndarray, shape (..., N)
        In units of ``x`` per s^3 and per s^4.
    """
    n, j, odd, at = _window_ahead(x, half_samples, reach=2)
    if odd:
        d3v = (at(j + 2) - 3.0 * at(j + 1) + 3.0 * at(j) - at(j - 1)) / ts_s**3
        d4v = (at(j + 3) - 3.0 * at(j + 2) + 2.0 * at(j + 1) + 2.0 * at(j) - 3.0 * at(j - 1) + at(j - 2)) / (
            2.0 * ts_s**4
        )
    else:
        d3v = (at(j + 2) - 2.0 * at(j + 1) + 2.0 * at(j - 1) - at(j - 2)) / (2.0 * ts_s**3)
        d4v = (at(j + 2) - 4.0 * at(j + 1) + 6.0 * at(j) - 4.0 * at(j - 1) + at(j - 2)) / ts_s**4
    return _held(d3v, n), _held(d4v, n)


# -- feedforward -------------------------------------------------------------------------------------------
def feedforward_sensitivity(
    params: ControllerParams,
    y_m: FloatArray,
    *,
    smoothing_hz: float = 0.0,
    names: tuple[str, ...] = FEEDFORWARD_RHO_NAMES,
) -> FloatArray:
    """Paper 2's estimate of ``dy/drho`` for the feedforward gains ``names`` (section II): ``(y/C)''`` for
    ``ff_acc``, ``(y/C)'`` for ``ff_vel``, ``(y/C)'''`` for ``ff_jerk``, ``(y/C)''''`` for ``ff_snap``.

    ``y/C = S P r`` when the experiment ran without feedforward, and each gain's regressor is ``S P`` times its
    reference signal (``a_r = r''``, ``v_r = r'``, ``j_r = r'''``, ``s_r = r''''``), hence the derivatives, all read
    at the feedforward instants. The third and fourth derivatives are taken with the same smoothing and look-ahead
    as the others
    (:func:`higher_derivatives_ahead`).

    Parameters
    ----------
    params : ControllerParams
        The controller the experiment ran with (its ``C_fb``).
    y_m : ndarray, shape (N,)
        Measured position (m), from rest at ``k = 0``.
    smoothing_hz : float
        Zero-phase low-pass of ``y/C`` before differentiation (0 = none), see :class:`FeedforwardSettings`.
    names : tuple of str
        The gains, by name (:func:`~ift_ros.core.model.controllers.feedforward_names`); paper 2's two by default.

    Returns
    -------
    ndarray, shape (len(names), N)
        One row per name, in m per (N s^2/m), m per (N s/m), m per (N s^3/m) and m per (N s^4/m).
    """
    import scipy.signal as sig

    keys = feedforward_names(names)
    sos_c = realise(params).sos
    x = smooth(sig.sosfilt(sos_inverse(sos_c), y_m), smoothing_hz, params.ts_s)  # y/C
    # 1 half sample for the feedforward's t + Ts/2, 1 per (1 + z^-1) that sos_inverse dropped (its delay).
    ahead = 1 + zeros_at_nyquist(sos_c)
    d1, d2 = derivatives_ahead(x, params.ts_s, ahead)
    rows = {"ff_acc": d2, "ff_vel": d1}
    if "ff_jerk" in keys or "ff_snap" in keys:
        # From the smoothed y/C like the others. Smoothing the 4th difference instead is the same filter in exact
        # arithmetic, but the noise differenced four times dwarfs the content and rounding swamps it: with 0.3 nm
        # RMS sensor noise the tuned ff_snap stalled below 10 % of its optimum for four iterations. Measured
        # on a 20 kg stage with a 640 Hz mode, noise-free at 200 Hz: 2-5 % relative error in (y/C)'''' inside the
        # record (the low-pass blurs the snap's kHz content) and 19 % overall, from the record's last
        # 1/smoothing_hz s, where smooth()'s end extension sets its 4th derivative.
        rows["ff_jerk"], rows["ff_snap"] = higher_derivatives_ahead(x, params.ts_s, ahead)
    return np.vstack([rows[k] for k in keys])


def feedforward_update(
    params: ControllerParams,
    trace: Trace,
    trajectory: JerkProfile,
    settings: FeedforwardSettings,
    *,
    iteration: int = 0,
) -> tuple[TuningStep, ControllerParams]:
    """One iteration of paper 2's feedforward tuning: ``rho_{k+1} = rho_k - gamma R^{-1} dJ/drho``.

    Parameters
    ----------
    params : ControllerParams
        The controller the experiment ran with; ``rho_k`` its gains ``settings.parameters``.
    trace : Trace
        One nominal experiment on ``trajectory`` (N samples covering it).
    trajectory : JerkProfile
        The tuning reference (gives ``r`` and the cost-window phases).
    settings : FeedforwardSettings
    iteration : int
        0-based iteration number, recorded in the step.

    Returns
    -------
    step : TuningStep
        ``rho``, ``rho_next``, ``J`` (m^2), ``dJ/drho``, ``R`` (in ``hessian``); ``extra`` holds the peak
        ``|e|`` on the window (m) and the cost predicted for ``rho_next`` by the linear model (m^2).
    params_next : ControllerParams
        ``params`` with ``rho_next`` applied.

    Raises
    ------
    InvalidParameterError
        Bad settings, an unknown window phase, ``ff_snap`` tuned on a reference without snap, or a trace that is
        aborted, truncated, non-finite or not on ``trajectory``. Nothing is updated.
    TuningError
        If ``R`` cannot be inverted on the window.
    """
    s = settings.validated()
    names = check_feedforward_reference(s.parameters, trajectory)
    e = checked_tracking_error(trace, trajectory, params)
    mask = window_mask(trace, trajectory, s.window)
    symbols = {"ff_acc": "(y/C)''", "ff_vel": "(y/C)'", "ff_jerk": "(y/C)'''", "ff_snap": "(y/C)''''"}
    model = LinearModel(
        names=names,
        rho=params.feedforward_vector(names),
        psi=(exact_feedforward_sensitivity if s.regressor == "exact" else feedforward_sensitivity)(
            params, np.asarray(trace.y_m), smoothing_hz=s.smoothing_hz, names=names
        ),
        apply=lambda rho: params.with_feedforward_vector(names, rho.tolist()),
        read=lambda p: p.feedforward_vector(names),
        note=f"{s.direction} step, psi = [{', '.join(symbols[n] for n in names)}]"
        + (" / (1 + F/C), exact with F applied" if s.regressor == "exact" else " (paper 2 section II)"),
    )
    return linear_update(
        model,
        e,
        mask,
        gamma=s.gamma,
        experiment_id=trace.experiment_id,
        iteration=iteration,
        levenberg=s.levenberg,
        steepest=s.direction == "steepest",
    )

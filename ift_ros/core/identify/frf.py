"""Non-parametric frequency-response identification: the "measured FRF" of paper 1 section 2.4.

The stage is identified in closed loop, as on a real machine: at standstill an excitation ``d`` is injected at
the error summation (``u_aux = d``). Because the plant's input ``u`` and output ``y`` are both correlated with the
loop's own noise, the ordinary H1 estimate ``S_uy / S_uu`` is biased in closed loop; the estimator here uses the
known excitation as instrument (the "indirect" or three-point estimate)::

    P(jw) = S_dy(w) / S_du(w)

which is unbiased for noise uncorrelated with ``d``. Spectra are Welch averages (scipy.signal.csd, Hann window).
Coherence ``|S_dy|^2 / (S_dd S_yy)`` says where the estimate can be trusted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ift_ros.core.emulate.trace import Trace
from ift_ros.core.identify.output_noise import OutputNoise, estimate_output_noise, noise_frequencies
from ift_ros.core.model.lti import ComplexArray, FloatArray
from ift_ros.errors import FrfError, InvalidParameterError

MIN_FRF_POINTS = 8


@dataclass(frozen=True)
class FrequencyResponse:
    """Frequency-response data of a SISO system.

    Attributes
    ----------
    f_hz : ndarray, shape (M,)
        Strictly increasing frequencies in Hz.
    response : ndarray of complex, shape (M,)
        The response at ``f_hz`` (for a plant FRF: m/N).
    coherence : ndarray, shape (M,)
        Coherence in [0, 1]; ones when unknown.
    method, quantity : str
        How it was obtained and what it is (e.g. ``"plant m/N"``).
    experiment_id : int
    noise : OutputNoise or None
        The output's noise in the experiment the FRF was estimated from, the part the excitation does not explain
        (:func:`~ift_ros.core.identify.output_noise.estimate_output_noise`); None when unknown.
    """

    f_hz: FloatArray
    response: ComplexArray
    coherence: FloatArray
    method: str = "closed-loop indirect S_dy/S_du (Welch)"
    quantity: str = "plant m/N"
    experiment_id: int = 0
    noise: OutputNoise | None = None

    def __post_init__(self) -> None:
        f, h, c = self.f_hz, self.response, self.coherence
        if f.ndim != 1 or f.shape != h.shape or f.shape != c.shape:
            raise FrfError(
                f"f_hz, response and coherence must be 1-D of one length, got {f.shape}, {h.shape}, {c.shape}"
            )
        if f.size < MIN_FRF_POINTS:
            raise FrfError(f"an FRF needs at least {MIN_FRF_POINTS} points, got {f.size}")
        if not (np.all(np.isfinite(f)) and np.all(np.isfinite(h)) and np.all(np.isfinite(c))):
            raise FrfError("FRF data must be finite")
        if np.any(np.diff(f) <= 0.0) or f[0] <= 0.0:
            raise FrfError("f_hz must be positive and strictly increasing")

    def band(self, f_lo_hz: float, f_hi_hz: float) -> FrequencyResponse:
        """The points with ``f_lo_hz <= f <= f_hi_hz``."""
        m = (self.f_hz >= f_lo_hz) & (self.f_hz <= f_hi_hz)
        return FrequencyResponse(
            self.f_hz[m],
            self.response[m],
            self.coherence[m],
            self.method,
            self.quantity,
            self.experiment_id,
            self.noise,
        )

    @property
    def magnitude_db(self) -> FloatArray:
        return np.asarray(20.0 * np.log10(np.abs(self.response)))

    @property
    def phase_deg(self) -> FloatArray:
        return np.asarray(np.degrees(np.unwrap(np.angle(self.response))))


def check_excitation(*, rms_m: float, f_max_hz: float, ts_s: float) -> None:
    """Refuse numbers :func:`excitation` cannot make a signal of: ``rms_m`` (m) finite and > 0, ``f_max_hz`` in
    (0, Nyquist) (a Butterworth band edge of 0 Hz or below is undefined).

    Raises
    ------
    InvalidParameterError
        Naming the number and its range.
    """
    if not rms_m > 0.0 or not np.isfinite(rms_m):
        raise InvalidParameterError("amplitude_m", rms_m, "must be finite and > 0")
    if not 0.0 < f_max_hz < 0.5 / ts_s:
        raise InvalidParameterError("f_max_hz", f_max_hz, f"must lie in (0, {0.5 / ts_s:g}) Hz")


def excitation(n: int, *, rms_m: float, f_max_hz: float, seed: int, ts_s: float) -> FloatArray:
    """Band-limited Gaussian excitation for identification, shape (n,), RMS ``rms_m`` (m).

    Parameters
    ----------
    f_max_hz : float
        Upper band edge (8th-order Butterworth), below Nyquist.
    """
    import scipy.signal as sig

    check_excitation(rms_m=rms_m, f_max_hz=f_max_hz, ts_s=ts_s)
    rng = np.random.default_rng([int(seed), 0xF4F])
    w = rng.standard_normal(n)
    if f_max_hz < 0.49 / ts_s:
        w = sig.sosfilt(sig.butter(8, f_max_hz, fs=1.0 / ts_s, output="sos"), w)
    return np.asarray(rms_m * w / np.std(w))


def identification_excitation(
    experiment_id: int, *, duration_s: float, rms_m: float, f_max_hz: float, ts_s: float
) -> FloatArray:
    """The excitation of FRF experiment ``experiment_id``: :func:`excitation` over ``duration_s`` (s) at ``ts_s``,
    seeded by the experiment id, shape (round(duration_s / ts_s) + 1,). Whoever runs the experiment (the offline
    rig, the stage) and whoever estimates from it (the orchestrator) make the same signal from these numbers.
    """
    if not (math.isfinite(duration_s) and duration_s > 0.0):
        raise InvalidParameterError("duration_s", duration_s, "must be finite and > 0 for an excitation")
    n = round(duration_s / ts_s) + 1
    return excitation(n, rms_m=rms_m, f_max_hz=f_max_hz, seed=experiment_id, ts_s=ts_s)


def estimate_plant_frf(
    trace: Trace,
    *,
    resolution_hz: float = 2.0,
    f_min_hz: float = 1.0,
    f_max_hz: float | None = None,
    settle_s: float = 0.1,
) -> FrequencyResponse:
    """Estimate ``P(jw)`` (m/N) from a closed-loop excitation experiment.

    Parameters
    ----------
    trace : Trace
        An experiment at standstill with the excitation in ``u_aux_m``; the commanded force is
        ``u_fb_n + u_ff_n`` and the measured output ``y_m``.
    resolution_hz : float
        Welch segment length is ``1 / (resolution_hz ts)`` samples.
    settle_s : float
        Initial part discarded (loop transient).
    f_min_hz : float
        Lowest frequency kept; never below ``3 resolution_hz``: the Hann window's main lobe spans two bins, so the
        first bins mix with the removed mean (DC) and are biased.

    Raises
    ------
    FrfError
        If the trace is too short for the resolution or carries no excitation.
    """
    return estimate_plant_frf_from_signals(
        trace.u_aux_m,
        trace.u_fb_n + trace.u_ff_n,
        trace.y_m,
        ts_s=trace.ts_s,
        experiment_id=trace.experiment_id,
        resolution_hz=resolution_hz,
        f_min_hz=f_min_hz,
        f_max_hz=f_max_hz,
        settle_s=settle_s,
    )


def estimate_plant_frf_from_signals(
    d_m: FloatArray,
    u_n: FloatArray,
    y_m: FloatArray,
    *,
    ts_s: float,
    experiment_id: int = 0,
    resolution_hz: float = 2.0,
    f_min_hz: float = 1.0,
    f_max_hz: float | None = None,
    settle_s: float = 0.1,
) -> FrequencyResponse:
    """:func:`estimate_plant_frf` from the three signals it uses, shape (N,) each: the excitation ``d_m`` (m),
    the commanded force ``u_n`` (feedback plus feedforward, N) and the measured output ``y_m`` (m), sampled
    every ``ts_s`` seconds (for a caller that has only these, such as the orchestrator). The estimate carries the
    output's noise (:attr:`FrequencyResponse.noise`) when the record is long enough for it."""
    import scipy.signal as sig

    ts = ts_s
    k0 = round(settle_s / ts)
    d = np.asarray(d_m)[k0:]
    u = np.asarray(u_n)[k0:]
    y = np.asarray(y_m)[k0:]
    nper = round(1.0 / (resolution_hz * ts))
    if len(d) < 4 * nper:
        raise FrfError(f"trace too short: {len(d)} samples after settling, need >= {4 * nper} for {resolution_hz} Hz")
    if not np.any(d):
        raise FrfError("the trace carries no excitation (u_aux_m is zero)")
    fs = 1.0 / ts
    f, s_du = sig.csd(d, u, fs=fs, nperseg=nper, window="hann", detrend="constant")
    _, s_dy = sig.csd(d, y, fs=fs, nperseg=nper, window="hann", detrend="constant")
    _, coh = sig.coherence(d, y, fs=fs, nperseg=nper, window="hann", detrend="constant")
    f_hi = f_max_hz if f_max_hz is not None else 0.45 * fs
    m = (f >= max(f_min_hz, 3.0 * resolution_hz)) & (f <= f_hi)
    f_frf = np.asarray(f[m])
    try:
        noise = estimate_output_noise(d, y, ts_s=ts, f_hz=noise_frequencies(f_frf))
    except FrfError:
        noise = None  # a record too short for the local polynomial method's neighbourhoods
    return FrequencyResponse(
        f_frf, np.asarray(s_dy[m] / s_du[m]), np.asarray(coh[m]), experiment_id=experiment_id, noise=noise
    )

"""The figures of a campaign report, one function per figure; each saves a PNG and returns its path.

This is the only module of the package that imports matplotlib, and it does so lazily inside the plotting
functions, with the non-interactive Agg backend. The numbers a figure shows come from small pure functions
(:func:`sensitivity_curves`, :func:`cumulative_psd`) so tests can check them without drawing.

=================  ==========================================================  ============================
figure             what it shows                                               papers
=================  ==========================================================  ============================
``parameters``     tuned parameters per iteration, one panel each              P1 Fig. 5, P2 Figs. 5, 9, 13
``cost``           data cost per iteration and of the final experiment         P2 Figs. 4, 7, 15
``sensitivity``    ``|S|`` before/after on the measured FRF with ``S_b``       P1 Fig. 6
``controller``     ``|C|`` before/after, the tuned notches marked (when the    P1 eq. (30)
                   feedback rho holds filter parameters)
``error``          error before/after and its cumulative PSD                   P1 Fig. 7, P2 Figs. 6, 8, 14
``frf``            the measured plant FRF with coherence                       P1 Fig. 4
``autotune``       the FRF with its rigid-body line, resonances and notches;   autotune
                   ``|S|`` of the start, placed and final sets against ``S_b``
=================  ==========================================================  ============================

The robustness study's page (:mod:`ift_ros.report.study`) has two more: histograms of the improvement and of the
true ``max |S|`` of every applied controller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.signal as sig

from ift_ros.core.model.controllers import realise
from ift_ros.core.model.lti import FloatArray
from ift_ros.core.tune.ift import sensitivity_db
from ift_ros.core.tune.modes import CampaignMode
from ift_ros.errors import InvalidParameterError
from ift_ros.report.record import CampaignRecord, parameter_unit

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from ift_ros.core.emulate.trace import Trace
    from ift_ros.core.study.study import StudyResult

FIGURES = ("parameters", "cost", "sensitivity", "controller", "error", "frf")
"""Every figure a report can hold, in the order the page shows them."""
DPI = 110
LENGTH_UNITS = ((1e-9, "nm"), (1e-6, "µm"), (1e-3, "mm"), (1.0, "m"))
"""Display units for errors (scale in m, name); the largest with a peak of at least 1 is used."""
TIMES = "\u00d7"  # the multiplication sign (ruff flags it as ambiguous in literals)
COHERENCE_TRUSTED = 0.5
"""Coherence from which FRF points set the axis scales of the FRF figure."""
ZOOM_DB = 6.0
"""The sensitivity figure's zoom shows |S| within this many dB below the bound."""
_BEFORE, _AFTER = "C0", "C1"


# -- numbers the figures show ------------------------------------------------------------------------------
@dataclass(frozen=True)
class SensitivityCurves:
    """``|S|`` of the initial and final controllers on the measured FRF, with the bound (all dB).

    Attributes
    ----------
    f_hz : ndarray, shape (M,)
        The FRF's frequencies (Hz).
    before_db, after_db : ndarray, shape (M,)
        ``20 log10 |1 / (1 + C(e^{jwT}) P_frf)|`` for ``initial`` and ``final`` (paper 1 eq. 4).
    sb_db : ndarray, shape (M,)
        ``S_b``; ``sb_db + epsilon_db`` is the tolerated limit.
    epsilon_db : float
    """

    f_hz: FloatArray
    before_db: FloatArray
    after_db: FloatArray
    sb_db: FloatArray
    epsilon_db: float


def sensitivity_curves(record: CampaignRecord) -> SensitivityCurves:
    """The curves of the ``sensitivity`` figure.

    Raises
    ------
    InvalidParameterError
        If the record holds no FRF (feedforward and ripple campaigns measure none).
    """
    frf = record.frf
    if frf is None:
        raise InvalidParameterError("frf", None, "the |S| figure needs a measured FRF (feedback mode)")
    return SensitivityCurves(
        f_hz=frf.f_hz,
        before_db=sensitivity_db(record.initial, frf),
        after_db=sensitivity_db(record.final, frf),
        sb_db=record.sb_db_curve.at(frf.f_hz),
        epsilon_db=record.epsilon_db,
    )


@dataclass(frozen=True)
class CumulativePsd:
    """Cumulative power spectral density ``int_0^f Phi(f') df'`` of a signal.

    Attributes
    ----------
    f_hz : ndarray, shape (K,)
        Frequencies from 0 to Nyquist (Hz).
    cumulative : ndarray, shape (K,)
        In the signal's unit squared; ``cumulative[-1]`` is the signal's variance.
    """

    f_hz: FloatArray
    cumulative: FloatArray

    @property
    def variance(self) -> float:
        return float(self.cumulative[-1])


def cumulative_psd(x: FloatArray, fs_hz: float, *, nperseg: int | None = None, window: str = "boxcar") -> CumulativePsd:
    """Cumulative integral over frequency of the one-sided PSD of ``x`` (``scipy.signal.welch``).

    Parameters
    ----------
    x : ndarray, shape (N,)
        The signal, e.g. an error in m.
    fs_hz : float
        Sample rate (Hz).
    nperseg : int, optional
        Welch segment length; default ``N``: one segment, whose rectangle-rule integral equals the variance
        of ``x`` exactly (Parseval). Shorter segments average (smoother, coarser) and give the variance
        approximately.
    window : str
        Welch window; ``"boxcar"`` with one segment keeps the exact variance.

    Returns
    -------
    CumulativePsd
        ``cumsum(Phi) df``, in the unit of ``x`` squared.
    """
    xs = np.asarray(x, dtype=float)
    if xs.ndim != 1 or xs.size < 4:
        raise InvalidParameterError("x", xs.shape, "needs a 1-D signal of at least 4 samples")
    if not math.isfinite(fs_hz) or fs_hz <= 0.0:
        raise InvalidParameterError("fs_hz", fs_hz, "must be finite and > 0")
    n = xs.size if nperseg is None else min(int(nperseg), xs.size)
    f, p = sig.welch(xs, fs=fs_hz, window=window, nperseg=n, detrend="constant", scaling="density")
    return CumulativePsd(np.asarray(f), np.asarray(np.cumsum(p) * (f[1] - f[0])))


def length_unit(peak_m: float) -> tuple[float, str]:
    """``(scale_m, name)`` of the :data:`LENGTH_UNITS` entry to show a length whose peak is ``peak_m``."""
    chosen = LENGTH_UNITS[0]
    for scale, name in LENGTH_UNITS:
        if abs(peak_m) >= scale:
            chosen = (scale, name)
    return chosen


# -- matplotlib plumbing ----------------------------------------------------------------------------------
def _new_figure(width_in: float, height_in: float) -> Figure:
    """A figure not registered with pyplot (no global state, freed when dropped), on the Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    return Figure(figsize=(width_in, height_in), layout="constrained")


def _save(fig: Figure, path: str | Path, dpi: int) -> Path:
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, format="png", dpi=dpi)
    return out


def _grid(ax: Axes) -> None:
    """The major and minor grid every figure's axes use."""
    ax.grid(True, which="major", alpha=0.3)
    ax.grid(True, which="minor", alpha=0.1)


def _integer_x(ax: Axes) -> None:
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(integer=True))


def _exp3(values: FloatArray) -> int:
    """Power of 1000 to divide ``values`` by so the tick labels stay short (0 for values in [0.01, 1000))."""
    peak = float(np.max(np.abs(values), initial=0.0))
    if peak == 0.0 or not math.isfinite(peak) or 1e-2 <= peak < 1e3:
        return 0
    return 3 * math.floor(math.log10(peak) / 3.0)


def _superscript(n: int) -> str:
    return str(n).translate(str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹"))


def _axis_label(name: str, unit: str, exp: int) -> str:
    factor = f"{TIMES}10{_superscript(exp)}" if exp else ""
    u = "" if unit == "-" else unit
    inner = " ".join(x for x in (factor, u) if x)
    return f"{name} ({inner})" if inner else f"{name} (-)"


def _sparse_log_label(v: float, _pos: int | None = None) -> str:
    """Tick label for a log axis spanning about a decade: ``1, 2, 3, 5 x 10^k`` in plain numbers, else none."""
    if v <= 0.0:
        return ""
    mantissa = v / 10.0 ** math.floor(math.log10(v) + 1e-9)
    return f"{v:g}" if round(mantissa, 6) in (1.0, 2.0, 3.0, 5.0) else ""


def _phase_list(names: tuple[str, ...]) -> str:
    return ", ".join(names) if names else "whole trace"


# -- the figures ------------------------------------------------------------------------------------------
def plot_parameters(record: CampaignRecord, path: str | Path, *, dpi: int = DPI) -> Path:
    """Tuned parameters per iteration (paper 1 Fig. 5, paper 2 Figs. 5, 9, 13), one panel per parameter.

    Point ``i`` is the parameter set iteration ``i``'s experiments ran with; the last point (a star) is the
    final set. Steps that were not accepted are crossed.
    """
    hist = record.rho_history
    names = record.parameter_names
    m = len(names)
    ncols = 1 if m <= 4 else 2
    nrows = math.ceil(m / ncols)
    fig = _new_figure(8.0 if ncols == 1 else 10.0, 1.0 + 1.9 * nrows)
    axes = fig.subplots(nrows, ncols, sharex=True, squeeze=False)
    it = np.arange(hist.shape[0])
    rejected = [s.iteration for s in record.steps if not s.accepted]
    for j, name in enumerate(names):
        ax = axes[j // ncols, j % ncols]
        exp = _exp3(hist[:, j])
        v = hist[:, j] / 10.0**exp
        ax.plot(it, v, "o-", color=_BEFORE, ms=4, label="parameters of iteration i")
        ax.plot(it[-1:], v[-1:], "*", color=_AFTER, ms=12, label="final parameters")
        if rejected:
            ax.plot(rejected, v[rejected], "x", color="C3", ms=9, mew=2, label="step not accepted")
        ax.set_ylabel(_axis_label(name, parameter_unit(name), exp))
        ax.grid(True, alpha=0.3)
        _integer_x(ax)
    for j in range(m, nrows * ncols):
        axes[j // ncols, j % ncols].set_visible(False)
    for c in range(ncols):
        last = max(r for r in range(nrows) if r * ncols + c < m)
        axes[last, c].set_xlabel("iteration i")
        axes[last, c].tick_params(labelbottom=True)
    axes[0, 0].legend(loc="best", fontsize="small")
    fig.suptitle(f"Parameter convergence per iteration ({record.mode} tuning)\n{record.title}")
    return _save(fig, path, dpi)


def plot_cost(record: CampaignRecord, path: str | Path, *, dpi: int = DPI) -> Path:
    """Data cost per iteration and of the final experiment (paper 2 Figs. 4, 7, 15), log scale.

    Feedback: ``J_e = e^T e / 2N`` of experiment I (paper 1 eq. 1); feedforward and ripple: the sum of squared
    error (paper 2 eq. 1). Both over the cost window, in m^2.
    """
    costs = record.cost_history
    n = record.iterations
    fig = _new_figure(8.0, 4.2)
    ax = fig.subplots()
    exp_label = "experiment I of iteration i" if record.mode == CampaignMode.FEEDBACK else "experiment of iteration i"
    ax.semilogy(np.arange(n), costs[:n], "o-", color=_BEFORE, ms=5, label=exp_label)
    if math.isfinite(costs[n]) and costs[n] > 0.0:
        if n:
            ax.semilogy([n - 1, n], costs[n - 1 :], ":", color=_BEFORE)
        ax.semilogy([n], costs[n:], "*", color=_AFTER, ms=14, label="final experiment (final parameters)")
    symbol = "$J_e$" if record.mode == CampaignMode.FEEDBACK else "Σe²"
    ax.set_ylabel(f"{symbol} (m²)")
    ax.set_xlabel("iteration i")
    _integer_x(ax)
    _grid(ax)
    ax.legend(loc="best", fontsize="small")
    c0, cn = costs[0], costs[-1]
    change = f"; {c0:.3g} → {cn:.3g} m² ({TIMES}{cn / c0:.3g})" if c0 > 0 and math.isfinite(cn) else ""
    ax.set_title(f"cost window: {_phase_list(record.window)}{change}", fontsize="medium")
    name = "$J_e = e^T e / 2N$" if record.mode == CampaignMode.FEEDBACK else "sum of squared error Σe²"
    fig.suptitle(f"Cost per iteration: {name}\n{record.title}")
    return _save(fig, path, dpi)


def plot_sensitivity(record: CampaignRecord, path: str | Path, *, dpi: int = DPI) -> Path:
    """``|S|`` before and after on the measured FRF with ``S_b`` and ``S_b + epsilon`` (paper 1 Fig. 6).

    Raises
    ------
    InvalidParameterError
        If the record holds no FRF.
    """
    from matplotlib.ticker import FuncFormatter

    c = sensitivity_curves(record)
    fig = _new_figure(8.0, 7.2)
    ax, ax_z = fig.subplots(2, 1, height_ratios=(1.6, 1.0))
    limit = c.sb_db + c.epsilon_db
    for a in (ax, ax_z):
        a.semilogx(c.f_hz, c.before_db, color=_BEFORE, lw=1.2, label=f"initial (max {np.max(c.before_db):.2f} dB)")
        a.semilogx(c.f_hz, c.after_db, color=_AFTER, lw=1.2, label=f"final (max {np.max(c.after_db):.2f} dB)")
        a.semilogx(c.f_hz, c.sb_db, "k--", lw=1.0, label="bound $S_b$")
        a.semilogx(c.f_hz, limit, "r:", lw=1.6, label=f"$S_b + ε$ (ε = {c.epsilon_db:g} dB)")
        a.set_xlabel("frequency (Hz)")
        a.set_ylabel("|S| (dB)")
        _grid(a)
    lo = float(min(np.min(c.before_db), np.min(c.after_db)))
    ax.set_ylim(max(lo - 5.0, -100.0), float(np.max(limit)) + 6.0)
    ax.set_xlim(float(c.f_hz[0]), float(c.f_hz[-1]))
    ax.legend(loc="lower right", fontsize="small")
    ax.set_title("whole measured band", fontsize="medium")
    # zoom: where either curve comes within ZOOM_DB of the bound, so S_b and S_b + epsilon can be told apart
    near = np.maximum(c.before_db, c.after_db) >= c.sb_db - ZOOM_DB
    if not np.any(near):
        near = np.ones_like(near)
    f_near = c.f_hz[near]
    ax_z.set_xlim(max(float(f_near[0]) / 1.5, float(c.f_hz[0])), min(float(f_near[-1]) * 1.5, float(c.f_hz[-1])))
    ax_z.set_ylim(float(np.min(c.sb_db[near])) - ZOOM_DB, float(np.max(limit[near])) + 1.5)
    plain = FuncFormatter(_sparse_log_label)  # less than a decade: label 200, 300, 500, ... Hz
    ax_z.xaxis.set_major_formatter(plain)
    ax_z.xaxis.set_minor_formatter(plain)
    ax_z.set_title(f"zoom: within {ZOOM_DB:g} dB of the bound", fontsize="medium")
    fig.suptitle(f"Sensitivity |S| = |1/(1 + C P̂)| on the measured FRF, initial vs final\n{record.title}")
    return _save(fig, path, dpi)


def tuned_notches(names: tuple[str, ...]) -> tuple[int, ...]:
    """The 0-based indices of the notches whose parameters ``names`` holds (``notch<i>.<field>``), in order."""
    return tuple(sorted({int(n[5:].split(".")[0]) - 1 for n in names if n.startswith("notch")}))


def tunes_filters(names: tuple[str, ...]) -> bool:
    """Whether a feedback rho holds filter parameters (the low-pass's or a notch's), not only kp, fd, fi."""
    return any(n.startswith(("lp_", "notch")) for n in names)


def plot_controller(record: CampaignRecord, path: str | Path, *, dpi: int = DPI) -> Path:
    """``|C_fb|`` of the initial and final controllers up to Nyquist, the tuned notches' ``fz`` marked."""
    ts = record.initial.ts_s
    f = np.logspace(0.0, np.log10(0.5 / ts * 0.999), 4000)
    fig = _new_figure(8.0, 4.6)
    ax = fig.subplots()
    for params, color, label in ((record.initial, _BEFORE, "initial"), (record.final, _AFTER, "final")):
        mag = 20.0 * np.log10(np.abs(realise(params).response(f)))
        ax.semilogx(f, mag, color=color, lw=1.2, label=label)
        for i in tuned_notches(record.parameter_names):
            n = params.notches[i]
            ax.axvline(n.fz_hz, color=color, ls=":", lw=1.0)
            ax.annotate(
                f"N{i + 1} fz {n.fz_hz:.0f} Hz",
                (n.fz_hz, 0.02),
                xycoords=("data", "axes fraction"),
                rotation=90,
                color=color,
                fontsize="small",
            )
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("|C| (dB re 1 N/m)")
    _grid(ax)
    ax.legend(loc="best", fontsize="small")
    ax.set_title(f"eq. (30) notch gain read {record.initial.notch_gain}", fontsize="medium")
    fig.suptitle(f"Feedback controller |C|, initial vs final\n{record.title}")
    return _save(fig, path, dpi)


def _windowed(record: CampaignRecord, trace: Trace) -> FloatArray:
    return np.asarray(trace.e_m[record.window_mask(trace)])


SEPARATE_PANELS_RATIO = 10.0
"""Peak error ratio before/after above which the two traces get their own time panels (and units)."""


def _shade_window(ax: Axes, record: CampaignRecord) -> None:
    """Shade the cost-window phases of ``ax`` and name each at the top."""
    from matplotlib.transforms import blended_transform_factory

    top = blended_transform_factory(ax.transData, ax.transAxes)
    for k, name in enumerate(record.window):
        ph = record.trajectory.phase(name)
        ax.axvspan(ph.t0_s, ph.t1_s, color="0.88", lw=0, zorder=0, label="cost window" if k == 0 else None)
        ax.text(0.5 * (ph.t0_s + ph.t1_s), 0.97, name, transform=top, ha="center", va="top", fontsize="small")


def _legend_below(ax: Axes) -> None:
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.2), fontsize="small", frameon=False)


def plot_error(record: CampaignRecord, path: str | Path, *, dpi: int = DPI) -> Path:
    """Error before and after with the cost window shaded, and their cumulative PSD over the window
    (paper 1 Fig. 7, paper 2 Figs. 6, 8, 14).

    The traces share one time panel unless the peak error shrank by more than :data:`SEPARATE_PANELS_RATIO`;
    then each has its own panel and unit, so the smaller one stays readable.

    Raises
    ------
    InvalidParameterError
        If the record holds neither a "before" nor an "after" trace.
    """
    pairs: list[tuple[str, str, Trace]] = []
    if record.before is not None:
        b = record.before
        pairs.append((f"before: initial parameters (experiment {b.experiment_id}, {b.kind})", _BEFORE, b))
    if record.after is not None:
        a = record.after
        pairs.append((f"after: final parameters (experiment {a.experiment_id}, {a.kind})", _AFTER, a))
    if not pairs:
        raise InvalidParameterError("traces", (), "the error figure needs a before or an after trace")
    peaks = [float(np.max(np.abs(tr.e_m))) for *_, tr in pairs]
    separate = len(pairs) == 2 and min(peaks) > 0.0 and max(peaks) / min(peaks) > SEPARATE_PANELS_RATIO
    groups = [[p] for p in pairs] if separate else [pairs]
    fig = _new_figure(9.0, 3.4 * (len(groups) + 1))
    axes = fig.subplots(len(groups) + 1, 1, height_ratios=[1.0] * len(groups) + [1.15])
    t_lo = min(float(tr.t_s[0]) for *_, tr in pairs)
    t_hi = max(float(tr.t_s[-1]) for *_, tr in pairs)
    window_text = _phase_list(record.window)
    for ax, group in zip(axes[:-1], groups, strict=True):
        scale, unit = length_unit(max(float(np.max(np.abs(tr.e_m))) for *_, tr in group))
        _shade_window(ax, record)
        for label, color, tr in group:
            e_w = _windowed(record, tr)
            rms = float(np.sqrt(np.mean(e_w**2)))
            ax.plot(
                tr.t_s, tr.e_m / scale, color=color, lw=0.8, label=f"{label}; RMS in window {rms / scale:.3g} {unit}"
            )
        ax.set_xlim(t_lo, t_hi)
        ax.margins(y=0.15)
        ax.set_xlabel("time (s)")
        ax.set_ylabel(f"error e ({unit})")
        ax.grid(True, alpha=0.3)
        _legend_below(ax)
    axes[0].set_title(f"Servo error; shaded: cost window ({window_text})", fontsize="medium")

    ax_f = axes[-1]
    cps = [cumulative_psd(_windowed(record, tr), 1.0 / tr.ts_s) for *_, tr in pairs]
    scale, unit = length_unit(max(peaks))  # the unit of the larger error panel
    for (label, color, _), cp in zip(pairs, cps, strict=True):
        name = label.split(":")[0]
        ax_f.plot(
            cp.f_hz[1:],
            cp.cumulative[1:] / scale**2,
            color=color,
            lw=1.4,
            label=f"{name}: variance {cp.variance / scale**2:.3g} {unit}²",
        )
    ax_f.set_xscale("log")
    ends = [cp.variance for cp in cps if cp.variance > 0.0]
    if len(ends) == 2 and max(ends) / min(ends) > 30.0:
        ax_f.set_yscale("log")  # a large reduction would flatten the smaller curve on a linear axis
    ax_f.set_xlim(float(cps[0].f_hz[1]), float(cps[0].f_hz[-1]))
    ax_f.set_xlabel("frequency (Hz)")
    ax_f.set_ylabel(f"cumulative PSD of e ({unit}²)")
    _grid(ax_f)
    ax_f.legend(loc="lower right", fontsize="small")
    ax_f.set_title(f"Cumulative PSD of e over the cost window ({window_text}); end value = variance", fontsize="medium")
    fig.suptitle(f"Error before and after tuning\n{record.title}")
    return _save(fig, path, dpi)


def plot_frf(record: CampaignRecord, path: str | Path, *, dpi: int = DPI) -> Path:
    """The measured plant FRF: magnitude (dB), phase (deg) and coherence vs frequency (paper 1 Fig. 4).

    Raises
    ------
    InvalidParameterError
        If the record holds no FRF.
    """
    frf = record.frf
    if frf is None:
        raise InvalidParameterError("frf", None, "the FRF figure needs a measured FRF (feedback mode)")
    from matplotlib.ticker import MultipleLocator

    unit = frf.quantity.split()[-1] if frf.quantity.split() else ""
    fig = _new_figure(8.0, 7.0)
    ax_m, ax_p, ax_c = fig.subplots(3, 1, sharex=True, height_ratios=(2.0, 1.5, 1.0))
    ax_m.semilogx(frf.f_hz, frf.magnitude_db, color=_BEFORE, lw=1.0, label=f"measured {frf.quantity}")
    ax_m.set_ylabel(f"|P| (dB re 1 {unit})")
    phase = frf.phase_deg
    ax_p.semilogx(frf.f_hz, phase, color=_BEFORE, lw=1.0, label="phase (unwrapped)")
    ax_p.set_ylabel("phase (deg)")
    trusted = frf.coherence >= COHERENCE_TRUSTED
    if np.count_nonzero(trusted) >= 2:  # noisy low-coherence points would set the scale otherwise
        lo, hi = float(np.min(phase[trusted])), float(np.max(phase[trusted]))
        pad = max(0.1 * (hi - lo), 20.0)
        ax_p.set_ylim(lo - pad, hi + pad)
        mag = frf.magnitude_db[trusted]
        ax_m.set_ylim(float(np.min(mag)) - 15.0, float(np.max(mag)) + 10.0)
    ax_p.yaxis.set_major_locator(MultipleLocator(90.0 if ax_p.get_ylim()[1] - ax_p.get_ylim()[0] <= 720 else 180.0))
    ax_c.semilogx(frf.f_hz, frf.coherence, color="C2", lw=1.0, label="coherence d→y")
    ax_c.set_ylabel("coherence (-)")
    ax_c.set_ylim(-0.05, 1.05)
    ax_c.set_xlabel("frequency (Hz)")
    ax_c.set_xlim(float(frf.f_hz[0]), float(frf.f_hz[-1]))
    for ax in (ax_m, ax_p, ax_c):
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(loc="lower left", fontsize="small")
    fig.suptitle(f"Measured plant FRF ({frf.method}), experiment {frf.experiment_id}\n{record.title}")
    return _save(fig, path, dpi)


_PLOTTERS: dict[str, Any] = {
    "parameters": plot_parameters,
    "cost": plot_cost,
    "sensitivity": plot_sensitivity,
    "controller": plot_controller,
    "error": plot_error,
    "frf": plot_frf,
}


def available_figures(record: CampaignRecord) -> tuple[str, ...]:
    """The :data:`FIGURES` the record has data for (no ``sensitivity``/``frf`` without an FRF)."""
    have = {
        "parameters": bool(record.steps),
        "cost": bool(record.steps) or record.final_trace is not None,
        "sensitivity": record.frf is not None,
        "controller": record.mode == CampaignMode.FEEDBACK and tunes_filters(record.parameter_names),
        "error": record.before is not None or record.after is not None,
        "frf": record.frf is not None,
    }
    return tuple(name for name in FIGURES if have[name])


def render_figures(record: CampaignRecord, out_dir: str | Path, *, dpi: int = DPI) -> dict[str, Path]:
    """Save every available figure as ``out_dir/<name>.png``; returns ``{name: path}`` in page order."""
    out = Path(out_dir)
    return {name: _PLOTTERS[name](record, out / f"{name}.png", dpi=dpi) for name in available_figures(record)}


# -- the robustness study (ift_ros.core.study.study) -------------------------------------------------------------
def study_histogram_data(result: StudyResult) -> dict[str, FloatArray]:
    """What the study's histograms show: ``improvement`` (cost before / after, one per case) and
    ``true_max_s_db`` (the true ``max |S|`` of every controller a campaign applied, all cases)."""
    imp = np.array([c.improvement for c in result.cases], dtype=float)
    s_db = np.array([s for c in result.cases for s in c.applied_max_s_db], dtype=float)
    return {"improvement": imp, "true_max_s_db": s_db}


def plot_study_improvement(result: StudyResult, path: str | Path, *, dpi: int = DPI) -> Path:
    """Histogram of the cost improvement (before / after on one disturbance realisation), log-spaced bins."""
    imp = study_histogram_data(result)["improvement"]
    imp = imp[np.isfinite(imp) & (imp > 0)]
    fig = _new_figure(8.0, 4.0)
    ax = fig.subplots()
    lo, hi = (float(imp.min()), float(imp.max())) if imp.size else (0.5, 2.0)
    lo, hi = min(lo, 0.9), max(hi, 1.1)
    bins = np.logspace(np.log10(lo), np.log10(hi), 31)
    ax.hist(imp, bins=bins.tolist(), color=_BEFORE, edgecolor="white")
    ax.set_xscale("log")
    ax.axvline(1.0, color="k", lw=1, ls=":", label="no change")
    ax.axvline(float(np.median(imp)) if imp.size else 1.0, color=_AFTER, lw=2, label="median")
    ax.set_xlabel("cost before / cost after (same disturbance realisation)")
    ax.set_ylabel("cases")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    fig.suptitle(f"Improvement over {len(result.cases)} cases ({result.mode}, {result.iterations} iterations)")
    return _save(fig, path, dpi)


def plot_study_sensitivity(result: StudyResult, path: str | Path, *, dpi: int = DPI) -> Path:
    """Histogram of the true ``max |S|`` of every applied controller, with ``S_b`` and ``S_b + epsilon``."""
    s_db = study_histogram_data(result)["true_max_s_db"]
    s_db = s_db[np.isfinite(s_db)]
    fig = _new_figure(8.0, 4.0)
    ax = fig.subplots()
    ax.hist(s_db, bins=40, color=_BEFORE, edgecolor="white")
    if isinstance(result.sb_db, float | int):
        sb = float(result.sb_db)
        ax.axvline(sb, color="k", lw=1, ls="--", label="$S_b$")
        ax.axvline(sb + result.epsilon_db, color="C3", lw=1.5, label=r"$S_b + \epsilon$")
        ax.legend(loc="upper left", fontsize="small")
    ax.set_xlabel("true max |S| of an applied controller (dB)")
    ax.set_ylabel("controllers")
    ax.grid(True, alpha=0.3)
    s = result.summary
    fig.suptitle(
        f"True max |S| of the {s.applied} controllers applied in {s.n} cases; "
        f"{s.unsafe_applied} unsafe on the true plant"
    )
    return _save(fig, path, dpi)


STUDY_FIGURES = {"improvement": plot_study_improvement, "sensitivity": plot_study_sensitivity}
"""The study page's figures, in order."""


def autotune_figure(res: Any, sb_db: float, path: str | Path, *, dpi: int = DPI) -> Path:
    """An autotune campaign (:class:`~ift_ros.core.tune.autotune.AutotuneResult`): the measured FRF with the rigid-body
    line, the trusted resonances (dots) and the placed notches (lines); ``|S|`` at each stage against ``S_b``."""
    from ift_ros.report.autotune import autotune_curves

    cv = autotune_curves(res)
    if not cv:
        raise InvalidParameterError("result", "no FRF", "an autotune figure needs the campaign's FRF")
    fig = _new_figure(8.0, 6.0)
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    f = cv["f_hz"]
    good = cv["coherence"] >= COHERENCE_TRUSTED
    ax1.semilogx(f, np.where(good, cv["p_db"], np.nan), color="C0", label="measured |P| (coherence >= 0.5)")
    ax1.semilogx(f, np.where(good, np.nan, cv["p_db"]), color="C0", alpha=0.25, label="coherence < 0.5")
    if "rigid_db" in cv:
        ax1.semilogx(f, cv["rigid_db"], "k--", lw=1, label=f"rigid body {res.placement.rigid.mass_kg:.3g} kg")
        for r in res.placement.resonances:
            if r.trusted:
                ax1.plot(r.f_hz, float(np.interp(r.f_hz, f, cv["p_db"])), "o", color="C3", ms=5)
        for n in res.placed.notches:
            ax1.axvline(n.fz_hz, color="C3", alpha=0.5, lw=1)
    ax1.set_ylabel("|P| [dB re 1 m/N]")
    ax1.legend(loc="lower left", fontsize=8)
    _grid(ax1)
    for name, color in (("start", "C7"), ("placed", _BEFORE), ("final", _AFTER)):
        ax2.semilogx(f, cv[f"s_{name}_db"], color=color, label=name)
    ax2.axhline(sb_db, color="k", ls="--", lw=1, label=f"S_b = {sb_db:g} dB")
    ax2.set_ylim(-40.0, sb_db + 6.0)
    ax2.set_xlabel("frequency [Hz]")
    ax2.set_ylabel("|S| on the FRF [dB]")
    ax2.legend(loc="lower right", fontsize=8)
    _grid(ax2)
    return _save(fig, path, dpi)

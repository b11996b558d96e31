"""Cross-checks: the one rule by which a recomputed result is judged against a recorded or pinned one, and the
closed loop rebuilt in python-control, for independent checks and the benchmark.

The rule (:func:`compare`) is what ``ift-ros retune``, the graph-against-offline checks and the pinned results use.
A decision (how many iterations, which steps were accepted, how many constraint iterations) must be the same; a
parameter may differ by rounding only:

- identical sequences: **bit for bit**;
- otherwise, the largest difference, relative to each parameter's largest recorded magnitude, at most the
  tolerance: **within tolerance**, reported with the measured difference;
- beyond it, or another decision or iteration count: **diverged**.

Why a tolerance and not bit-for-bit everywhere: the decision math (``e @ e`` over ``n`` samples, Gauss-Newton
products, the small ``solve``) goes through BLAS/LAPACK, whose kernels (OpenBLAS picks one per CPU, or by
``OPENBLAS_CORETYPE``) sum in different orders. The tolerance depends on what is recomputed:

- :data:`REL_TOLERANCE` (``1e-9``), the same recorded data (``ift-ros retune``): only the decision math rounds.
  A reduction over ``n`` terms rounds to within ``n u`` relative (``u = 1.1e-16``; Higham, *Accuracy and
  Stability of Numerical Algorithms*, sec. 4.2), about ``1e-11`` for the longest traces (``n ~ 1e5``). Measured
  across OpenBLAS's kernels on an AMD EPYC (docs/reproducibility.md): at most ``2.2e-13``.
- :data:`RESIMULATED_REL_TOLERANCE` (``1e-5``), a campaign whose experiments are simulated again (pinned results,
  a graph against the offline campaign): each iteration's experiments run parameters that already differ by the
  decision math's rounding, and the tracking error ``e = r - y`` is a difference of nearly equal numbers (rms
  ``e`` 5.7e-9 m against ``max |r|`` 0.11 m on the wafer stage: 5e-8), so a relative perturbation ``d`` of ``y``
  is ``d |r| / |e|`` in ``e`` and in the gradients and costs made of it. Measured on the pinned campaigns: at
  most ``2.1e-7`` (parameters) and ``2.7e-7`` (costs) after 10-15 iterations.

Both sit well above what rounding gives and far below what another decision does (a rejected step leaves rho where
it was, an accepted one moves it by ``gamma`` times a Gauss-Newton step, ``>= 1e-3`` relative).

Making the decision math itself kernel-independent was measured and not taken (``benchmarks/bench_reductions.py``):
NumPy's own pairwise reductions (``np.add.reduce(a * b)``) gave the same bits under the three kernels tried where
BLAS did not, at 1.1-6.3x the time of a BLAS product of a 1e4-sample trace under the default and Haswell kernels
(the 9-parameter Gram matrix the slowest); but the ``solve``/``lstsq``/``cond``/``eigvals`` calls would need the
same treatment, and a user's NumPy built on another BLAS (MKL, Accelerate) or another OpenBLAS version rounds
differently all the same: the tolerance is needed either way, and with it the products stay as they are.

python-control is a development dependency; it is imported only when the loop functions run.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from ift_ros.core.model.controllers import ControllerRealisation
from ift_ros.core.model.lti import FloatArray
from ift_ros.core.model.plants import DiscretePlant

REL_TOLERANCE = 1e-9
"""Largest relative difference of a parameter recomputed from the same recorded data that still counts as the same
result (see the module docstring)."""
RESIMULATED_REL_TOLERANCE = 1e-5
"""The same for a campaign whose experiments are simulated again (see the module docstring)."""
OPTIMISED_REL_TOLERANCE = 1e-6
"""The same for decisions an optimiser makes from the same recorded data (autotune's placement, polished by SLSQP
at ``ftol`` 1e-14, and its trust-region steps at 1e-12): a minimiser's argument is fixed only to about the square
root of the objective's tolerance along flat directions, so rounding differences in the data move it far more than
the 1e-9 of a linear step (measured: the placement by at most 4.9e-8 when the FRF is perturbed by 1e-14,
``benchmarks/placement_rounding.py``; docs/reproducibility.md)."""

Verdict = Literal["bit for bit", "within tolerance", "diverged"]


@dataclass(frozen=True)
class Agreement:
    """How a recomputed sequence compares with a recorded one (:func:`compare`).

    Attributes
    ----------
    verdict : {"bit for bit", "within tolerance", "diverged"}
    max_rel_difference : float
        Largest ``|recomputed - recorded|`` over the parameter's largest ``|recorded|`` (0 when bit for bit,
        ``inf`` when the shapes differ).
    rel_tolerance : float
        The tolerance it was judged against.
    reason : str
        What diverged ("" unless diverged).
    """

    verdict: Verdict
    max_rel_difference: float
    rel_tolerance: float
    reason: str = ""

    @property
    def ok(self) -> bool:
        """Whether the results are the same by the rule (bit for bit or within the tolerance)."""
        return self.verdict != "diverged"

    def describe(self) -> str:
        """One phrase: ``"bit for bit"``, ``"within 1e-09 (max relative difference 2.2e-13)"`` or why not."""
        if self.verdict == "bit for bit":
            return "bit for bit"
        if self.verdict == "within tolerance":
            return f"within {self.rel_tolerance:.0e} (max relative difference {self.max_rel_difference:.2g})"
        return f"DIVERGED: {self.reason}"


def max_rel_difference(recomputed: Any, recorded: Any) -> float:
    """Largest ``|recomputed - recorded|`` relative to each column's largest ``|recorded|``.

    Parameters
    ----------
    recomputed, recorded : array_like, shape (k, m) or (k,)
        Sequences of the same shape (``inf`` if not). A column that is zero throughout counts ``inf`` where the
        other is not zero; NaN agrees with NaN only.
    """
    a, b = np.atleast_1d(np.asarray(recomputed, dtype=float)), np.atleast_1d(np.asarray(recorded, dtype=float))
    if a.shape != b.shape:
        return float("inf")
    if a.size == 0:
        return 0.0
    diff = np.abs(a - b)
    diff[np.isnan(a) & np.isnan(b)] = 0.0  # NaN on both sides (a figure that does not apply) agrees
    diff[np.isnan(diff)] = np.inf  # NaN on one side only does not
    mag = np.abs(np.where(np.isnan(b), 0.0, b))
    scale = np.max(mag, axis=0, keepdims=True)
    safe = np.where(scale > 0, scale, 1.0)
    rel = np.where(scale > 0, diff / safe, np.where(diff > 0, np.inf, 0.0))
    return float(rel.max())


def compare(
    recomputed: Any,
    recorded: Any,
    *,
    decisions: tuple[Sequence[Any], Sequence[Any]] | None = None,
    rel_tolerance: float = REL_TOLERANCE,
) -> Agreement:
    """Judge ``recomputed`` against ``recorded`` by the module's rule.

    Parameters
    ----------
    recomputed, recorded : array_like, shape (k, m)
        Parameter sequences (e.g. ``rho_history``: the start and every update), or any pinned figures.
    decisions : (sequence, sequence), optional
        The decisions of each side (e.g. ``(accepted, inner_iterations)`` per step); they must be equal.
    rel_tolerance : float
        :data:`REL_TOLERANCE` for the same recorded data, :data:`RESIMULATED_REL_TOLERANCE` for experiments
        simulated again.

    Returns
    -------
    Agreement
    """
    a, b = np.asarray(recomputed, dtype=float), np.asarray(recorded, dtype=float)
    if a.shape != b.shape:
        return Agreement("diverged", float("inf"), rel_tolerance, f"shape {a.shape} against the recorded {b.shape}")
    if decisions is not None:
        mine, theirs = list(decisions[0]), list(decisions[1])
        if len(mine) != len(theirs):
            return Agreement("diverged", float("inf"), rel_tolerance, f"{len(mine)} decisions against {len(theirs)}")
        for i, (x, y) in enumerate(zip(mine, theirs, strict=True)):
            if x != y:
                return Agreement("diverged", float("inf"), rel_tolerance, f"decision {i}: {x!r} against {y!r}")
    if np.array_equal(a, b, equal_nan=True):
        return Agreement("bit for bit", 0.0, rel_tolerance)
    diff = max_rel_difference(a, b)
    if diff <= rel_tolerance:
        return Agreement("within tolerance", diff, rel_tolerance)
    return Agreement("diverged", diff, rel_tolerance, f"max relative difference {diff:.3g} > {rel_tolerance:.0e}")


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

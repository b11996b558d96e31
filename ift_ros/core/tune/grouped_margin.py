"""A design's ``|S|`` constraint folded from every FRF point into one soft minimum per group of adjacent points.

A design keeps ``|S|_dB <= S_b - margin`` at every point of the FRFs it is judged on: about 4700 points on a
debiased and a measured FRF of 2 Hz resolution. SLSQP's quadratic subproblem carries one row per constraint, and with
one row per point it is most of a design's time. Each group of :data:`GROUP_POINTS` adjacent points of one FRF
becomes one constraint, the soft minimum of its margins ``m_i`` (dB):

``g = -tau ln sum_i exp(-m_i / tau)``,

which lies below the group's smallest margin (by at most ``tau ln(n)`` for ``n`` points), so a design whose every
``g >= 0`` keeps every point's margin ``>= 0``: the folding only ever tightens the constraint. It is smooth, and its
gradient is the points' gradients weighted by their softmax. Every design is still checked on every point and by
the safety gate afterwards.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ift_ros.core.model.lti import FloatArray
from ift_ros.errors import InvalidParameterError

GROUP_POINTS = 64
"""Adjacent points of one FRF folded into one constraint."""
TAU_DB = 0.02
"""The soft minimum's temperature (dB): it lies at most ``TAU_DB ln(GROUP_POINTS)`` (0.083 dB) below the minimum."""


@dataclass(frozen=True)
class GroupedMargin:
    """The grouping of a design's judged points (see the module docstring).

    Attributes
    ----------
    starts : ndarray of int, shape (G,)
        Each group's first point (the groups are contiguous, in the points' order).
    n_points : int
        ``M``, the points grouped.
    tau_db : float
    """

    starts: npt.NDArray[np.intp]
    n_points: int
    tau_db: float = TAU_DB

    @classmethod
    def over(cls, lengths: Sequence[int], size: int = GROUP_POINTS, tau_db: float = TAU_DB) -> GroupedMargin:
        """The grouping of the points of FRFs of ``lengths`` points, concatenated in that order: groups of ``size``
        adjacent points, none across two FRFs (each FRF's last group may be smaller)."""
        if size < 1 or tau_db <= 0.0 or not lengths or min(lengths) < 1:
            raise InvalidParameterError("lengths", list(lengths), "need at least one point per FRF, size >= 1, tau > 0")
        offsets = np.concatenate([[0], np.cumsum(lengths)[:-1]])
        starts = np.concatenate([o + np.arange(0, n, size) for o, n in zip(offsets, lengths, strict=True)])
        return cls(starts.astype(np.intp), int(np.sum(lengths)), tau_db)

    @property
    def n_groups(self) -> int:
        return len(self.starts)

    def fold(self, margin_db: FloatArray, jacobian: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The groups' soft minima and their Jacobian.

        Parameters
        ----------
        margin_db : ndarray, shape (M,)
            Each point's margin (dB).
        jacobian : ndarray, shape (M, n)
            Its gradient in the design's ``n`` coordinates.

        Returns
        -------
        g : ndarray, shape (G,)
            dB.
        dg : ndarray, shape (G, n)
        """
        z = -np.asarray(margin_db, dtype=float) / self.tau_db
        if z.shape != (self.n_points,):
            raise InvalidParameterError("margin_db", z.shape, f"needs shape ({self.n_points},)")
        sizes = np.diff(np.append(self.starts, self.n_points))
        top = np.repeat(np.maximum.reduceat(z, self.starts), sizes)
        e = np.exp(z - top)
        total = np.add.reduceat(e, self.starts)
        g = -self.tau_db * (top[self.starts] + np.log(total))
        share = e / np.repeat(total, sizes)
        dg = np.add.reduceat(share[:, None] * np.asarray(jacobian, dtype=float), self.starts, axis=0)
        return np.asarray(g), np.asarray(dg)

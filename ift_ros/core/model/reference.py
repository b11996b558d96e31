"""A reference named by its parameters: the trajectory type and its numbers, as an experiment request carries them.

A stage builds the reference from these numbers and evaluates it in closed form (``docs/stage-contract.md``, "The
reference"); the scenario file's ``trajectory:`` block is read into the same object, so the request, the
emulator's stage and the tuner take the reference from one source: :meth:`ReferenceSpec.profile`, the core's
trajectory code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from ift_ros.core.model.trajectories import JerkProfile, point_to_point, scan_and_return, snap_limited
from ift_ros.errors import InvalidParameterError

TRAJECTORY_TYPES = ("scan_and_return", "point_to_point")
"""The trajectory types a reference may name."""

DEFAULTS: dict[str, dict[str, float]] = {
    "scan_and_return": {"lead_time_s": 0.02, "dwell_time_s": 0.05, "s_max_m_s4": 0.0},
    "point_to_point": {"lead_time_s": 0.0, "settle_time_s": 0.02, "s_max_m_s4": 0.0},
}
"""Per type, the value a key left out of a scenario's ``trajectory:`` block takes (s; m/s^4, 0 = third order)."""

REQUIRED = ("scan_velocity_m_s", "a_max_m_s2", "j_max_m_s3", "scan_time_s")
"""The keys every type needs."""

OWN_KEYS = {"scan_and_return": "dwell_time_s", "point_to_point": "settle_time_s"}
"""The key only one type has: the rest time after each move."""


@dataclass(frozen=True)
class ReferenceSpec:
    """A trajectory by its type and numbers; :meth:`profile` builds it.

    Attributes
    ----------
    type : str
        One of :data:`TRAJECTORY_TYPES`.
    scan_velocity_m_s : float
        Scan velocity, m/s, finite and non-zero (negative: the move goes the negative way).
    a_max_m_s2 : float
        Acceleration limit, m/s^2, > 0.
    j_max_m_s3 : float
        Jerk limit, m/s^3, > 0.
    scan_time_s : float
        Constant-velocity time of each move, s, > 0.
    lead_time_s : float
        Rest before the first move, s, >= 0.
    dwell_time_s : float
        ``scan_and_return``: rest after each of its two moves, s, >= 0; 0 for ``point_to_point``.
    settle_time_s : float
        ``point_to_point``: rest after its move, s, >= 0; 0 for ``scan_and_return``.
    s_max_m_s4 : float
        0: third order (constant-jerk segments); > 0: the snap limit, m/s^4, of the fourth-order version
        (:func:`~ift_ros.core.model.trajectories.snap_limited`).
    """

    type: str
    scan_velocity_m_s: float
    a_max_m_s2: float
    j_max_m_s3: float
    scan_time_s: float
    lead_time_s: float
    dwell_time_s: float = 0.0
    settle_time_s: float = 0.0
    s_max_m_s4: float = 0.0

    def __post_init__(self) -> None:
        if self.type not in TRAJECTORY_TYPES:
            raise InvalidParameterError("trajectory.type", self.type, f"must be one of {list(TRAJECTORY_TYPES)}")
        for f in fields(self):
            if f.name != "type" and not math.isfinite(getattr(self, f.name)):
                raise InvalidParameterError(f"trajectory.{f.name}", getattr(self, f.name), "must be finite")
        for name in ("lead_time_s", "dwell_time_s", "settle_time_s", "s_max_m_s4"):
            if getattr(self, name) < 0.0:
                raise InvalidParameterError(f"trajectory.{name}", getattr(self, name), "must be >= 0")
        other = OWN_KEYS["point_to_point" if self.type == "scan_and_return" else "scan_and_return"]
        if getattr(self, other) != 0.0:
            raise InvalidParameterError(f"trajectory.{other}", getattr(self, other), f"must be 0 for {self.type}")

    def profile(self) -> JerkProfile:
        """The trajectory: constant-jerk segments (:func:`~ift_ros.core.model.trajectories.scan_and_return`,
        :func:`~ift_ros.core.model.trajectories.point_to_point`), snap-limited when ``s_max_m_s4 > 0``.

        Raises
        ------
        InvalidParameterError
            Numbers the profile cannot be built from (a zero velocity, a limit <= 0, a move too long).
        """
        move = {
            "scan_velocity_m_s": self.scan_velocity_m_s,
            "a_max_m_s2": self.a_max_m_s2,
            "j_max_m_s3": self.j_max_m_s3,
            "scan_time_s": self.scan_time_s,
            "lead_time_s": self.lead_time_s,
        }
        try:
            if self.type == "scan_and_return":
                third = scan_and_return(**move, dwell_time_s=self.dwell_time_s)
            else:
                third = point_to_point(**move, settle_time_s=self.settle_time_s)
            return third if self.s_max_m_s4 == 0.0 else snap_limited(third, s_max_m_s4=self.s_max_m_s4)
        except InvalidParameterError as exc:  # named as the request's field
            raise InvalidParameterError(f"trajectory.{exc.name}", exc.value, exc.allowed) from None

"""Reference trajectories with analytic position, velocity, acceleration, jerk and snap.

A trajectory is a sequence of constant-jerk segments (:class:`JerkProfile`, third order) or of constant-snap
segments (:class:`SnapProfile`, fourth order); integrating it in closed form gives exact derivatives at any time,
so feedforward uses the true acceleration, velocity and snap, not differences of sampled positions.

A fourth-order profile is what a snap feedforward needs: a third-order profile's jerk steps, so its snap is a
train of Dirac pulses. :func:`snap_limited` makes one from a third-order profile by averaging it over a moving
window of ``tau = j_max / s_max``: each jerk step of ``j_max`` becomes a ramp of slope ``+-s_max`` (Lambrechts,
Boerlage, Steinbuch, "Trajectory planning and feedforward design for electromechanical motion systems", CEP 2005),
the velocity, acceleration and jerk stay within the third-order profile's bounds, and the move lasts ``tau`` longer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ift_ros.core.model.lti import FloatArray
from ift_ros.errors import InvalidParameterError


@dataclass(frozen=True)
class Samples:
    """A trajectory sampled on a time grid; every array has shape (N,).

    Attributes
    ----------
    t_s : time in s. pos_m : position in m. vel_m_s : m/s. acc_m_s2 : m/s^2. jerk_m_s3 : m/s^3.
    snap_m_s4 : m/s^4 (the 4th derivative; zero for a constant-jerk profile).
    """

    t_s: FloatArray
    pos_m: FloatArray
    vel_m_s: FloatArray
    acc_m_s2: FloatArray
    jerk_m_s3: FloatArray
    snap_m_s4: FloatArray


@dataclass(frozen=True)
class Phase:
    """A named time interval of a trajectory, e.g. ``acceleration`` or ``scan`` (s)."""

    name: str
    t0_s: float
    t1_s: float


@dataclass(frozen=True)
class JerkProfile:
    """Piecewise constant-jerk trajectory.

    Attributes
    ----------
    durations_s : tuple of float
        Segment durations in s.
    jerks_m_s3 : tuple of float
        Jerk in each segment, m/s^3.
    phases : tuple of Phase
        Named intervals (acceleration, scan, ...) for cost windows and reports.
    p0_m : float
        Start position in m.
    name : str
    """

    durations_s: tuple[float, ...]
    jerks_m_s3: tuple[float, ...]
    phases: tuple[Phase, ...] = ()
    p0_m: float = 0.0
    name: str = "trajectory"

    def __post_init__(self) -> None:
        if len(self.durations_s) != len(self.jerks_m_s3) or not self.durations_s:
            raise InvalidParameterError("durations_s", self.durations_s, "one duration per jerk, at least one")
        for i, d in enumerate(self.durations_s):
            if not math.isfinite(d) or d < 0.0:
                raise InvalidParameterError(f"durations_s[{i}]", d, "must be finite and >= 0")
        for i, j in enumerate(self.jerks_m_s3):
            if not math.isfinite(j):
                raise InvalidParameterError(f"jerks_m_s3[{i}]", j, "must be finite")

    @property
    def duration_s(self) -> float:
        return float(sum(self.durations_s))

    def _knots(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Segment start times and the state (p, v, a) at each start."""
        n = len(self.durations_s)
        t0 = np.zeros(n + 1)
        p, v, a = np.zeros(n + 1), np.zeros(n + 1), np.zeros(n + 1)
        p[0] = self.p0_m
        for i, (d, j) in enumerate(zip(self.durations_s, self.jerks_m_s3, strict=True)):
            t0[i + 1] = t0[i] + d
            p[i + 1] = p[i] + v[i] * d + a[i] * d**2 / 2.0 + j * d**3 / 6.0
            v[i + 1] = v[i] + a[i] * d + j * d**2 / 2.0
            a[i + 1] = a[i] + j * d
        return t0, p, v, a

    def sample(self, t_s: FloatArray) -> Samples:
        """Evaluate at times ``t_s`` (s); before 0 the start state holds, after the end the final state
        continues with its velocity and acceleration set to the end values (normally at rest)."""
        t = np.asarray(t_s, dtype=float)
        t0, p, v, a = self._knots()
        jerks = np.asarray(self.jerks_m_s3, dtype=float)
        idx = np.clip(np.searchsorted(t0, t, side="right") - 1, 0, len(jerks))
        tau = np.clip(t - t0[idx], 0.0, None)
        j = np.where(idx < len(jerks), jerks[np.minimum(idx, len(jerks) - 1)], 0.0)
        j = np.where(t < 0.0, 0.0, j)
        pos = p[idx] + v[idx] * tau + a[idx] * tau**2 / 2.0 + j * tau**3 / 6.0
        vel = v[idx] + a[idx] * tau + j * tau**2 / 2.0
        acc = a[idx] + j * tau
        return Samples(t, pos, vel, acc, j, np.zeros_like(t))

    def phase(self, name: str) -> Phase:
        for ph in self.phases:
            if ph.name == name:
                return ph
        raise InvalidParameterError("phase", name, f"known phases: {[p.name for p in self.phases]}")


@dataclass(frozen=True)
class SnapProfile(JerkProfile):
    """Piecewise constant-snap trajectory (fourth order): in segment ``i`` the jerk is
    ``jerks_m_s3[i] + snaps_m_s4[i] tau`` at ``tau`` s into it.

    A :class:`JerkProfile` whose jerk may ramp, so it goes wherever a trajectory goes (testbed, feedforward,
    tuners, records). :func:`snap_limited` builds one from a third-order profile.

    Attributes
    ----------
    durations_s : tuple of float
        Segment durations in s.
    jerks_m_s3 : tuple of float
        Jerk at the start of each segment, m/s^3 (continuous for :func:`snap_limited`'s profiles).
    phases : tuple of Phase
    p0_m : float
        Start position in m (at rest: velocity and acceleration start at 0).
    name : str
    snaps_m_s4 : tuple of float
        Snap in each segment, m/s^4; one per duration.
    """

    snaps_m_s4: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        super().__post_init__()
        if len(self.snaps_m_s4) != len(self.durations_s):
            raise InvalidParameterError("snaps_m_s4", self.snaps_m_s4, "one snap per duration")
        for i, sn in enumerate(self.snaps_m_s4):
            if not math.isfinite(sn):
                raise InvalidParameterError(f"snaps_m_s4[{i}]", sn, "must be finite")

    def _knots4(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """Segment start times and the state (p, v, a, j) at each start; index ``n`` is the end."""
        n = len(self.durations_s)
        t0 = np.zeros(n + 1)
        p, v, a, j = np.zeros(n + 1), np.zeros(n + 1), np.zeros(n + 1), np.zeros(n + 1)
        p[0] = self.p0_m
        j[:n] = self.jerks_m_s3
        for i, (d, sn) in enumerate(zip(self.durations_s, self.snaps_m_s4, strict=True)):
            t0[i + 1] = t0[i] + d
            p[i + 1] = p[i] + v[i] * d + a[i] * d**2 / 2.0 + j[i] * d**3 / 6.0 + sn * d**4 / 24.0
            v[i + 1] = v[i] + a[i] * d + j[i] * d**2 / 2.0 + sn * d**3 / 6.0
            a[i + 1] = a[i] + j[i] * d + sn * d**2 / 2.0
            if i == n - 1:
                j[n] = j[i] + sn * d
        return t0, p, v, a, j

    def sample(self, t_s: FloatArray) -> Samples:
        """Evaluate at times ``t_s`` (s), shape (N,); before 0 the start state holds, after the end the final
        state continues with its velocity, acceleration and jerk (normally at rest) and zero snap."""
        t = np.asarray(t_s, dtype=float)
        t0, p, v, a, j = self._knots4()
        snaps = np.asarray(self.snaps_m_s4, dtype=float)
        n = len(snaps)
        idx = np.clip(np.searchsorted(t0, t, side="right") - 1, 0, n)
        tau = np.clip(t - t0[idx], 0.0, None)
        sn = np.where((idx < n) & (t >= 0.0), snaps[np.minimum(idx, n - 1)], 0.0)
        ji = j[idx]
        pos = p[idx] + v[idx] * tau + a[idx] * tau**2 / 2.0 + ji * tau**3 / 6.0 + sn * tau**4 / 24.0
        vel = v[idx] + a[idx] * tau + ji * tau**2 / 2.0 + sn * tau**3 / 6.0
        acc = a[idx] + ji * tau + sn * tau**2 / 2.0
        jerk = ji + sn * tau
        return Samples(t, pos, vel, acc, jerk, sn)


MAX_SEGMENT_S = 1e4
"""Longest acceleration segment a trajectory may have (s): anything longer is a unit mistake."""


def _accel_segments(v_m_s: float, a_max_m_s2: float, j_max_m_s3: float) -> tuple[list[float], list[float]]:
    """Jerk-limited change of velocity from 0 to ``v`` (sign included): 3 segments +j, 0, -j."""
    for name, val in (("a_max_m_s2", a_max_m_s2), ("j_max_m_s3", j_max_m_s3)):
        if not math.isfinite(val) or val <= 0.0:
            raise InvalidParameterError(name, val, "must be finite and > 0")
    s = math.copysign(1.0, v_m_s)
    vv = abs(v_m_s)
    tj = a_max_m_s2 / j_max_m_s3
    if vv < a_max_m_s2 * tj:  # triangular acceleration profile: a_max is never reached
        tj = math.sqrt(vv / j_max_m_s3)
        ta = 0.0
    else:
        ta = vv / a_max_m_s2 - tj
    for name, val, dur in (("j_max_m_s3", j_max_m_s3, tj), ("a_max_m_s2", a_max_m_s2, ta)):
        if not math.isfinite(dur) or dur > MAX_SEGMENT_S:
            raise InvalidParameterError(name, val, f"too small: the move would take {dur:g} s (> {MAX_SEGMENT_S:g} s)")
    return [tj, ta, tj], [s * j_max_m_s3, 0.0, -s * j_max_m_s3]


def point_to_point(
    *,
    scan_velocity_m_s: float,
    a_max_m_s2: float,
    j_max_m_s3: float,
    scan_time_s: float,
    settle_time_s: float = 0.02,
    lead_time_s: float = 0.0,
) -> JerkProfile:
    """A point-to-point move with an acceleration phase and a constant-velocity scan phase (paper 1 remark 2),
    then deceleration and rest.

    Phases: ``acceleration``, ``scan``, ``deceleration``, ``settle``. A negative ``scan_velocity_m_s`` moves in
    the negative direction.
    """
    if not math.isfinite(scan_velocity_m_s) or scan_velocity_m_s == 0.0:
        raise InvalidParameterError("scan_velocity_m_s", scan_velocity_m_s, "must be finite and non-zero")
    if not math.isfinite(scan_time_s) or scan_time_s <= 0.0:
        raise InvalidParameterError("scan_time_s", scan_time_s, "must be finite and > 0")
    ad, aj = _accel_segments(scan_velocity_m_s, a_max_m_s2, j_max_m_s3)
    dd, dj = _accel_segments(-scan_velocity_m_s, a_max_m_s2, j_max_m_s3)
    durations = [lead_time_s, *ad, scan_time_s, *dd, settle_time_s]
    jerks = [0.0, *aj, 0.0, *dj, 0.0]
    t_acc = lead_time_s + sum(ad)
    t_scan = t_acc + scan_time_s
    t_dec = t_scan + sum(dd)
    phases = (
        Phase("acceleration", lead_time_s, t_acc),
        Phase("scan", t_acc, t_scan),
        Phase("deceleration", t_scan, t_dec),
        Phase("settle", t_dec, t_dec + settle_time_s),
    )
    return JerkProfile(tuple(durations), tuple(jerks), phases, name="point-to-point")


def scan_and_return(
    *,
    scan_velocity_m_s: float,
    a_max_m_s2: float,
    j_max_m_s3: float,
    scan_time_s: float,
    dwell_time_s: float = 0.05,
    lead_time_s: float = 0.02,
) -> JerkProfile:
    """Paper 2's scan-and-return motion (Fig. 3): scan forward at constant velocity, stop, dwell, scan back
    at the same speed, stop and dwell.

    Phases: ``acceleration``, ``scan``, ``deceleration``, ``dwell``, ``return_acceleration``, ``return_scan``,
    ``return_deceleration``, ``end_dwell``.
    """
    fwd = point_to_point(
        scan_velocity_m_s=scan_velocity_m_s,
        a_max_m_s2=a_max_m_s2,
        j_max_m_s3=j_max_m_s3,
        scan_time_s=scan_time_s,
        settle_time_s=dwell_time_s,
        lead_time_s=lead_time_s,
    )
    back = point_to_point(
        scan_velocity_m_s=-scan_velocity_m_s,
        a_max_m_s2=a_max_m_s2,
        j_max_m_s3=j_max_m_s3,
        scan_time_s=scan_time_s,
        settle_time_s=dwell_time_s,
    )
    offset = fwd.duration_s
    phases = [*fwd.phases[:3], Phase("dwell", *_span(fwd.phases[3]))]
    names = ("return_acceleration", "return_scan", "return_deceleration", "end_dwell")
    for nm, ph in zip(names, back.phases, strict=True):
        phases.append(Phase(nm, ph.t0_s + offset, ph.t1_s + offset))
    return JerkProfile(
        fwd.durations_s + back.durations_s,
        fwd.jerks_m_s3 + back.jerks_m_s3,
        tuple(phases),
        name="scan-and-return",
    )


def _span(ph: Phase) -> tuple[float, float]:
    return ph.t0_s, ph.t1_s


def snap_limited(profile: JerkProfile, *, s_max_m_s4: float) -> SnapProfile:
    """The fourth-order version of a third-order profile: its jerk ramps at ``+-s_max_m_s4`` instead of stepping.

    The result is ``profile`` averaged over a moving window of ``tau = dj / s_max_m_s4`` s, with ``dj`` the
    profile's largest jerk step (``j_max``, or ``2 j_max`` where the jerk switches from ``+j_max`` straight to
    ``-j_max``, as in a triangular acceleration), ``x4(t) = (1/tau) int_{t-tau}^{t} x3``: its snap is
    ``(j3(t) - j3(t - tau)) / tau``, constant between the profile's jerk switches and those switches delayed by
    ``tau``; its velocity, acceleration and jerk never exceed the profile's, it ends ``tau`` later at the same
    position, and a steady phase (constant velocity: ``scan``, ``settle``, ``dwell``) starts ``tau`` later while a
    motion phase ends ``tau`` later.

    Parameters
    ----------
    profile : JerkProfile
        The third-order profile, at rest at its start and end.
    s_max_m_s4 : float
        Snap limit in m/s^4, finite and > 0.

    Raises
    ------
    InvalidParameterError
        ``s_max_m_s4`` not finite and positive, or so low that two of the profile's jerk switches fall within
        ``tau`` of each other and the ramps would add up beyond the limit, or a steady phase is shorter than
        ``tau``.
    """
    if isinstance(profile, SnapProfile):
        raise InvalidParameterError("profile", profile.name, "is already a snap profile")
    if not math.isfinite(s_max_m_s4) or s_max_m_s4 <= 0.0:
        raise InvalidParameterError("s_max_m_s4", s_max_m_s4, "must be finite and > 0")
    # The largest jerk step sets the ramp: a direct switch from +j_max to -j_max (a triangular acceleration) is a
    # step of 2 j_max and takes 2 j_max / s_max to ramp through.
    held = [j for d, j in zip(profile.durations_s, profile.jerks_m_s3, strict=True) if d > 0.0]
    step_m_s3 = float(np.max(np.abs(np.diff([0.0, *held, 0.0]))))
    if step_m_s3 == 0.0:
        raise InvalidParameterError("profile", profile.name, "has no jerk: nothing to limit")
    tau = step_m_s3 / s_max_m_s4
    if not math.isfinite(tau) or tau > MAX_SEGMENT_S:
        raise InvalidParameterError(
            "s_max_m_s4", s_max_m_s4, f"too small: the jerk would ramp for {tau:g} s (> {MAX_SEGMENT_S:g} s)"
        )
    switches = np.concatenate([[0.0], np.cumsum(profile.durations_s)])
    t_end = float(switches[-1])
    knots = np.unique(np.concatenate([switches, switches + tau]))
    mid = 0.5 * (knots[:-1] + knots[1:])
    j3 = profile.sample(mid).jerk_m_s3
    j3_late = np.where(mid - tau < 0.0, 0.0, profile.sample(mid - tau).jerk_m_s3)
    snaps = (j3 - j3_late) / tau
    peak = float(np.max(np.abs(snaps)))
    if peak > s_max_m_s4 * (1.0 + 1e-9):
        raise InvalidParameterError(
            "s_max_m_s4",
            s_max_m_s4,
            f"too low for this move: jerk switches lie within tau = {tau:g} s of each other "
            f"(the snap would reach {peak:g} m/s^4)",
        )
    durations = np.diff(knots)
    jerks = np.concatenate([[0.0], np.cumsum(snaps * durations)[:-1]])
    starts = np.concatenate([[0.0], np.cumsum(durations)])  # as sample() adds them up

    def on_knot(t: float) -> float:
        """``t`` moved onto the segment start it rounds apart from, so a phase starts where its segment does."""
        i = int(np.argmin(np.abs(starts - t)))
        return float(starts[i]) if abs(starts[i] - t) <= _END_TOL_S else t

    phases = []
    for ph in profile.phases:
        steady = _is_steady(profile, ph)
        t0 = on_knot(ph.t0_s + tau if steady else ph.t0_s)
        t1 = on_knot(ph.t1_s + tau if (not steady or ph.t1_s >= t_end - _END_TOL_S) else ph.t1_s)
        if not t1 > t0:
            raise InvalidParameterError(
                "s_max_m_s4", s_max_m_s4, f"too low: phase {ph.name!r} is shorter than tau = {tau:g} s"
            )
        phases.append(Phase(ph.name, t0, t1))
    return SnapProfile(
        tuple(float(d) for d in durations),
        tuple(float(j) for j in jerks),
        tuple(phases),
        profile.p0_m,
        profile.name,
        snaps_m_s4=tuple(float(x) for x in snaps),
    )


_END_TOL_S = 1e-9
"""How close to a profile's end (s) a phase's end counts as the end (phase ends and segment sums round apart)."""


def _is_steady(profile: JerkProfile, ph: Phase) -> bool:
    """Whether ``profile`` moves at constant velocity (zero acceleration and jerk) throughout phase ``ph``."""
    t = np.linspace(ph.t0_s, ph.t1_s, 9)[1:-1]
    s = profile.sample(t)
    return bool(np.all(s.acc_m_s2 == 0.0) and np.all(s.jerk_m_s3 == 0.0))

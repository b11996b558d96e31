"""Fourth-order (constant-snap) references: derivatives against finite differences of the position, a segment
worked by hand, the moving-average definition, the limits, the phases, and where a scenario or a record asks
for one.

The oracles never use the profile's own derivative formulas: five-point stencils of its position (exact for a
quartic inside a segment, so only rounding is left), the hand-integrated first segments, and a quadrature of the
third-order profile's position over the averaging window.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from ift_ros.core.model.lti import FloatArray
from ift_ros.core.model.trajectories import (
    JerkProfile,
    SnapProfile,
    point_to_point,
    scan_and_return,
    snap_limited,
)
from ift_ros.core.records import from_yaml, to_yaml, trajectory_from_dict, trajectory_to_dict
from ift_ros.core.scenario import load_scenario, parse_scenario, safe_load, shipped_scenarios
from ift_ros.errors import InvalidParameterError, ScenarioError

H_S = 2e-4
"""Stencil step (s): large enough that rounding in the fourth difference of a 0.1 m position stays below 1 m/s^4."""


def p2p(**kw: float) -> JerkProfile:
    args = {
        "scan_velocity_m_s": 0.25,
        "a_max_m_s2": 5.0,
        "j_max_m_s3": 1000.0,
        "scan_time_s": 0.1,
        "lead_time_s": 0.005,
        "settle_time_s": 0.02,
    }
    return point_to_point(**(args | kw))


CASES = [
    snap_limited(p2p(), s_max_m_s4=1e6),  # trapezoidal acceleration, 1 ms jerk ramps
    snap_limited(p2p(), s_max_m_s4=2e5),  # the jerk ramps up and at once down again (tau = tj)
    snap_limited(p2p(scan_velocity_m_s=0.01, lead_time_s=0.0), s_max_m_s4=1e6),  # triangular acceleration
    snap_limited(
        scan_and_return(scan_velocity_m_s=-0.1, a_max_m_s2=2.0, j_max_m_s3=200.0, scan_time_s=0.2), s_max_m_s4=4e4
    ),
]


def stencils(traj: JerkProfile, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Velocity, acceleration, jerk and snap from five-point differences of the position alone."""
    p = [traj.sample(t + k * H_S).pos_m for k in (-2, -1, 0, 1, 2)]
    d1 = (-p[4] + 8.0 * p[3] - 8.0 * p[1] + p[0]) / (12.0 * H_S)
    d2 = (-p[4] + 16.0 * p[3] - 30.0 * p[2] + 16.0 * p[1] - p[0]) / (12.0 * H_S**2)
    d3 = (p[4] - 2.0 * p[3] + 2.0 * p[1] - p[0]) / (2.0 * H_S**3)
    d4 = (p[4] - 4.0 * p[3] + 6.0 * p[2] - 4.0 * p[1] + p[0]) / H_S**4
    return d1, d2, d3, d4


@pytest.mark.parametrize("traj", CASES)
def test_derivatives_match_finite_differences_of_the_position(traj: SnapProfile) -> None:
    t = np.linspace(0.0, traj.duration_s, 4001)
    knots = np.concatenate([[0.0], np.cumsum(traj.durations_s)])
    seg = np.searchsorted(knots, t - 2.0 * H_S, side="right")
    inside = (seg == np.searchsorted(knots, t + 2.0 * H_S, side="right")) & (t > 2.0 * H_S)
    assert inside.sum() > 2000  # most stencils lie within one segment
    t = t[inside]
    s = traj.sample(t)
    d1, d2, d3, d4 = stencils(traj, t)
    np.testing.assert_allclose(d1, s.vel_m_s, rtol=0.0, atol=1e-9)  # m/s
    np.testing.assert_allclose(d2, s.acc_m_s2, rtol=0.0, atol=1e-6)  # m/s^2
    np.testing.assert_allclose(d3, s.jerk_m_s3, rtol=0.0, atol=1e-3 * np.abs(s.jerk_m_s3).max())
    np.testing.assert_allclose(d4, s.snap_m_s4, rtol=0.0, atol=1e-4 * np.abs(s.snap_m_s4).max())


def test_a_segment_worked_by_hand() -> None:
    """Jerk +100 for 10 ms, 0 for 5 ms, -100 for 10 ms, snap limit 1e5: tau = 1 ms. On [0, tau] the snap is 1e5,
    so j = s t, a = s t^2/2, v = s t^3/6, p = s t^4/24; then jerk 100 until 10 ms."""
    traj = snap_limited(JerkProfile((0.01, 0.005, 0.01), (100.0, 0.0, -100.0)), s_max_m_s4=1e5)
    s = traj.sample(np.array([0.5e-3, 1e-3, 5e-3]))
    np.testing.assert_allclose(s.snap_m_s4, [1e5, 0.0, 0.0], rtol=0.0, atol=1e-9)
    np.testing.assert_allclose(s.jerk_m_s3, [50.0, 100.0, 100.0], rtol=1e-12)
    np.testing.assert_allclose(s.acc_m_s2, [0.0125, 0.05, 0.05 + 100.0 * 4e-3], rtol=1e-12)
    v5 = 1e5 * 1e-9 / 6.0 + 0.05 * 4e-3 + 100.0 * 4e-3**2 / 2.0
    np.testing.assert_allclose(s.vel_m_s, [1e5 * 0.125e-9 / 6.0, 1e5 * 1e-9 / 6.0, v5], rtol=1e-12)
    p5 = 1e5 * 1e-12 / 24.0 + 1e5 * 1e-9 / 6.0 * 4e-3 + 0.05 * 4e-3**2 / 2.0 + 100.0 * 4e-3**3 / 6.0
    np.testing.assert_allclose(s.pos_m, [1e5 * 0.0625e-12 / 24.0, 1e5 * 1e-12 / 24.0, p5], rtol=1e-12)
    assert traj.duration_s == pytest.approx(0.026, abs=1e-15)
    end = traj.sample(np.array([0.03]))
    assert end.vel_m_s[0] == pytest.approx(0.5 * 0.01 + 0.005 + 0.5 * 0.01, rel=1e-12)  # the third-order one's
    assert abs(end.acc_m_s2[0]) < 1e-12 and abs(end.jerk_m_s3[0]) < 1e-9 and end.snap_m_s4[0] == 0.0


@pytest.mark.parametrize(
    ("traj3", "tau"),
    [(p2p(), 1000.0 / 1e6), (p2p(scan_velocity_m_s=0.01, lead_time_s=0.0), 2.0 * 1000.0 / 1e6)],
)
def test_it_is_the_moving_average_of_the_third_order_position(traj3: JerkProfile, tau: float) -> None:
    """``x4(t) = (1/tau) int_{t-tau}^{t} x3``, by Simpson's rule on the third-order position (a cubic on each
    segment, and Simpson is exact for cubics: the window is split at the segment knots). A triangular
    acceleration switches the jerk from +j_max straight to -j_max, a step of 2 j_max: tau = 2 j_max / s_max."""
    traj4 = snap_limited(traj3, s_max_m_s4=1e6)
    knots = np.concatenate([[0.0], np.cumsum(traj3.durations_s)])
    for t in np.linspace(0.0, traj4.duration_s + 0.01, 157):
        edges = np.unique(np.clip(np.concatenate([[t - tau, t], knots]), t - tau, t))
        total = 0.0
        for a, b in itertools.pairwise(edges):
            p = traj3.sample(np.array([a, 0.5 * (a + b), b])).pos_m
            total += (b - a) / 6.0 * (p[0] + 4.0 * p[1] + p[2])
        assert traj4.sample(np.array([t])).pos_m[0] == pytest.approx(total / tau, rel=1e-11, abs=1e-15)


@pytest.mark.parametrize("traj", CASES)
def test_the_limits_hold_and_the_snap_limit_is_reached(traj: SnapProfile) -> None:
    t = np.arange(0.0, traj.duration_s + 0.01, 1e-5)
    s = traj.sample(t)
    s_max = max(abs(x) for x in traj.snaps_m_s4)
    assert s_max in (1e6, 2e5, 4e4)
    assert np.abs(s.snap_m_s4).max() == pytest.approx(s_max, rel=1e-12)
    j_max = {1e6: 1000.0, 2e5: 1000.0, 4e4: 200.0}[s_max]
    a_max = {1e6: 5.0, 2e5: 5.0, 4e4: 2.0}[s_max]
    assert np.abs(s.jerk_m_s3).max() <= j_max * (1.0 + 1e-12)
    assert np.abs(s.acc_m_s2).max() <= a_max * (1.0 + 1e-12)
    v = np.abs(s.vel_m_s).max()
    assert v <= (0.25 if "point" in traj.name else 0.1) * (1.0 + 1e-12) or v <= 0.01 * (1.0 + 1e-12)


@pytest.mark.parametrize("traj", CASES)
def test_steady_phases_are_steady_and_the_move_ends_where_the_third_order_one_does(traj: SnapProfile) -> None:
    for ph in traj.phases:
        if ph.name in ("scan", "return_scan", "settle", "dwell", "end_dwell"):
            s = traj.sample(np.linspace(ph.t0_s, ph.t1_s, 101)[:-1])  # a phase is [t0, t1)
            np.testing.assert_allclose(s.acc_m_s2, 0.0, atol=1e-12)
            np.testing.assert_allclose(s.vel_m_s, s.vel_m_s[0], rtol=0.0, atol=1e-12)
            assert np.all(s.snap_m_s4 == 0.0)
    starts = [ph.t0_s for ph in traj.phases[1:]]
    ends = [ph.t1_s for ph in traj.phases[:-1]]
    np.testing.assert_allclose(starts, ends, rtol=0.0, atol=1e-15)  # the phases tile the move
    assert traj.phases[-1].t1_s == pytest.approx(traj.duration_s, abs=1e-12)


def test_the_scan_is_shorter_by_tau_and_the_move_longer() -> None:
    traj3 = p2p()
    traj4 = snap_limited(traj3, s_max_m_s4=1e6)
    assert traj4.duration_s == pytest.approx(traj3.duration_s + 1e-3, abs=1e-12)
    scan3, scan4 = traj3.phase("scan"), traj4.phase("scan")
    assert scan4.t0_s == pytest.approx(scan3.t0_s + 1e-3, abs=1e-12) and scan4.t1_s == scan3.t1_s
    end3 = traj3.sample(np.array([traj3.duration_s])).pos_m[0]
    assert traj4.sample(np.array([traj4.duration_s])).pos_m[0] == pytest.approx(end3, rel=1e-12)


def test_a_third_order_profile_has_zero_snap() -> None:
    s = p2p().sample(np.linspace(-0.01, 0.5, 777))
    assert s.snap_m_s4.shape == (777,) and np.all(s.snap_m_s4 == 0.0)


@pytest.mark.parametrize(
    ("s_max", "needle"),
    [(0.0, "finite and > 0"), (-1.0, "finite and > 0"), (float("nan"), "finite"), (1e4, "too low"), (1e-9, "too")],
)
def test_a_bad_snap_limit_is_refused_by_name(s_max: float, needle: str) -> None:
    with pytest.raises(InvalidParameterError, match=f"s_max_m_s4.*{needle}"):
        snap_limited(p2p(), s_max_m_s4=s_max)


def test_a_snap_profile_is_not_limited_twice() -> None:
    with pytest.raises(InvalidParameterError, match="already"):
        snap_limited(CASES[0], s_max_m_s4=1e6)


SCENARIO = """
plant: {type: mass_damper, k: 12, m: 5.3, b: 7.2}
controller: {lowpass: {f_hz: 800, zeta: 0.7}, kp: 5.0e3, fd_hz: 10, fi_hz: 2}
trajectory: {type: scan_and_return, scan_velocity_m_s: 0.1, a_max_m_s2: 2, j_max_m_s3: 200, scan_time_s: 0.2%s}
"""


def test_a_scenario_asks_for_a_fourth_order_reference_with_s_max() -> None:
    third = parse_scenario(safe_load(SCENARIO % "")).trajectory
    fourth = parse_scenario(safe_load(SCENARIO % ", s_max_m_s4: 4.0e+4")).trajectory
    assert type(third) is JerkProfile and isinstance(fourth, SnapProfile)
    assert fourth == snap_limited(third, s_max_m_s4=4e4)
    for bad, needle in ((", s_max_m_s4: -3", "s_max_m_s4"), (", s_max_m_s4: fast", "trajectory.s_max_m_s4")):
        with pytest.raises(ScenarioError, match=needle):
            parse_scenario(safe_load(SCENARIO % bad))


FOURTH_ORDER = {"modal_stage_low_mode": 2e5, "modal_stage_noncollocated": 2e5}
"""The shipped scenarios whose move is snap-limited (m/s^4): the modal stages, whose feedforward has a snap gain."""


def test_the_modal_stages_move_is_fourth_order_and_every_other_third_order() -> None:
    for name in shipped_scenarios():
        traj = load_scenario(name).trajectory
        if name in FOURTH_ORDER:
            assert isinstance(traj, SnapProfile) and max(abs(s) for s in traj.snaps_m_s4) == FOURTH_ORDER[name], name
        else:
            assert type(traj) is JerkProfile, name


def test_a_snap_profile_round_trips_through_its_record() -> None:
    for traj in CASES:
        back = trajectory_from_dict(from_yaml(to_yaml(trajectory_to_dict(traj))))
        assert isinstance(back, SnapProfile) and back == traj
    assert "snaps_m_s4" not in trajectory_to_dict(p2p())

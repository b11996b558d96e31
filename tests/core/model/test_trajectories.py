"""Reference trajectories: analytic derivatives against numerical differentiation, and the phases."""

from __future__ import annotations

import numpy as np
import pytest

from ift_ros.core.model.trajectories import point_to_point, scan_and_return
from ift_ros.errors import InvalidParameterError

TS = 1e-5


@pytest.mark.parametrize(
    "traj",
    [
        point_to_point(scan_velocity_m_s=0.25, a_max_m_s2=5.0, j_max_m_s3=1000.0, scan_time_s=0.1, lead_time_s=0.005),
        point_to_point(scan_velocity_m_s=0.01, a_max_m_s2=5.0, j_max_m_s3=1000.0, scan_time_s=0.1),  # triangular acc
        scan_and_return(scan_velocity_m_s=0.1, a_max_m_s2=2.0, j_max_m_s3=200.0, scan_time_s=0.2),
    ],
)
def test_derivatives_match_numerical_differentiation(traj) -> None:  # type: ignore[no-untyped-def]
    t = np.arange(0.0, traj.duration_s, TS)
    s = traj.sample(t)
    np.testing.assert_allclose(np.gradient(s.pos_m, TS), s.vel_m_s, atol=1e-6 * max(1.0, np.abs(s.vel_m_s).max()))
    np.testing.assert_allclose(np.gradient(s.vel_m_s, TS), s.acc_m_s2, atol=2e-2 * np.abs(s.acc_m_s2).max())
    steady = np.diff(s.jerk_m_s3) == 0
    inner = steady[:-1] & steady[1:]  # central-difference stencils that do not straddle a jerk switch
    acc_d = np.gradient(s.acc_m_s2, TS)[1:-1]
    np.testing.assert_allclose(acc_d[inner], s.jerk_m_s3[1:-1][inner], atol=1e-6 * np.abs(s.jerk_m_s3).max())
    # ends at rest
    end = traj.sample(np.array([traj.duration_s + 0.01]))
    assert abs(end.vel_m_s[0]) < 1e-12 and abs(end.acc_m_s2[0]) < 1e-12


def test_point_to_point_phases_and_scan_velocity() -> None:
    traj = point_to_point(scan_velocity_m_s=0.25, a_max_m_s2=5.0, j_max_m_s3=1000.0, scan_time_s=0.1, lead_time_s=0.005)
    acc, scan = traj.phase("acceleration"), traj.phase("scan")
    assert acc.t1_s == pytest.approx(0.005 + 0.25 / 5.0 + 5.0 / 1000.0)
    t = np.linspace(scan.t0_s, scan.t1_s, 50)
    s = traj.sample(t)
    np.testing.assert_allclose(s.vel_m_s, 0.25, rtol=1e-12)
    np.testing.assert_allclose(s.acc_m_s2, 0.0, atol=1e-12)
    assert traj.sample(np.array([acc.t0_s + 0.02])).acc_m_s2[0] == pytest.approx(5.0)


def test_scan_and_return_goes_back_to_start() -> None:
    traj = scan_and_return(scan_velocity_m_s=0.1, a_max_m_s2=2.0, j_max_m_s3=200.0, scan_time_s=0.2)
    s = traj.sample(np.array([0.0, traj.duration_s]))
    assert s.pos_m[0] == 0.0 and abs(s.pos_m[1]) < 1e-12
    ret = traj.phase("return_scan")
    assert traj.sample(np.array([(ret.t0_s + ret.t1_s) / 2])).vel_m_s[0] == pytest.approx(-0.1)


@pytest.mark.parametrize(
    ("kw", "name"),
    [
        ({"scan_velocity_m_s": 0.0}, "scan_velocity_m_s"),
        ({"scan_velocity_m_s": float("nan")}, "scan_velocity_m_s"),
        ({"scan_time_s": -1.0}, "scan_time_s"),
        ({"a_max_m_s2": 0.0}, "a_max"),
    ],
)
def test_bad_trajectory_parameters(kw: dict[str, float], name: str) -> None:
    args = {"scan_velocity_m_s": 0.1, "a_max_m_s2": 1.0, "j_max_m_s3": 10.0, "scan_time_s": 0.1} | kw
    with pytest.raises(InvalidParameterError, match=name):
        point_to_point(**args)
    with pytest.raises(InvalidParameterError, match="phase"):
        point_to_point(scan_velocity_m_s=0.1, a_max_m_s2=1.0, j_max_m_s3=10.0, scan_time_s=0.1).phase("nope")

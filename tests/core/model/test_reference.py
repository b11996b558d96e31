"""A reference by its parameters: the profile it builds is the stage contract's segments (written out here from
``docs/stage-contract.md``, "Trajectory types and their defaults", as an independent oracle), a scenario's missing
keys take the page's defaults, and a bad number is refused naming ``trajectory.<field>``."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ift_ros.core.model.lti import FloatArray
from ift_ros.core.model.reference import ReferenceSpec
from ift_ros.core.scenario import load_scenario
from ift_ros.errors import InvalidParameterError

TS_S = 1e-4


def page_move(v: float, a: float, j: float, scan: float, rest: float) -> list[tuple[float, float]]:
    """The page's ``move(s, R)``."""
    s, v = math.copysign(1.0, v), abs(v)
    tj, ta = a / j, v / a - a / j
    if v < a * tj:
        tj, ta = math.sqrt(v / j), 0.0
    return [(tj, s * j), (ta, 0.0), (tj, -s * j), (scan, 0.0), (tj, -s * j), (ta, 0.0), (tj, s * j), (rest, 0.0)]


def page_position(segments: list[tuple[float, float]], t: FloatArray) -> FloatArray:
    """Position of the page's constant-jerk segments from rest at 0 (each segment's cubic, written out here apart
    from the code under test); after the end the final state holds."""
    out = np.zeros_like(t)
    p = v = a = 0.0
    t0 = 0.0
    for d, j in segments:
        inside = (t >= t0) & (t < t0 + d)
        tau = t[inside] - t0
        out[inside] = p + v * tau + a * tau**2 / 2 + j * tau**3 / 6
        p, v, a = p + v * d + a * d**2 / 2 + j * d**3 / 6, v + a * d + j * d**2 / 2, a + j * d
        t0 += d
    out[t >= t0] = p + v * (t[t >= t0] - t0)
    return out


@pytest.mark.parametrize(
    ("spec", "segments"),
    [
        (
            ReferenceSpec("scan_and_return", 0.1, 1.0, 100.0, 0.2, lead_time_s=0.02, dwell_time_s=0.05),
            [(0.02, 0.0), *page_move(0.1, 1.0, 100.0, 0.2, 0.05), *page_move(-0.1, 1.0, 100.0, 0.2, 0.05)],
        ),
        (
            ReferenceSpec("point_to_point", 0.25, 5.0, 1000.0, 0.4, lead_time_s=0.005, settle_time_s=0.01),
            [(0.005, 0.0), *page_move(0.25, 5.0, 1000.0, 0.4, 0.01)],
        ),
        (  # negative, triangular acceleration (v < a^2 / j)
            ReferenceSpec("point_to_point", -0.05, 2.0, 400.0, 0.1, lead_time_s=0.0, settle_time_s=0.02),
            [(0.0, 0.0), *page_move(-0.05, 2.0, 400.0, 0.1, 0.02)],
        ),
    ],
)
def test_the_profile_is_the_pages_segments(spec: ReferenceSpec, segments: list[tuple[float, float]]) -> None:
    profile = spec.profile()
    duration = sum(d for d, _ in segments)
    assert profile.duration_s == pytest.approx(duration, abs=1e-12)
    t = np.arange(round(duration / TS_S) + 1, dtype=np.float64) * TS_S
    np.testing.assert_allclose(profile.sample(t).pos_m, page_position(segments, t), rtol=0.0, atol=1e-12)


def test_a_missing_key_takes_the_pages_default() -> None:
    ripple = load_scenario("mass_damper_ripple").reference  # leaves out dwell_time_s and lead_time_s
    assert ripple is not None
    assert (ripple.lead_time_s, ripple.dwell_time_s, ripple.settle_time_s) == (0.02, 0.05, 0.0)
    wafer = load_scenario("wafer_stage").reference
    assert wafer is not None and (wafer.type, wafer.settle_time_s, wafer.dwell_time_s) == ("point_to_point", 0.01, 0.0)


def test_every_shipped_scenario_builds_its_trajectory_from_its_reference() -> None:
    for name in (
        "mass_damper",
        "mass_damper_heavy",
        "mass_damper_quick",
        "mass_damper_ripple",
        "modal_stage_low_mode",
        "modal_stage_noncollocated",
        "wafer_stage",
        "wafer_stage_detuned_notch",
        "wafer_stage_experimental",
        "wafer_stage_ff_fb",
    ):
        sc = load_scenario(name)
        assert sc.reference is not None and sc.reference.profile() == sc.trajectory, name


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"type": "bogus"}, "trajectory.type"),
        ({"scan_velocity_m_s": 0.0}, "trajectory.scan_velocity_m_s"),
        ({"a_max_m_s2": -1.0}, "trajectory.a_max_m_s2"),
        ({"j_max_m_s3": math.nan}, "trajectory.j_max_m_s3"),
        ({"lead_time_s": -1.0}, "trajectory.lead_time_s"),
        ({"settle_time_s": 0.1}, "trajectory.settle_time_s"),
        ({"s_max_m_s4": -1.0}, "trajectory.s_max_m_s4"),
        ({"scan_time_s": 0.0}, "trajectory.scan_time_s"),
    ],
)
def test_a_bad_number_is_refused_naming_the_field(change: dict[str, object], field: str) -> None:
    good = {"type": "scan_and_return", "scan_velocity_m_s": 0.1, "a_max_m_s2": 1.0, "j_max_m_s3": 100.0}
    with pytest.raises(InvalidParameterError, match=field.replace(".", r"\.")):
        ReferenceSpec(**{**good, "scan_time_s": 0.2, "lead_time_s": 0.02, **change}).profile()  # type: ignore[arg-type]

"""Scenario files: shipped ones load; bad ones fail with the key named and build nothing."""

from __future__ import annotations

from pathlib import Path

import pytest

from ift_ros.core.scenario import load_scenario, parse_scenario, safe_load, shipped_scenarios
from ift_ros.errors import ScenarioError

MINIMAL = """
plant: {type: mass_damper, k: 12, m: 5.3, b: 7.2}
controller: {lowpass: {f_hz: 800, zeta: 0.7}, kp: 5.0e3, fd_hz: 10, fi_hz: 2}
trajectory: {type: scan_and_return, scan_velocity_m_s: 0.1, a_max_m_s2: 2, j_max_m_s3: 200, scan_time_s: 0.2}
"""


def test_every_shipped_scenario_loads_and_runs_one_experiment() -> None:
    names = shipped_scenarios()
    assert {"wafer_stage", "wafer_stage_experimental"} <= set(names)
    for name in names:
        sc = load_scenario(name)
        tr = sc.testbed().run(experiment_id=1)
        assert tr.ok and len(tr) == round(sc.trajectory.duration_s / 1e-4) + 1


def test_a_user_can_write_a_new_stage(tmp_path: Path) -> None:
    p = tmp_path / "mine.yaml"
    p.write_text(
        MINIMAL + "ripple: {w0_rad_per_m: 209.4, a: [0.02], b: [0.01]}\ncable: {offset_n: 0.1, slope_n_per_m: 1e-1}\n"
    )
    sc = load_scenario(p)
    assert sc.name == "mine" and sc.stage.ripple is not None and sc.stage.cable is not None
    assert sc.controller.kp == 5e3


def test_yaml_12_floats() -> None:
    assert safe_load("a: 4.42e9\nb: 1e-3\nc: 2.0e4\nd: .5") == {"a": 4.42e9, "b": 1e-3, "c": 2.0e4, "d": 0.5}


@pytest.mark.parametrize(
    ("patch", "needle"),
    [
        ("plant: {type: mass_damper, k: -1, m: 5.3, b: 7.2}", "k="),
        ("plant: {type: rocket}", "plant.type"),
        ("plant: {type: mass_damper, k: 12, m: 5.3, b: 7.2, q: 1}", "unknown key"),
        ("controller: {lowpass: {f_hz: 800, zeta: 0.7}, kp: .nan, fd_hz: 10, fi_hz: 2}", "kp"),
        ("controller: {lowpass: {f_hz: 800, zeta: 0.7}, kp: 'big', fd_hz: 10, fi_hz: 2}", "controller.kp"),
        ("controller: {preset: nope, kp: 1, fd_hz: 10, fi_hz: 2}", "preset"),
        ("trajectory: {type: point_to_point}", "trajectory.scan_velocity_m_s"),
        ("disturbance: {output: [{kind: pink, rms_m: 1e-9}]}", "kind"),
        ("interlocks: {following_error_limit_m: -1}", "following_error_limit_m"),
        ("tuning: {mode: wild}", "mode"),
        ("tuning: {iterations: 0}", "iterations"),
        ("tuning: {feedback: {epsilon_db: -1}}", "epsilon_db"),
        ("tuning: {feedback: {sb_db: 0}}", "sb_db"),
    ],
)
def test_bad_scenarios_name_the_key(patch: str, needle: str) -> None:
    key = patch.split(":")[0]
    lines = [ln for ln in MINIMAL.strip().splitlines() if not ln.startswith(key + ":")]
    with pytest.raises(ScenarioError, match=needle.replace("(", r"\(").replace(".", r"\.")):
        parse_scenario(safe_load("\n".join([*lines, patch])))


def test_missing_and_malformed_files(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="no such scenario"):
        load_scenario(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("plant: [unclosed\n")
    with pytest.raises(ScenarioError, match="not valid YAML"):
        load_scenario(bad)
    top = tmp_path / "list.yaml"
    top.write_text("- 1\n- 2\n")
    with pytest.raises(ScenarioError, match="mapping"):
        load_scenario(top)


def test_yaml_cannot_construct_objects(tmp_path: Path) -> None:
    evil = tmp_path / "evil.yaml"
    marker = tmp_path / "pwned"
    evil.write_text(f"plant: !!python/object/apply:os.system ['touch {marker}']\n")
    with pytest.raises(ScenarioError):
        load_scenario(evil)
    assert not marker.exists()


def test_the_placement_counts_the_averages_of_the_scenarios_own_frf(tmp_path: Path) -> None:
    """``tuning.placement.n_averages`` (behind each peak's confidence) is what the scenario's FRF design gives unless
    the scenario sets it; hand-worked: 10 s at 2 Hz is 99 000 samples after the 0.1 s settle, segments of 5 000
    with half overlap, (99 000 - 2 500) // 2 500 = 38 of them."""
    p = tmp_path / "frf.yaml"
    p.write_text(MINIMAL + "frf: {duration_s: 10.0, resolution_hz: 2.0}\n")
    sc = load_scenario(p)
    assert sc.campaign.placement.n_averages == 38 and "placement.n_averages" in sc.campaign_keys
    p.write_text(MINIMAL + "frf: {duration_s: 10.0, resolution_hz: 2.0}\ntuning: {placement: {n_averages: 12}}\n")
    assert load_scenario(p).campaign.placement.n_averages == 12

"""``ift-ros autotune``: runs a shipped modal stage offline, prints the resonances and stages, writes the JSON;
a bad scenario is refused with its reason."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ift_ros.cli import main


def test_autotune_command_reports_resonances_notches_and_stages(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "autotune.json"
    png = tmp_path / "autotune.png"
    args = ["--scenario", "modal_stage_noncollocated", "--iterations", "2", "--no-progress", "--json", str(out)]
    args += ["--figure", str(png)]
    code = main(["autotune", *args])
    text = capsys.readouterr().out
    assert code == 0, text
    assert "resonances on the measured FRF" in text and "refinement" in text and "stopped: " in text
    data = json.loads(out.read_text())
    trusted = [r["f_hz"] for r in data["resonances"] if r["trusted"]]
    # the stage's modes are at 1180 Hz (non-collocated) and 2350 Hz: both found; the loop is shaped with two
    # filters on no mode (the structure the family oracle finds with the true plant), labelled in the table
    assert any(abs(f / 1180.0 - 1.0) < 0.02 for f in trusted) and any(abs(f / 2350.0 - 1.0) < 0.02 for f in trusted)
    assert all(r["trusted"] for r in data["resonances"] if r["notched"])
    placed = data["controllers"]["placed"]["notches"]
    n_on_modes = sum(r["notched"] for r in data["resonances"])
    assert data["shaping_filters"] == 2 and len(placed) == n_on_modes + 2 and text.count("(shaping)") >= 2
    assert len(data["steps"]) == 4 + 2 + 2 and data["sb_db"] == 6.0  # the feedforward parts and the refinement's
    j = data["cost_e_m2"]
    assert j["final"] < j["start"] / 10.0
    assert data["max_s_frf_db"]["final"] <= 6.0 - 0.5 + 1e-6
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f"figure: {png}" in text


def test_autotune_command_refuses_a_bad_scenario(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("plant: {type: modal, mass_kg: -1}\ncontroller: {}\ntrajectory: {}\n")
    assert main(["autotune", "--scenario", str(bad), "--no-progress"]) == 2
    assert "ift-ros autotune:" in capsys.readouterr().err

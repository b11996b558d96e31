"""``ift-ros study``: runs offline, prints the summary, writes the page; bad arguments are refused by name."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ift_ros.cli import main


def test_study_command_prints_the_summary_and_writes_the_page(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "study"
    code = main(
        ["study", "-n", "2", "--workers", "0", "--iterations", "1", "--seed", "3", "--out", str(out), "--no-progress"]
    )
    text = capsys.readouterr().out
    assert code == 0, text
    assert "converged" in text and "unsafe applied" in text and "2 (seed 3, feedback, 1 iterations)" in text
    assert (out / "study.html").is_file() and (out / "study_sensitivity.png").is_file()
    data = json.loads((out / "study.json").read_text())
    assert data["seed"] == 3 and len(data["cases"]) == 2 and data["runner"] == "serial"


@pytest.mark.parametrize(
    ("args", "name"),
    [
        (["-n", "0"], "n="),
        (["--workers", "-2"], "workers="),
        (["--mass-rel", "1.5"], "mass_rel="),
        (["--damping", "2,1"], "damping_factor="),
        (["--scenario", "no_such_scenario"], "no_such_scenario"),
    ],
)
def test_bad_study_arguments_exit_2_naming_them(
    args: list[str], name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(["study", "--no-progress", "--no-report", "--out", str(tmp_path), *args])
    err = capsys.readouterr().err
    assert code == 2 and name in err, err

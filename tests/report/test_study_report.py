"""The robustness study's page: figures embedded, the summary's figures as the study computed them."""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

import numpy as np
import pytest

from ift_ros.core.scenario import load_scenario
from ift_ros.core.study.study import StudyResult, run_study
from ift_ros.report.figures import study_histogram_data
from ift_ros.report.study import write_study_report


@pytest.fixture(scope="module")
def study() -> StudyResult:
    sc = load_scenario("wafer_stage")
    return run_study(sc, 3, seed=2, campaign=dataclasses.replace(sc.campaign, iterations=2), workers=0)


def test_histogram_data_holds_every_case_and_every_applied_controller(study: StudyResult) -> None:
    d = study_histogram_data(study)
    assert d["improvement"].tolist() == [c.improvement for c in study.cases]
    assert len(d["true_max_s_db"]) == study.summary.applied
    assert float(np.max(d["true_max_s_db"])) == study.summary.worst_true_max_s_db


def test_page_is_self_contained_with_both_figures_and_every_case(study: StudyResult, tmp_path: Path) -> None:
    page = write_study_report(study, tmp_path)
    text = page.read_text()
    assert len(re.findall(r'<img src="data:image/png;base64,[A-Za-z0-9+/=]+"', text)) == 2
    assert 'id="fig-improvement"' in text and 'id="fig-sensitivity"' in text
    assert "http" not in text.replace("http-equiv", "")
    assert text.count("<tr") == 13 + 1 + len(study.cases)  # the summary rows, the cases head row, one per case
    s = study.summary
    assert f"<b>{s.unsafe_applied}</b> (in {s.cases_with_unsafe} cases; {s.unstable_applied} unstable)" in text
    data = json.loads((tmp_path / "study.json").read_text())
    assert data["summary"]["n"] == 3 and len(data["cases"]) == 3
    assert data["cases"][1]["applied_max_s_db"] == list(study.cases[1].applied_max_s_db)

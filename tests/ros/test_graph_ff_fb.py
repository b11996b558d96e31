"""Feedforward and feedback in one campaign through the graph: ``/tuner/campaign`` with mode
``feedforward+feedback`` repeats the offline campaign (same seed, same ids) to 1e-9, every feedback set it applied
passed the FRF gate, and its bag re-tunes exactly."""

from __future__ import annotations

from pathlib import Path

import pytest

from ift_ros.core.scenario import load_scenario
from ift_ros.core.study.crosscheck import RESIMULATED_REL_TOLERANCE as RESIMULATED
from ift_ros.core.study.crosscheck import compare
from ift_ros.core.tune.campaign import COMBINED_MODE, run_campaign
from ift_ros.ros.tools.bag_campaign import retune
from ift_ros.testing.graphs import cli_tune, launched

pytestmark = pytest.mark.ros


def test_feedforward_and_feedback_in_one_campaign_through_the_graph(domain_id: int, tmp_path: Path) -> None:
    sc = load_scenario("wafer_stage_ff_fb")
    with launched(domain_id, "--scenario", "wafer_stage_ff_fb", "--single-process"):
        code, res, out = cli_tune(domain_id, "--mode", COMBINED_MODE, "--iterations", "10", tmp=tmp_path)
        assert code == 0, out
        again = retune(Path(res["bag_path"]))  # the bag lives as long as the launched graph's directory
    assert again.reproduces, again.summary()
    assert res["parameter_names"] == ["ff_acc", "ff_vel", "kp", "fd_hz", "fi_hz"]
    hist = res["history"]
    assert [len(r["parameters"]) for r in hist] == [2] * 3 + [3] * 10 + [2] * 2
    eps = sc.campaign.feedback.epsilon_db
    assert all(r["g_next_db"] <= eps for r in hist[3:13] if r["accepted"])
    offline = run_campaign(sc.rig(), sc.campaign)
    assert compare(res["final_parameters"], offline.rho_history[-1], rel_tolerance=RESIMULATED).ok
    for rec, step in zip(hist, offline.steps, strict=True):
        same = compare(
            rec["parameters_next"],
            step.rho_next,
            decisions=([rec["accepted"]], [step.accepted]),
            rel_tolerance=RESIMULATED,
        )
        assert same.ok, same.describe()
    assert compare([res["final_cost_e"]], [offline.final_cost_e], rel_tolerance=RESIMULATED).ok

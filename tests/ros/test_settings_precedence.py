"""The user's own settings hold through the graph: defaults < scenario < --params-file < request.

A scenario file's bound (a constant the user tightened, or a curve) is what a campaign started with no override runs
against, through the launcher, the ``/tuner/campaign`` action and ``ift-ros tune``; the parameter sequence is the
offline campaign's of that file (1e-9); the result says every setting's value and where it came from.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ift_ros.core.scenario import Scenario, load_scenario
from ift_ros.core.tune.campaign import run_campaign
from ift_ros.core.tune.ift import SensitivityBound
from ift_ros.testing.graphs import cli_tune, launched

pytestmark = pytest.mark.ros

SHIPPED = Path(__file__).parents[2] / "ift_ros" / "scenarios" / "wafer_stage.yaml"
F_TRUE = np.logspace(0, np.log10(4999), 6000)
CURVE = [[1.0, 7.0], [150.0, 7.0], [400.0, 8.0], [5000.0, 8.5]]


def _user_scenario(tmp_path: Path, sb: str) -> Path:
    text = SHIPPED.read_text()
    assert "    sb_db: 9.5\n" in text
    path = tmp_path / "user_stage.yaml"
    path.write_text(text.replace("    sb_db: 9.5\n", f"    sb_db: {sb}\n"))
    return path


def _true_max_s_minus_bound_db(sc: Scenario, rho: list[float], bound: SensitivityBound) -> float:
    """max over f of |S|_dB - S_b(f) on the true plant, computed here from scipy's freqz of the plant and
    controller sections (the test may look at the plant; the tuner may not)."""
    import scipy.signal as sig

    from ift_ros.core.model.controllers import realise

    w = 2 * np.pi * F_TRUE * sc.stage.plant.ts_s
    c = np.prod([sig.freqz(s[:3], s[3:], worN=w)[1] for s in realise(sc.controller.with_feedback(rho)).sos], axis=0)
    ss = sc.stage.plant.ss
    num, den = sig.ss2tf(ss.a, ss.b.reshape(-1, 1), ss.c.reshape(1, -1), np.atleast_2d(ss.d))
    p = sig.freqz(num[0], den, worN=w)[1]
    s_db = 20 * np.log10(np.abs(1 / (1 + c * p)))
    return float(np.max(s_db - bound.at(F_TRUE)))


def _history(res: dict[str, Any]) -> np.ndarray:
    return np.vstack([res["history"][0]["parameters"], *[r["parameters_next"] for r in res["history"]]])


def test_the_scenarios_bound_holds_through_the_graph_and_a_request_overrides_it(domain_id: int, tmp_path: Path) -> None:
    path = _user_scenario(tmp_path, "7.5")
    sc = load_scenario(path)
    with launched(domain_id, "--scenario", str(path)):
        code, res, out = cli_tune(domain_id, "--mode", "feedback", "--iterations", "10", tmp=tmp_path)
        assert code == 0 and res["success"], out
        used = res["settings"]
        assert used["feedback.sb_db"] == {"value": 7.5, "source": "scenario"}, used["feedback.sb_db"]
        assert used["iterations"] == {"value": 10, "source": "request"}
        assert used["feedback.epsilon_db"]["source"] == "scenario" and used["feedback.h_rel"]["source"] == "default"
        assert "feedback.sb_db 7.5 dB (scenario)" in res["message"]
        hist = _history(res)
        offline = run_campaign(sc.rig(), dataclasses.replace(sc.campaign, iterations=10))
        np.testing.assert_allclose(hist, offline.rho_history, rtol=1e-9, atol=0)
        eps = sc.campaign.feedback.epsilon_db
        assert all(r["g_next_db"] <= eps for r in res["history"] if r["accepted"])
        # the tightened bound was the campaign's: true max|S| <= 7.5 + epsilon (9.53 dB had 9.5 dB been used)
        assert _true_max_s_minus_bound_db(sc, list(hist[-1]), SensitivityBound(7.5)) <= eps

        code, res, out = cli_tune(domain_id, "--mode", "feedback", "--iterations", "2", "--sb-db", "8.0", tmp=tmp_path)
        assert code == 0 and res["success"], out
        assert res["settings"]["feedback.sb_db"] == {"value": 8.0, "source": "request"}
        assert "feedback.sb_db 8 dB (request)" in res["message"]
        assert all(r["g_next_db"] <= eps for r in res["history"] if r["accepted"])


def test_a_curve_and_a_params_file_hold_through_the_graph(domain_id: int, tmp_path: Path) -> None:
    """A frequency-varying S_b(f) from the scenario is never flattened; a --params-file's tuning.* setting lies
    between the scenario and the request."""
    path = _user_scenario(tmp_path, str(CURVE))
    params_file = tmp_path / "tuner.yaml"
    params_file.write_text("/tuner:\n  ros__parameters:\n    tuning:\n      feedback:\n        epsilon_db: 0.4\n")
    sc = load_scenario(path)
    assert sc.campaign.feedback.bound.is_curve
    with launched(domain_id, "--scenario", str(path), "--params-file", str(params_file)):
        code, res, out = cli_tune(domain_id, "--iterations", "6", tmp=tmp_path)
        assert code == 0 and res["success"], out
        used = res["settings"]
        assert used["feedback.sb_db"] == {"value": CURVE, "source": "scenario"}
        assert used["feedback.epsilon_db"] == {"value": 0.4, "source": "parameter"}
        assert used["mode"] == {"value": "feedback", "source": "scenario"}
        fb = dataclasses.replace(sc.campaign.feedback, epsilon_db=0.4)
        offline = run_campaign(sc.rig(), dataclasses.replace(sc.campaign, iterations=6, feedback=fb))
        hist = _history(res)
        np.testing.assert_allclose(hist, offline.rho_history, rtol=1e-9, atol=0)
        assert all(r["g_next_db"] <= 0.4 for r in res["history"] if r["accepted"])
        assert _true_max_s_minus_bound_db(sc, list(hist[-1]), sc.campaign.feedback.bound) <= 0.4 + 0.1

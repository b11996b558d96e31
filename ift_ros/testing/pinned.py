"""The pinned campaigns: shipped scenarios with their fixed seeds, recomputed and judged against their record in
``pinned_results.json`` by the one rule of :func:`ift_ros.core.study.crosscheck.compare` (same decisions; parameters
and costs bit for bit or within its relative tolerance).

``scripts/pin_results.py`` writes the record; re-pin only when a change of the results is intended (and update
the README's figures with it).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ift_ros.core.scenario import load_scenario
from ift_ros.core.study.cases import PlantVariations, sample_case
from ift_ros.core.study.study import run_case
from ift_ros.core.tune.campaign import run_campaign
from ift_ros.core.tune.tuning import CampaignResult

PINNED_PATH = Path(__file__).resolve().parents[2] / "tests" / "core" / "study" / "pinned_results.json"
"""The record, in the source checkout beside the test that judges it (tests/core/study/test_pinned_results.py)."""


def campaign_record(res: CampaignResult) -> dict[str, Any]:
    """What is pinned of a campaign: the parameter sequence, the decisions and the costs (one row: each cost is
    judged relative to itself)."""
    return {
        "rho_history": res.rho_history.tolist(),
        "decisions": [[bool(s.accepted), int(s.inner_iterations)] for s in res.steps],
        "costs": [[*(float(s.cost_e) for s in res.steps), float(res.final_cost_e)]],
    }


def _campaign(scenario: str, **changes: Any) -> Callable[[], dict[str, Any]]:
    def run() -> dict[str, Any]:
        sc = load_scenario(scenario)
        settings = sc.campaign
        if "constrained" in changes:
            fb = dataclasses.replace(settings.feedback, constrained=changes.pop("constrained"))
            settings = dataclasses.replace(settings, feedback=fb)
        return campaign_record(run_campaign(sc.rig(), dataclasses.replace(settings, **changes)))

    return run


def _study_case(index: int) -> Callable[[], dict[str, Any]]:
    """A case of the README's study (seed 0, default variations, the scenario's campaign)."""

    def run() -> dict[str, Any]:
        sc = load_scenario("wafer_stage")
        r = run_case(sc, sample_case(index, seed=0, variations=PlantVariations(), n_components=2), sc.campaign)
        return {  # the true max|S| of every applied set (dB) stands where a campaign's parameters do
            "rho_history": [list(r.applied_max_s_db)],
            "decisions": [[r.stopped, r.completed, r.unsafe_applied, list(r.applied_stable)]],
            "costs": [[r.cost_before_m2, r.cost_after_m2]],
        }

    return run


PINNED: dict[str, Callable[[], dict[str, Any]]] = {
    "wafer_stage feedback": _campaign("wafer_stage"),
    "wafer_stage feedback unconstrained": _campaign("wafer_stage", constrained=False),
    "mass_damper feedforward": _campaign("mass_damper", mode="feedforward"),
    "mass_damper_heavy feedforward": _campaign("mass_damper_heavy", mode="feedforward"),
    "mass_damper_ripple ripple": _campaign("mass_damper_ripple", mode="ripple"),
    "wafer_stage_ff_fb feedforward+feedback": _campaign("wafer_stage_ff_fb"),
    "study seed 0 case 132": _study_case(132),
    "study seed 0 case 159": _study_case(159),
}
"""Name -> the computation of its record."""


def load_pinned() -> dict[str, dict[str, Any]]:
    return dict(json.loads(PINNED_PATH.read_text()))

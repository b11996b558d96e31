#!/usr/bin/env python3
"""Autotune against its targets: the shipped modal stages and a study of random modal stages.

For each shipped modal stage: the resonances found against the stage's modes, ``J_e`` of the start, the placed
and the final controller and of the oracle (the best controller of the same structure found with the true plant,
:mod:`ift_ros.core.study.oracle`), and the largest ``|S|`` of every applied controller on the true plant, judged by
python-control alone (``ift_ros/testing/judge.py``). The same campaign without refining the notches' frequencies shows
whether tuning them ever ends worse. Then ``--study N`` cases of the modal study from ``--first`` on: the stages,
disturbances and safe starts of ``ift-ros study --scenario modal_stage_low_mode --seed S``
(:class:`~ift_ros.core.study.cases.ModalVariations`), each applied controller judged again by python-control and
the first ``--study-oracle`` of them measured against the oracle.

``J_e`` everywhere is :func:`~ift_ros.core.study.oracle.evaluation_cost`: the mean over four fixed disturbance
realisations that no campaign uses, so every controller is judged on the same data.

Usage: ``.venv/bin/python benchmarks/autotune_bench.py [--study N] [--first I] [--seed S] [--iterations K]
[--out FILE]``

Writes ``out/autotune_bench.json`` (``--out`` to change it).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from ift_ros.core.model.controllers import ControllerParams
from ift_ros.core.model.modal import ModalStage, parse_modal_stage
from ift_ros.core.scenario import Scenario, load_scenario, safe_load
from ift_ros.core.study.cases import modal_case_scenario
from ift_ros.core.study.oracle import best_controller, evaluation_cost
from ift_ros.core.tune.autotune import AUTOTUNE_MODE, refined_names, run_autotune
from ift_ros.core.tune.campaign import CampaignSettings
from ift_ros.testing.judge import judge, plant_response

SHIPPED = ("modal_stage_low_mode", "modal_stage_noncollocated")


def true_peaks_db(stage: ModalStage, ts_s: float) -> list[float]:
    """Each mode's peak above the rigid-body line ``1/(m w^2)`` on the true plant (dB), within +-5 % of it."""
    out = []
    for md in stage.modes:
        f = np.linspace(0.95 * md.f_hz, 1.05 * md.f_hz, 2001)
        mag = np.abs(plant_response(stage, f, ts_s)) * stage.mass_kg * (2 * np.pi * f) ** 2
        out.append(float(20 * np.log10(np.max(mag))))
    return out


def oracle_starts(placed: ControllerParams, final: ControllerParams) -> list[ControllerParams]:
    """The oracle's optimiser starts: the placed set, the final one, and the final one with kp and fi moved."""
    extra = [replace(final, kp=final.kp * k, fi_hz=final.fi_hz * g) for k, g in ((0.8, 0.6), (0.9, 1.6))]
    return [placed, final, *extra]


def run_case(
    label: str,
    scenario: Scenario,
    stage: ModalStage,
    campaign: CampaignSettings,
    *,
    with_oracle: bool = True,
    compare_fixed_notches: bool = True,
) -> dict[str, Any]:
    """One autotune campaign on ``scenario`` (its true modal ``stage`` known to the judge only), measured."""
    fb = campaign.feedback
    t0 = time.perf_counter()
    res = run_autotune(scenario.rig(), campaign)
    wall = time.perf_counter() - t0

    def ev(p: ControllerParams) -> float:
        return evaluation_cost(scenario.stage, scenario.trajectory, p, fb.window)

    verdicts = [judge(stage, p) for p in res.applied]
    worst = max((v.max_s_db for v in verdicts), default=float("nan"))
    unsafe = sum(1 for v in verdicts if not v.stable or v.max_s_db > fb.bound.constant_db + fb.epsilon_db)
    out: dict[str, Any] = {
        "case": label,
        "stopped": res.stopped,
        "wall_s": round(wall, 1),
        "iterations": len(res.steps),
        "applied": len(res.applied),
        "unsafe_applied": unsafe,
        "worst_true_s_db": worst,
        "j_start": ev(res.start),
        "j_placed": ev(res.placed) if res.placement is not None else float("nan"),
        "j_final": ev(res.final),
        "modes": [[m.f_hz, m.damping, m.gain, m.collocated] for m in stage.modes],
        "true_peaks_db": true_peaks_db(stage, scenario.stage.ts_s),
    }
    if res.placement is not None:
        found = [r.f_hz for r in res.placement.resonances if r.trusted]
        out["found_hz"] = found
        out["refused"] = sum(1 for r in res.placement.resonances if not r.trusted)
        out["notched_hz"] = [n.fz_hz for n in res.placed.notches]
        errs = []
        for m, peak in zip(stage.modes, out["true_peaks_db"], strict=True):
            if peak >= 6.0:
                errs.append(min((abs(f / m.f_hz - 1.0) for f in found), default=math.inf))
        out["max_frequency_error"] = max(errs, default=0.0)
        out["mass_fit_kg"] = res.placement.rigid.mass_kg
    out["improvement"] = out["j_start"] / out["j_final"]
    if with_oracle and res.placement is not None:
        names = refined_names(len(res.placed.notches))
        t1 = time.perf_counter()
        orc = best_controller(
            scenario.stage,
            scenario.trajectory,
            oracle_starts(res.placed, res.final),
            names,
            fb.bound,
            margin_db=campaign.placement.margin_db,
            window=fb.window,
            notch_ratio_max=campaign.autotune.notch_ratio_max,
        )
        out["j_oracle"] = orc.cost_e
        out["oracle_true_s_db"] = judge(stage, orc.params).max_s_db
        out["oracle_s"] = round(time.perf_counter() - t1, 1)
        out["final_over_oracle"] = out["j_final"] / orc.cost_e
    if compare_fixed_notches and res.placed.notches:
        fixed = run_autotune(scenario.rig(), replace(campaign, autotune=replace(campaign.autotune, tune_notches=False)))
        out["j_final_fixed_notches"] = ev(fixed.final)
        out["unsafe_applied_fixed_notches"] = sum(
            1
            for p in fixed.applied
            if not (v := judge(stage, p)).stable or v.max_s_db > fb.bound.constant_db + fb.epsilon_db
        )
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--study", type=int, default=0, help="random modal stages to run (default 0)")
    ap.add_argument("--first", type=int, default=0, help="the study's first case index (default 0)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--iterations", type=int, default=12, help="refinement iterations (default 12, the shipped stages')"
    )
    ap.add_argument("--study-oracle", type=int, default=8, help="study cases that also get an oracle (default 8)")
    ap.add_argument("--skip-shipped", action="store_true")
    ap.add_argument("--out", default="out/autotune_bench.json")
    a = ap.parse_args(argv)
    results: dict[str, Any] = {"shipped": [], "study": [], "seed": a.seed, "iterations": a.iterations}
    for name in () if a.skip_shipped else SHIPPED:
        sc = load_scenario(name)
        stage = parse_modal_stage(safe_load(Path(sc.source).read_text())["plant"])
        r = run_case(name, sc, stage, replace(sc.campaign, mode=AUTOTUNE_MODE, iterations=a.iterations))
        results["shipped"].append(r)
        print(json.dumps(r, default=float), flush=True)
    template = load_scenario("modal_stage_low_mode")
    for i in range(a.first, a.first + a.study):
        sc, stage = modal_case_scenario(template, a.seed, i)
        st = replace(sc.campaign, mode=AUTOTUNE_MODE, iterations=a.iterations)
        oracle = i < a.first + a.study_oracle
        r = run_case(f"case{i}", sc, stage, st, with_oracle=oracle, compare_fixed_notches=False)
        results["study"].append(r)
        print(json.dumps(r, default=float), flush=True)
    summary(results)
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(results, indent=1, default=float))
    return 0


def summary(results: dict[str, Any]) -> None:
    print("\nshipped stages")
    print("| stage | modes found (max error) | J_e start | placed | final | oracle | final/oracle | start/final |"
          " final, notches fixed | worst true max|S| | applied over Sb+eps |")  # fmt: skip
    for r in results["shipped"]:
        print(
            f"| {r['case']} | {len(r.get('found_hz', []))} ({100 * r.get('max_frequency_error', math.nan):.2f} %) "
            f"| {r['j_start']:.3g} | {r['j_placed']:.3g} | {r['j_final']:.3g} | {r.get('j_oracle', math.nan):.3g} "
            f"| {r.get('final_over_oracle', math.nan):.3f} | {r['improvement']:.1f} "
            f"| {r.get('j_final_fixed_notches', math.nan):.3g} | {r['worst_true_s_db']:.2f} dB "
            f"| {r['unsafe_applied']} of {r['applied']} |"
        )
    st = results["study"]
    if st:
        n = len(st)
        unsafe = sum(r["unsafe_applied"] for r in st)
        applied = sum(r["applied"] for r in st)
        better = sum(1 for r in st if r["improvement"] > 1.0)
        ratios = [r["final_over_oracle"] for r in st if "final_over_oracle" in r]
        imp = [r["improvement"] for r in st]
        errs = [r["max_frequency_error"] for r in st if "max_frequency_error" in r]
        print(f"\nstudy: N = {n}, applied controllers over S_b + epsilon on the true plant: {unsafe} of {applied}")
        print(
            f"  better than the start: {better} of {n}; J_e start/final median {np.median(imp):.1f}, min {min(imp):.1f}"
        )
        if ratios:
            print(f"  final/oracle over {len(ratios)} cases: median {np.median(ratios):.3f}, max {max(ratios):.3f}")
        if errs:
            print(f"  largest frequency error of a >= 6 dB mode: {100 * max(errs):.2f} %")


if __name__ == "__main__":
    raise SystemExit(main())

#!/usr/bin/env python3
"""Autotune against an independent yardstick: the best controller of the whole family found with the true plant.

For each shipped modal stage: one autotune campaign (the scenario's, ``--iterations`` refinement iterations), then
:func:`~ift_ros.core.study.family_oracle.family_oracle` on the same stage, bound, margin, window and realisations,
never seeded with the campaign's result: the best ``PID x LP x`` up to two filters, and the best plain ``PID x LP``
(0 filters). Every ``J_e`` is :func:`~ift_ros.core.study.oracle.evaluation_cost` (full simulation, the mean over the
four fixed realisations), and again on 16 held-out ones, with the scenario's feedforward kept as autotune keeps it,
and with each feedback's least-squares feedforward. Each pick is judged on the true plant by python-control alone
(``tests/judge.py``), and the fast error path is compared with the full simulation on the controllers reported.

Usage: ``.venv/bin/python scripts/family_oracle_bench.py [--maxiter G] [--popsize P] [--seed S] [--out FILE]``
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ift_ros.core.model.controllers import ControllerParams
from ift_ros.core.model.modal import parse_modal_stage
from ift_ros.core.scenario import load_scenario, safe_load
from ift_ros.core.study.family_oracle import FamilyProblem, FastEvaluator, family_oracle
from ift_ros.core.study.oracle import evaluation_cost
from ift_ros.core.tune.autotune import AUTOTUNE_MODE, run_autotune
from tests.judge import judge

SHIPPED = ("modal_stage_low_mode", "modal_stage_noncollocated")
HOLDOUT_IDS = tuple(range(910_001, 910_017))
"""Realisations neither the oracle nor any campaign uses: the oracle is fitted to the evaluation ids, and ``J_e`` on
these says how much of its lead is that fit."""


def describe(p: ControllerParams) -> dict[str, Any]:
    """The feedback of ``p`` as plain numbers."""
    return {
        "kp": p.kp,
        "fd_hz": p.fd_hz,
        "fi_hz": p.fi_hz,
        "lp_f_hz": p.lowpass.f_hz,
        "lp_zeta": p.lowpass.zeta,
        "notches": [[n.fz_hz, n.zeta_z, n.fp_hz, n.zeta_p] for n in p.notches],
        "ff_acc": p.ff_acc,
        "ff_vel": p.ff_vel,
    }


def run_stage(name: str, a: argparse.Namespace) -> dict[str, Any]:
    sc = load_scenario(name)
    stage = parse_modal_stage(safe_load(Path(sc.source).read_text())["plant"])
    campaign = replace(sc.campaign, mode=AUTOTUNE_MODE, iterations=a.iterations)
    fb = campaign.feedback
    t0 = time.perf_counter()
    res = run_autotune(sc.rig(), campaign)
    wall_autotune = time.perf_counter() - t0

    def full(p: ControllerParams) -> float:
        return evaluation_cost(sc.stage, sc.trajectory, p, fb.window)

    problem = FamilyProblem(
        sc.stage,
        sc.trajectory,
        sc.controller,
        fb.bound,
        campaign.placement.margin_db,
        fb.window,
        notch_ratio_max=campaign.autotune.notch_ratio_max,
        feedforward=a.feedforward,
    )
    orc = family_oracle(problem, seed=a.seed, maxiter=a.maxiter, popsize=a.popsize, finishes=a.finishes)
    assert orc.plain is not None

    def kept(p: ControllerParams) -> ControllerParams:
        return replace(p, ff_acc=sc.controller.ff_acc, ff_vel=sc.controller.ff_vel)

    plain, family = kept(orc.plain.params), kept(orc.best.params)
    j_final = full(res.final)
    ev = FastEvaluator(sc.stage, sc.trajectory, sc.controller, fb.window)
    fit_final = ev.least_squares(res.final)
    j_final_ls = full(replace(res.final, ff_acc=fit_final.ff_acc, ff_vel=fit_final.ff_vel))
    fit_plain = ev.least_squares(plain)
    j_plain_ls = full(replace(plain, ff_acc=fit_plain.ff_acc, ff_vel=fit_plain.ff_vel))

    def holdout(p: ControllerParams) -> float:
        return evaluation_cost(sc.stage, sc.trajectory, p, fb.window, HOLDOUT_IDS)

    h_final, h_family, h_plain = holdout(res.final), holdout(family), holdout(plain)
    agreement = []
    for p in (res.final, *(kept(s.params) for s in orc.structures)):
        jf = full(p)
        agreement.append(abs(ev.cost(p) - jf) / jf)
    ls_agreement = [abs(fit_final.cost_e - j_final_ls) / j_final_ls, abs(fit_plain.cost_e - j_plain_ls) / j_plain_ls]
    structures = []
    for s in orc.structures:
        v = judge(stage, s.params)
        structures.append(
            {
                "n_filters": s.n_filters,
                "j_e": s.cost_e,
                "j_e_full": full(s.params),
                "study_judge_max_s_db": s.judged.max_s_db,
                "python_control_max_s_db": v.max_s_db,
                "python_control_stable": v.stable,
                "evaluations": s.evaluations,
                "candidates": s.candidates,
                "wall_s": round(s.wall_s, 1),
                "params": describe(s.params),
            }
        )
    return {
        "stage": name,
        "autotune_wall_s": round(wall_autotune, 1),
        "autotune_notches": len(res.final.notches),
        "j_final": j_final,
        "j_final_ls_ff": j_final_ls,
        "final_params": describe(res.final),
        "final_python_control_max_s_db": judge(stage, res.final).max_s_db,
        "j_family": orc.cost_e_kept,
        "family_filters": orc.best.n_filters,
        "j_family_ls_ff": orc.cost_e_least_squares,
        "family_ls_ff": [orc.feedforward_least_squares.ff_acc, orc.feedforward_least_squares.ff_vel]
        if orc.feedforward_least_squares is not None
        else None,
        "j_plain": full(plain),
        "j_plain_ls_ff": j_plain_ls,
        "final_over_family": j_final / orc.cost_e_kept,
        "final_over_plain": j_final / full(plain),
        "final_ls_over_family_ls": j_final_ls / orc.cost_e_least_squares,
        "holdout_j_final": h_final,
        "holdout_j_family": h_family,
        "holdout_j_plain": h_plain,
        "holdout_final_over_family": h_final / h_family,
        "holdout_final_over_plain": h_final / h_plain,
        "oracle_wall_s": round(orc.wall_s, 1),
        "fast_path_max_rel_diff": max(agreement),
        "ls_superposition_max_rel_diff": max(ls_agreement),
        "structures": structures,
        "settings": {
            "seed": a.seed,
            "maxiter": a.maxiter,
            "popsize": a.popsize,
            "finishes": a.finishes,
            "feedforward": a.feedforward,
        },
    }


def table(rows: list[dict[str, Any]]) -> str:
    lines = [
        "| stage | J_e autotune final [m^2] | family oracle (filters) | final / family | best plain PID x LP "
        "| final / plain | held-out realisations: final / family, final / plain "
        "| with least-squares feedforward: final, family, final / family | oracle wall | fast path vs simulation |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        lines.append(
            f"| `{r['stage']}` | {r['j_final']:.3g} | {r['j_family']:.3g} ({r['family_filters']}) "
            f"| {r['final_over_family']:.2f} | {r['j_plain']:.3g} | {r['final_over_plain']:.2f} "
            f"| {r['holdout_final_over_family']:.2f}, {r['holdout_final_over_plain']:.2f} "
            f"| {r['j_final_ls_ff']:.3g}, {r['j_family_ls_ff']:.3g}, {r['final_ls_over_family_ls']:.2f} "
            f"| {r['oracle_wall_s']:.0f} s | {r['fast_path_max_rel_diff']:.1e} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iterations", type=int, default=12, help="autotune refinement iterations (default 12)")
    ap.add_argument("--maxiter", type=int, default=20, help="differential evolution generations (default 20)")
    ap.add_argument("--popsize", type=int, default=8, help="population per variable (default 8)")
    ap.add_argument("--finishes", type=int, default=3, help="SLSQP finishes per structure (default 3)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--feedforward",
        choices=("kept", "least_squares"),
        default="kept",
        help="the search's feedforward: the scenario's (kept by autotune; default) or each candidate's least squares",
    )
    ap.add_argument("--stage", action="append", help="a shipped stage (default both)")
    ap.add_argument("--out", default="out/family_oracle_bench.json")
    a = ap.parse_args(argv)
    rows = []
    for name in a.stage or SHIPPED:
        r = run_stage(name, a)
        rows.append(r)
        print(json.dumps(r, default=float), flush=True)
    print()
    print(table(rows))
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(rows, indent=1, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

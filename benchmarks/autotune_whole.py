#!/usr/bin/env python3
"""The whole controller against the feedback alone: autotune's feedforward parts measured on the shipped modal stages.

For each shipped modal stage, four campaigns from the scenario's safe start (``--iterations`` refinement
iterations each):

* ``feedback, third order``: the feedback alone (both feedforward parts 0) on the stage's move without its snap
  limit: autotune as it is without the feedforward parts;
* ``feedback``: the feedback alone on the scenario's snap-limited move;
* ``whole``: the scenario's settings (the feedforward before the refinement and after it);
* ``feedforward after only``: all the feedforward iterations after the refinement.

Each final controller's ``J_e`` is :func:`~ift_ros.core.study.oracle.evaluation_cost` (the mean over the fixed
evaluation realisations) on its own move, and again on the stage without its disturbance (every bit of that error
comes from the reference): their ratio is the reference-induced share. Every controller each campaign applied is
judged on the true plant by python-control alone (``ift_ros/testing/judge.py``) against ``S_b + epsilon``.

Usage: ``.venv/bin/python benchmarks/autotune_whole.py [--iterations K] [--stage NAME ...] [--out FILE]``

Writes ``docs/bench/autotune_whole.json`` (``--out`` to change it).
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from ift_ros.core.emulate.rig import InProcessRig
from ift_ros.core.model.disturbances import DisturbanceModel
from ift_ros.core.model.modal import parse_modal_stage
from ift_ros.core.model.trajectories import JerkProfile
from ift_ros.core.scenario import Scenario, load_scenario, parse_scenario, safe_load
from ift_ros.core.study.oracle import evaluation_cost
from ift_ros.core.tune.autotune import AUTOTUNE_MODE, run_autotune
from ift_ros.testing.judge import judge

SHIPPED = ("modal_stage_low_mode", "modal_stage_noncollocated")


def third_order(sc: Scenario) -> JerkProfile:
    """The scenario's move without its snap limit (``trajectory.s_max_m_s4`` left out of its file)."""
    d = safe_load(Path(sc.source).read_text())
    d["trajectory"].pop("s_max_m_s4", None)
    return parse_scenario(d).trajectory


def run(
    sc: Scenario, trajectory: JerkProfile, before: int | None, after: int | None, iterations: int
) -> dict[str, Any]:
    """One campaign from the scenario's start on ``trajectory``; ``None``: the scenario's part."""
    at = sc.campaign.autotune
    at = replace(
        at,
        feedforward_before=at.feedforward_before if before is None else before,
        feedforward_after=at.feedforward_after if after is None else after,
    )
    campaign = replace(sc.campaign, mode=AUTOTUNE_MODE, iterations=iterations, autotune=at)
    rig = InProcessRig(type(sc.testbed())(sc.stage, trajectory, sc.controller), sc.frf)
    t0 = time.perf_counter()
    res = run_autotune(rig, campaign)
    wall = time.perf_counter() - t0
    window = sc.campaign.feedback.window
    quiet = replace(sc.stage, disturbance=DisturbanceModel())
    j = evaluation_cost(sc.stage, trajectory, res.final, window)
    j_ref = evaluation_cost(quiet, trajectory, res.final, window)
    stage = parse_modal_stage(safe_load(Path(sc.source).read_text())["plant"])
    fb = sc.campaign.feedback
    worst = max(judge(stage, p).max_s_db for p in res.applied) if res.applied else float("nan")
    f = res.final
    return {
        "feedforward_before": at.feedforward_before,
        "feedforward_after": at.feedforward_after,
        "j_e": j,
        "j_e_reference": j_ref,
        "reference_share": j_ref / j,
        "applied": len(res.applied),
        "worst_true_max_s_db": worst,
        "over_bound": sum(1 for p in res.applied if judge(stage, p).max_s_db > fb.bound.constant_db + fb.epsilon_db),
        "final": {
            "kp": f.kp,
            "fd_hz": f.fd_hz,
            "fi_hz": f.fi_hz,
            "lp_f_hz": f.lowpass.f_hz,
            "notches": [[n.fz_hz, n.fp_hz] for n in f.notches],
            "ff_acc": f.ff_acc,
            "ff_vel": f.ff_vel,
            "ff_jerk": f.ff_jerk,
            "ff_snap": f.ff_snap,
        },
        "wall_s": round(wall, 1),
        "stopped": res.stopped,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iterations", type=int, default=12, help="refinement iterations (default 12)")
    ap.add_argument("--stage", action="append", help="a shipped stage (default both)")
    ap.add_argument("--out", default="docs/bench/autotune_whole.json")
    a = ap.parse_args(argv)
    rows = []
    for name in a.stage or SHIPPED:
        sc = load_scenario(name)
        cases = {
            "feedback, third order": (third_order(sc), 0, 0),
            "feedback": (sc.trajectory, 0, 0),
            "whole": (sc.trajectory, None, None),
            "feedforward after only": (
                sc.trajectory,
                0,
                sc.campaign.autotune.feedforward_before + sc.campaign.autotune.feedforward_after,
            ),
        }
        for case, (traj, before, after) in cases.items():
            r = {"stage": name, "case": case, **run(sc, traj, before, after, a.iterations)}
            rows.append(r)
            print(json.dumps(r), flush=True)
    print()
    head = ["stage", "campaign", "feedforward before / after", "J_e [m^2]", "reference-induced share", "applied",
            "worst true max\\|S\\| [dB]", "over S_b + epsilon"]  # fmt: skip
    print("| " + " | ".join(head) + " |")
    print("| --- | --- | --- | ---: | ---: | ---: | ---: | ---: |")
    for r in rows:
        cells = [f"`{r['stage']}`", r["case"], f"{r['feedforward_before']} / {r['feedforward_after']}",
                 f"{r['j_e']:.3g}", f"{100 * r['reference_share']:.1f} %", str(r["applied"]),
                 f"{r['worst_true_max_s_db']:.2f}", str(r["over_bound"])]  # fmt: skip
        print("| " + " | ".join(cells) + " |")
    for name in a.stage or SHIPPED:
        j = {r["case"]: r["j_e"] for r in rows if r["stage"] == name}
        print(
            f"\n`{name}`: whole / feedback on the third-order move {j['whole'] / j['feedback, third order']:.3g}, "
            f"whole / feedback on the same move {j['whole'] / j['feedback']:.3g}, "
            f"whole / feedforward after only {j['whole'] / j['feedforward after only']:.3g}"
        )
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

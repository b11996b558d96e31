"""Feedforward and feedback in one campaign against each part alone and the other order, on the wafer stage.

Mode ``feedforward+feedback`` against each part alone and the other order, on the eq. (27) wafer stage; prints
the table of docs/results.md and writes ``out/ff_fb.json``.

Run: ``.venv/bin/python benchmarks/ff_fb.py [--seeds 1-10]``. Every number is measured in the run:

* J_e (paper 1 eq. 1, m^2, over the feedback window) of the controller a campaign ends with, averaged over five
  evaluation experiments on the true stage (ids no campaign uses, the same for every row), and the peak |e| over
  that window in the first of them;
* the true max|S| of the final controller (the study's computation on the plant, which the tuner never sees), and
  the largest over every controller the campaign applied;
* the experiments each campaign ran (its FRF experiment included).

Two starts: ``wafer_stage_ff_fb`` (no feedforward) and ``wafer_stage`` (``ff_acc`` 18.5 kg, 0.3 % under the
true mass). ``--seeds`` repeats the comparison of the orders over disturbance seeds.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from ift_ros.core.emulate.rig import InProcessRig
from ift_ros.core.emulate.testbed import SimulatedTestbed
from ift_ros.core.model.controllers import ControllerParams
from ift_ros.core.scenario import Scenario, load_scenario
from ift_ros.core.study.true_sensitivity import true_sensitivity
from ift_ros.core.tune.campaign import COMBINED_MODE, CampaignLog, CampaignSettings, campaign_cost, run_campaign
from ift_ros.core.tune.tuning import window_mask

OUT = Path(__file__).resolve().parent.parent / "out"
EVAL_IDS = tuple(2_000_000_000 + k for k in range(5))
SHORT = ("start", "ff", "fb", "fb->ff", "ff+fb")
"""Short names of the rows of :func:`rows_for`, in order."""


class _Applied(InProcessRig):
    def __init__(self, sc: Scenario) -> None:
        super().__init__(sc.testbed(), sc.frf)
        self.applied: list[ControllerParams] = []

    def apply_controller(self, params: ControllerParams) -> None:
        super().apply_controller(params)
        self.applied.append(params)


def _evaluate(sc: Scenario, params: ControllerParams) -> tuple[float, float]:
    """Mean J_e over the evaluation experiments, and the peak |e| on the window of the first (m)."""
    fb_settings = dataclasses.replace(sc.campaign, mode="feedback")
    costs, peak = [], 0.0
    for i, eid in enumerate(EVAL_IDS):
        tr = SimulatedTestbed(sc.stage, sc.trajectory, params).run(experiment_id=eid, kind="evaluation")
        costs.append(campaign_cost(tr, sc.trajectory, fb_settings))
        if i == 0:
            peak = float(np.max(np.abs(tr.e_m[window_mask(tr, sc.trajectory, fb_settings.feedback.window)])))
    return float(np.mean(costs)), peak


def _run(sc: Scenario, parts: list[CampaignSettings]) -> dict[str, Any]:
    """The campaigns ``parts``, one after the other on one stage, and what they ended with."""
    ex = _Applied(sc)
    stopped = []
    experiments = 0
    for p in parts:
        log = CampaignLog()
        res = run_campaign(ex, dataclasses.replace(p, first_experiment_id=1 + experiments), log=log)
        experiments += len(log.traces) + (log.frf is not None) + (log.final_trace is not None)
        stopped.append(res.stopped)
    final = ex.current_controller()
    j_e, peak = _evaluate(sc, final)
    bound = sc.campaign.feedback.bound
    s_final = true_sensitivity(sc.stage.plant, final, bound)
    s_all = [true_sensitivity(sc.stage.plant, c, bound) for c in [sc.controller, *ex.applied]]
    eps = sc.campaign.feedback.epsilon_db
    return {
        "j_e_m2": j_e,
        "peak_e_m": peak,
        "true_max_s_db_final": s_final.max_s_db,
        "true_max_s_db_worst_applied": max(s.max_s_db for s in s_all),
        "unsafe_applied": sum(s.unsafe(eps) for s in s_all[1:]),
        "experiments": experiments,
        "stopped": stopped,
        "kp": final.kp,
        "fd_hz": final.fd_hz,
        "fi_hz": final.fi_hz,
        "ff_acc": final.ff_acc,
        "ff_vel": final.ff_vel,
    }


def rows_for(sc: Scenario) -> dict[str, dict[str, Any]]:
    base = dataclasses.replace(sc.campaign, mode=COMBINED_MODE)
    n_ff = base.feedforward_before + base.feedforward_after
    ff = dataclasses.replace(base, mode="feedforward", iterations=n_ff)
    fb = dataclasses.replace(base, mode="feedback")
    return {
        "start": _run(sc, []),
        f"feedforward alone ({n_ff} it.)": _run(sc, [ff]),
        f"feedback alone ({fb.iterations} it.)": _run(sc, [fb]),
        f"feedback ({fb.iterations}), then feedforward ({n_ff})": _run(sc, [fb, ff]),
        (f"feedforward+feedback ({base.feedforward_before} + {base.iterations} + {base.feedforward_after} it.)"): _run(
            sc, [base]
        ),
    }


def _print(name: str, rows: dict[str, dict[str, Any]]) -> None:
    print(f"\n{name}")
    print(
        f"{'':52} {'J_e [m^2]':>10} {'peak|e| [m]':>11} {'maxS fin':>8} {'maxS wst':>8} {'unsafe':>6} {'exp':>4} "
        f"{'kp':>9} {'fd':>6} {'fi':>6} {'ff_acc':>8} {'ff_vel':>7}"
    )
    for label, r in rows.items():
        print(
            f"{label:52} {r['j_e_m2']:10.3e} {r['peak_e_m']:11.3e} {r['true_max_s_db_final']:8.2f} "
            f"{r['true_max_s_db_worst_applied']:8.2f} {r['unsafe_applied']:6d} {r['experiments']:4d} "
            f"{r['kp']:9.4g} {r['fd_hz']:6.2f} {r['fi_hz']:6.2f} {r['ff_acc']:8.4f} {r['ff_vel']:7.4f}"
        )


def _seeds(text: str) -> list[int]:
    lo, _, hi = text.partition("-")
    return list(range(int(lo), int(hi or lo) + 1))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--seeds", type=_seeds, default=[], help="also compare the orders over these disturbance seeds")
    a = ap.parse_args(argv)
    out: dict[str, Any] = {}
    for name in ("wafer_stage_ff_fb", "wafer_stage"):
        sc = load_scenario(name)
        rows = rows_for(sc)
        start = f"ff_acc = {sc.controller.ff_acc:g} kg at the start, disturbance seed {sc.stage.disturbance.seed}"
        _print(f"{name} ({start})", rows)
        out[name] = rows
    if a.seeds:
        print("\nover disturbance seeds: J_e after, m^2")
        per_seed = []
        for seed in a.seeds:
            sc = load_scenario("wafer_stage_ff_fb")
            dist = dataclasses.replace(sc.stage.disturbance, seed=seed)
            sc = dataclasses.replace(sc, stage=dataclasses.replace(sc.stage, disturbance=dist))
            rows = rows_for(sc)
            js = {k: v["j_e_m2"] for k, v in rows.items()}
            per_seed.append({"seed": seed, **js})
            print(f"  seed {seed:3d}: " + ", ".join(f"{s} {v:.3e}" for s, v in zip(SHORT, js.values(), strict=True)))
        out["seeds"] = per_seed
        keys = [k for k in per_seed[0] if k != "seed"]
        combined, other = keys[-1], keys[-2]
        wins = sum(r[combined] < r[other] for r in per_seed)
        ratio = np.median([r[other] / r[combined] for r in per_seed])
        print(f"  {combined} below '{other}' in {wins} of {len(per_seed)} seeds; median ratio {ratio:.3f}")
    OUT.mkdir(exist_ok=True)
    (OUT / "ff_fb.json").write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

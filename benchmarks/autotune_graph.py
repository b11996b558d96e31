#!/usr/bin/env python3
"""Autotune through the graph against the offline campaign, on each shipped modal stage.

For each stage: the offline campaign (``run_autotune`` on the scenario's rig), then a launched graph (one process
per node, recorder on) and ``/tuner/tune`` with ``mode: autotune``; the two parameter sequences and final ``J_e``
compared by the crosscheck rule for re-simulated campaigns, the controllers the graph applied (read back from the
bag's ``/controller/realisation``) against the offline ones and judged on the true plant by python-control alone
(``ift_ros/testing/judge.py``), and ``ift-ros retune`` of the bag. Wall times of both, and the answer's placement line.

Usage: ``.venv/bin/python benchmarks/autotune_graph.py [--iterations 12] [--scenario NAME ...] [--out FILE]``

Writes ``docs/bench/autotune_graph.json`` (``--out`` to change it).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import tempfile
import time
from pathlib import Path
from typing import Any

from ift_ros.core.model.modal import parse_modal_stage
from ift_ros.core.scenario import load_scenario, safe_load
from ift_ros.core.study.crosscheck import RESIMULATED_REL_TOLERANCE, compare
from ift_ros.core.tune.autotune import AUTOTUNE_MODE, rho_named, run_autotune
from ift_ros.ros import convert
from ift_ros.ros.tools.bag_campaign import controller_rows, load_campaign, retune
from ift_ros.ros.tools.client import GraphClient, set_discovery, tune_request
from ift_ros.ros.tools.launch_options import LaunchOptions
from ift_ros.ros.tools.launcher import Launcher
from ift_ros.testing.judge import judge

SHIPPED = ("modal_stage_low_mode", "modal_stage_noncollocated")


def one_stage(name: str, iterations: int, domain_id: int, bags: Path) -> dict[str, Any]:
    """Offline and graph autotune of ``name``, compared (see the module docstring)."""
    sc = load_scenario(name)
    stage = parse_modal_stage(safe_load(Path(sc.source).read_text())["plant"])
    settings = dataclasses.replace(sc.campaign, mode=AUTOTUNE_MODE, iterations=iterations)
    t0 = time.perf_counter()
    off = run_autotune(sc.rig(), settings)
    offline_s = time.perf_counter() - t0
    opts = LaunchOptions(scenario=name, domain_id=domain_id, record=True, bags_dir=str(bags))
    with open(os.devnull, "w") as log, Launcher(opts, out=log), GraphClient(domain_id=domain_id) as client:
        t0 = time.perf_counter()
        resp = client.tune(tune_request(mode=AUTOTUNE_MODE, iterations=iterations), timeout_s=3600.0)
        graph_s = time.perf_counter() - t0
        if not resp.success:
            raise SystemExit(f"{name}: the graph campaign failed: {resp.message}")
        bag = Path(resp.bag_path)
        rc = load_campaign(bag)
        again = retune(bag)
    names = list(resp.parameter_names)
    steps = compare(
        convert.rho_history(resp.history),
        off.campaign_result().rho_history,
        decisions=([r.accepted for r in resp.history], [s.accepted for s in off.steps]),
        rel_tolerance=RESIMULATED_REL_TOLERANCE,
    )
    final = compare(
        [*convert.from_array(resp.final_parameters), resp.final_cost_e],
        [*rho_named(off.final, tuple(names)), off.cost_e_final],
        rel_tolerance=RESIMULATED_REL_TOLERANCE,
    )
    applied = rc.applied or []
    (s_g, v_g), (s_o, v_o) = controller_rows(applied), controller_rows(list(off.applied))
    sets = compare(v_g, v_o, decisions=(s_g, s_o), rel_tolerance=RESIMULATED_REL_TOLERANCE)
    fb = sc.campaign.feedback
    verdicts = [judge(stage, p) for p in applied]
    limit = fb.bound.constant_db + fb.epsilon_db
    return {
        "stage": name,
        "iterations": len(resp.history),
        "parameters": names,
        "steps_vs_offline": steps.describe(),
        "final_vs_offline": final.describe(),
        "applied": len(applied),
        "applied_vs_offline": sets.describe(),
        "worst_true_s_db": max((v.max_s_db for v in verdicts), default=float("nan")),
        "unsafe_applied": sum(1 for v in verdicts if not v.stable or v.max_s_db > limit),
        "retune": again.agreement.describe(),
        "offline_s": round(offline_s, 1),
        "graph_s": round(graph_s, 1),
        "message": resp.message,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--iterations", type=int, default=12)
    p.add_argument("--scenario", nargs="*", default=list(SHIPPED))
    p.add_argument("--domain-id", type=int, default=1 + os.getpid() % 200)
    p.add_argument("--out", type=Path, default=Path("docs/bench/autotune_graph.json"))
    a = p.parse_args(argv)
    set_discovery("LOCALHOST")
    rows = []
    with tempfile.TemporaryDirectory(prefix="autotune_graph_") as tmp:
        for name in a.scenario:
            r = one_stage(name, a.iterations, a.domain_id, Path(tmp))
            rows.append(r)
            print(json.dumps(r, default=float), flush=True)
    head = ("stage", "iterations", "steps, graph vs offline", "final parameters and J_e", "controllers applied",
            "worst true max|S|", "retune of the bag", "offline / graph wall")  # fmt: skip
    print("\n| " + " | ".join(head) + " |\n|" + "---|" * len(head))
    for r in rows:
        print(
            f"| {r['stage']} | {r['iterations']} | {r['steps_vs_offline']} | {r['final_vs_offline']} "
            f"| {r['applied']}, {r['applied_vs_offline']}; {r['unsafe_applied']} over S_b + epsilon "
            f"| {r['worst_true_s_db']:.2f} dB | {r['retune']} | {r['offline_s']} s / {r['graph_s']} s |"
        )
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps({"cpus": os.cpu_count(), "rows": rows}, indent=1, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

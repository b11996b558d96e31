#!/usr/bin/env python3
"""An offline autotune campaign under each OpenBLAS kernel, against the default kernel's, by the retune's rule.

Each kernel (``OPENBLAS_CORETYPE``) runs the same campaign in a process of its own: the scenario's rig in
autotune mode with ``--iterations`` refinement iterations. Its experiments are simulated again with parameters
that already differ by the kernel's rounding, so the comparison is the graph-against-offline one
(:data:`~ift_ros.core.study.crosscheck.RESIMULATED_REL_TOLERANCE`), and the placement alone is also judged by the
retune's tolerance for an optimiser (:data:`~ift_ros.core.study.crosscheck.OPTIMISED_REL_TOLERANCE`). A kernel
the CPU cannot run (SkylakeX without AVX-512) is reported as such.

Writes ``docs/bench/autotune_kernels.json`` (``--out`` to change it).

Usage: ``.venv/bin/python benchmarks/autotune_kernels.py [--scenario NAME] [--iterations N] [--kernels K,K] [--out F]``
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from ift_ros.core.study.crosscheck import OPTIMISED_REL_TOLERANCE, RESIMULATED_REL_TOLERANCE, compare

KERNELS = ("Prescott", "Sandybridge", "Haswell", "Zen", "SkylakeX")


def run_one(scenario: str, iterations: int, out: Path) -> None:
    """The campaign in this process; its steps, applied controllers and decisions to ``out`` (npz)."""
    from ift_ros.core.scenario import load_scenario
    from ift_ros.core.tune.autotune import AUTOTUNE_MODE, run_autotune
    from ift_ros.ros.tools.bag_campaign import controller_rows

    sc = load_scenario(scenario)
    res = run_autotune(sc.rig(), replace(sc.campaign, mode=AUTOTUNE_MODE, iterations=iterations))
    width = max(len(s.rho) for s in res.steps)
    steps = np.array(
        [
            np.concatenate([np.pad(s.rho, (0, width - len(s.rho))), np.pad(s.rho_next, (0, width - len(s.rho)))])
            for s in res.steps
        ]
    )
    structure, rows = controller_rows(list(res.applied))
    np.savez(
        out,
        steps=steps,
        rows=rows,
        structure=np.array([str(s) for s in structure]),
        accepted=np.array([bool(s.accepted) for s in res.steps]),
        names=np.array([list(s.parameter_names) + [""] * (width - len(s.rho)) for s in res.steps]),
        cost=np.array([res.cost_e_final]),
    )


def _worst(got: np.ndarray, base: np.ndarray, names: np.ndarray) -> dict[str, Any]:
    """Where the steps differ most, relative to each column's largest magnitude: the step, the parameter (its
    ``rho`` or ``rho_next``) and both values."""
    if got.shape != base.shape:
        return {}
    rel = np.abs(got - base) / np.maximum(np.max(np.abs(base), axis=0), np.finfo(float).tiny)
    i, j = np.unravel_index(int(np.argmax(rel)), rel.shape)
    width = base.shape[1] // 2
    name = str(names[i][j % width])
    return {
        "step": int(i),
        "parameter": f"{name} ({'rho_next' if j >= width else 'rho'})",
        "kernel": float(got[i, j]),
        "default": float(base[i, j]),
    }


def _campaign(kernel: str | None, scenario: str, iterations: int, out: Path) -> str:
    env = dict(os.environ)
    env.pop("OPENBLAS_CORETYPE", None)
    if kernel is not None:
        env["OPENBLAS_CORETYPE"] = kernel
    cmd = [sys.executable, __file__, "--one", str(out), "--scenario", scenario, "--iterations", str(iterations)]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        tail = (done.stderr.strip().splitlines() or [f"exit {done.returncode}"])[-1]
        return "illegal instruction" if done.returncode == -4 else tail
    return ""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="modal_stage_noncollocated")
    ap.add_argument("--iterations", type=int, default=4)
    ap.add_argument("--kernels", default=",".join(KERNELS))
    ap.add_argument("--out", type=Path, default=Path("docs/bench/autotune_kernels.json"))
    ap.add_argument("--one", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one is not None:
        run_one(args.scenario, args.iterations, args.one)
        return
    with tempfile.TemporaryDirectory() as tmp:
        base_file = Path(tmp) / "default.npz"
        failed = _campaign(None, args.scenario, args.iterations, base_file)
        if failed:
            raise SystemExit(f"the default kernel's campaign failed: {failed}")
        base = np.load(base_file)
        rows: list[dict[str, Any]] = []
        for kernel in args.kernels.split(","):
            f = Path(tmp) / f"{kernel}.npz"
            failed = _campaign(kernel, args.scenario, args.iterations, f)
            if failed:
                rows.append({"kernel": kernel, "ran": False, "why": failed})
                print(f"{kernel}: not run ({failed})")
                continue
            got = np.load(f)
            decisions = (
                list(got["accepted"]) + list(got["structure"]),
                list(base["accepted"]) + list(base["structure"]),
            )
            campaign = compare(
                got["steps"], base["steps"], decisions=decisions, rel_tolerance=RESIMULATED_REL_TOLERANCE
            )
            placed = compare(got["rows"][:1], base["rows"][:1], rel_tolerance=OPTIMISED_REL_TOLERANCE)
            cost = compare(got["cost"], base["cost"], rel_tolerance=RESIMULATED_REL_TOLERANCE)
            worst = _worst(got["steps"], base["steps"], base["names"])
            rows.append(
                {
                    "kernel": kernel,
                    "ran": True,
                    "campaign": campaign.describe(),
                    "campaign_max_rel_difference": campaign.max_rel_difference,
                    "placement": placed.describe(),
                    "placement_max_rel_difference": placed.max_rel_difference,
                    "final_cost_max_rel_difference": cost.max_rel_difference,
                    "worst_step": worst,
                }
            )
            print(f"{kernel}: campaign {campaign.describe()}; placement {placed.describe()}; worst {worst}")
    out = {"scenario": args.scenario, "iterations": args.iterations, "rows": rows}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""How far autotune's placement moves when its FRF is rounded differently, and what the placement costs.

Another BLAS kernel or another number of BLAS threads sums the same data in another order: the FRF, and every
reduction in the placement, differ in their last bits between two processes. A placement whose answer moves by more
than the retune's tolerance (:data:`~ift_ros.core.study.crosscheck.OPTIMISED_REL_TOLERANCE`) under such a
difference cannot be reproduced from its bag on another machine.

For each scenario: the FRF experiment of its rig (autotune mode), the placement on it, and the placement on copies
of it with every point multiplied by ``1 + d``, ``d`` normal with standard deviation ``--rounding`` (1e-14 by
default: about 50 ulps, more than two summation orders differ by). The figure is the largest difference over the
copies, relative to each parameter of the unperturbed placement; the time is the placement's CPU time
(``time.process_time``).

Writes ``docs/bench/placement_rounding.json`` (``--out`` to change it).

Usage: ``.venv/bin/python benchmarks/placement_rounding.py [--copies N] [--rounding D] [--out FILE]``
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.model.controllers import ControllerParams
from ift_ros.core.scenario import load_scenario
from ift_ros.core.study.crosscheck import OPTIMISED_REL_TOLERANCE
from ift_ros.core.tune.autotune import AUTOTUNE_MODE, autotune_placement
from ift_ros.core.tune.placement import Placement

SCENARIOS = ("modal_stage_noncollocated", "modal_stage_low_mode")


def _vector(params: ControllerParams) -> tuple[list[str], np.ndarray]:
    """The placement's numbers by name: the loop's, the low-pass's and each filter's."""
    names, values = ["kp", "fd_hz", "fi_hz"], [params.kp, params.fd_hz, params.fi_hz]
    if params.lowpass is not None:
        names += ["lp_f_hz", "lp_zeta"]
        values += [params.lowpass.f_hz, params.lowpass.zeta]
    for i, n in enumerate(params.notches, start=1):
        names += [f"notch{i}.{k}" for k in ("fz_hz", "zeta_z", "fp_hz", "zeta_p")]
        values += [n.fz_hz, n.zeta_z, n.fp_hz, n.zeta_p]
    return names, np.asarray(values, dtype=float)


def _timed(frf: FrequencyResponse, start: ControllerParams, campaign: Any) -> tuple[Placement, float]:
    t0 = time.process_time()
    placed = autotune_placement(frf, start, campaign)
    return placed, time.process_time() - t0


def measure(scenario: str, copies: int, rounding: float, seed: int) -> dict[str, Any]:
    """One scenario's row (see the module docstring)."""
    sc = load_scenario(scenario)
    campaign = replace(sc.campaign, mode=AUTOTUNE_MODE)
    rig = sc.rig()
    start = rig.current_controller()
    frf = rig.identify_frf(experiment_id=1)
    base, t_base = _timed(frf, start, campaign)
    names, ref = _vector(base.params)
    rng = np.random.default_rng(seed)
    worst, worst_name, times, structure_same = 0.0, "", [t_base], True
    for _ in range(copies):
        noisy = replace(frf, response=frf.response * (1.0 + rounding * rng.standard_normal(frf.response.size)))
        placed, t = _timed(noisy, start, campaign)
        times.append(t)
        other_names, other = _vector(placed.params)
        if other_names != names:
            structure_same, worst, worst_name = False, float("inf"), "the structure"
            continue
        rel = np.abs(other - ref) / np.abs(ref)
        if float(np.max(rel)) > worst:
            worst, worst_name = float(np.max(rel)), names[int(np.argmax(rel))]
    return {
        "scenario": scenario,
        "copies": copies,
        "structure_same": structure_same,
        "max_rel_difference": worst,
        "worst_parameter": worst_name,
        "placement_cpu_s": {"min": min(times), "median": float(np.median(times)), "max": max(times)},
        "filters": len(base.params.notches),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--copies", type=int, default=4)
    ap.add_argument("--rounding", type=float, default=1e-14)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", type=Path, default=Path("docs/bench/placement_rounding.json"))
    args = ap.parse_args()
    rows = [measure(s, args.copies, args.rounding, args.seed) for s in SCENARIOS]
    for r in rows:
        print(
            f"{r['scenario']}: {r['filters']} filters, max relative difference {r['max_rel_difference']:.2g} "
            f"({r['worst_parameter']}) over {r['copies']} copies; placement {r['placement_cpu_s']['median']:.1f} s CPU"
        )
    out = {
        "rounding": args.rounding,
        "tolerance": OPTIMISED_REL_TOLERANCE,
        "machine": platform.processor() or platform.machine(),
        "rows": rows,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()

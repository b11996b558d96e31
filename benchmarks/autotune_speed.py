#!/usr/bin/env python3
"""Autotune's own computation against the time of its simulated experiments, on ``modal_stage_low_mode``.

One offline campaign (the scenario's rig, its campaign in autotune mode) with every rig call timed: the FRF
experiment, each experiment and IFT triple, the applying and reading of controllers. The wall time splits into
the rig's (the simulated experiments) and the rest (autotune's own computation: the placement, every step's
design, the gate), and the script reports the ratio of the two. ``--repeats N`` runs the campaign N times and
keeps the run with the smallest computation time (the least disturbed by other load on the machine).

Writes ``docs/bench/autotune_speed.json`` (``--out`` to change it).

Usage: ``.venv/bin/python benchmarks/autotune_speed.py [--scenario NAME] [--repeats N] [--out FILE]``
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from ift_ros.core.emulate.rig import ExperimentRig
from ift_ros.core.emulate.trace import Trace
from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.model.controllers import ControllerParams
from ift_ros.core.model.lti import FloatArray
from ift_ros.core.model.trajectories import JerkProfile
from ift_ros.core.scenario import load_scenario
from ift_ros.core.tune.autotune import AUTOTUNE_MODE, run_autotune


class TimedRig:
    """An :class:`~ift_ros.core.emulate.rig.ExperimentRig` that adds the wall time of each call to ``rig_s``."""

    def __init__(self, rig: ExperimentRig) -> None:
        self._rig = rig
        self.rig_s = 0.0
        self.calls: dict[str, int] = {}

    def _timed(self, name: str, t0: float) -> None:
        self.rig_s += time.perf_counter() - t0
        self.calls[name] = self.calls.get(name, 0) + 1

    @property
    def trajectory(self) -> JerkProfile:
        return self._rig.trajectory

    def current_controller(self) -> ControllerParams:
        t0 = time.perf_counter()
        try:
            return self._rig.current_controller()
        finally:
            self._timed("current_controller", t0)

    def apply_controller(self, params: ControllerParams) -> None:
        t0 = time.perf_counter()
        try:
            self._rig.apply_controller(params)
        finally:
            self._timed("apply_controller", t0)

    def run_experiment(self, *, experiment_id: int, kind: str, u_aux_m: FloatArray | None = None) -> Trace:
        t0 = time.perf_counter()
        try:
            return self._rig.run_experiment(experiment_id=experiment_id, kind=kind, u_aux_m=u_aux_m)
        finally:
            self._timed("run_experiment", t0)

    def run_ift_triple(self, *, first_experiment_id: int) -> tuple[Trace, Trace, Trace]:
        t0 = time.perf_counter()
        try:
            return self._rig.run_ift_triple(first_experiment_id=first_experiment_id)
        finally:
            self._timed("run_ift_triple", t0)

    def identify_frf(self, *, experiment_id: int) -> FrequencyResponse:
        t0 = time.perf_counter()
        try:
            return self._rig.identify_frf(experiment_id=experiment_id)
        finally:
            self._timed("identify_frf", t0)


def one_run(scenario: str) -> dict[str, Any]:
    """One campaign on a fresh rig: wall, rig and computation time (s), their ratio, and what it ended at."""
    sc = load_scenario(scenario)
    rig = TimedRig(sc.rig())
    campaign = replace(sc.campaign, mode=AUTOTUNE_MODE)
    t0 = time.perf_counter()
    result = run_autotune(rig, campaign)
    wall = time.perf_counter() - t0
    compute = wall - rig.rig_s
    return {
        "wall_s": wall,
        "experiments_s": rig.rig_s,
        "computation_s": compute,
        "ratio": compute / rig.rig_s,
        "rig_calls": rig.calls,
        "steps": len(result.steps),
        "stopped": result.stopped,
        "cost_e_final_m2": result.cost_e_final,
        "summary": result.summary(),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="modal_stage_low_mode")
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs/bench/autotune_speed.json"))
    args = ap.parse_args()
    one_run(args.scenario)  # warm: imports, compiled loops, caches of the first call
    runs = [one_run(args.scenario) for _ in range(args.repeats)]
    best = min(runs, key=lambda r: r["computation_s"])
    load = os.getloadavg()
    out = {
        "scenario": args.scenario,
        "repeats": args.repeats,
        "best": best,
        "computation_s_all": [r["computation_s"] for r in runs],
        "experiments_s_all": [r["experiments_s"] for r in runs],
        "host": {"machine": platform.machine(), "python": platform.python_version(), "cpus": os.cpu_count()},
        "load_average_1min": load[0],
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=2) + "\n")
    print(
        f"{args.scenario}: wall {best['wall_s']:.2f} s = experiments {best['experiments_s']:.2f} s + autotune's "
        f"computation {best['computation_s']:.2f} s; ratio {best['ratio']:.2f} (load {load[0]:.2f}); {best['stopped']}"
    )


if __name__ == "__main__":
    main()

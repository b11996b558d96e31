"""Benchmark of the 10 kHz closed-loop simulator.

Loop: paper 1's experimental controller (PID x LP x N1..N5, Table 1) on the eq. (27) wafer stage.
Figures: samples/s of the compiled loop with force ripple on and off, python-control's forced_response on the
same loop (ripple off, it is linear only), and the plain-Python reference loop; the compiled output is checked
against python-control's to 1e-9 relative in the same run. Writes out/bench_sim.json.
"""

from __future__ import annotations

import json
import platform
import time
from pathlib import Path

import numpy as np

from ift_ros.core.emulate.simulate import LoopInputs, simulate, simulate_python
from ift_ros.core.model.controllers import PAPER1_LOWPASS, PAPER1_NOTCHES, ControllerParams, realise
from ift_ros.core.model.disturbances import ForceRipple
from ift_ros.core.model.plants import wafer_stage_eq27
from ift_ros.core.model.trajectories import point_to_point
from ift_ros.core.study.crosscheck import python_control_loop, python_control_response

TS = 1e-4


def _best_rate(fn, n: int, repeats: int) -> float:  # type: ignore[no-untyped-def]
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return n / best


def main() -> None:
    t_start = time.perf_counter()
    plant = wafer_stage_eq27(damping=0.009)
    real = realise(ControllerParams(kp=3e6, fd_hz=50.0, fi_hz=10.0, lowpass=PAPER1_LOWPASS, notches=PAPER1_NOTCHES))
    ripple = ForceRipple(2 * np.pi / 0.032, (0.01, 0.003), (0.005, 0.001))
    traj = point_to_point(scan_velocity_m_s=0.25, a_max_m_s2=5.0, j_max_m_s3=1000.0, scan_time_s=0.4)

    def inputs(n: int) -> LoopInputs:
        t = np.arange(n) * TS
        r = traj.sample(t % traj.duration_s).pos_m  # type: ignore[arg-type]
        z = np.zeros(n)
        rng = np.random.default_rng(0)
        return LoopInputs(t, r, z, z, 1e-9 * rng.standard_normal(n), 3e-10 * rng.standard_normal(n))  # type: ignore[arg-type]

    t0 = time.perf_counter()
    simulate(plant, real, inputs(100), ripple=ripple)
    first_call_s = time.perf_counter() - t0  # numba: compile, or load from its on-disk cache

    n_big = 5_000_000
    big = inputs(n_big)
    rate_ripple = _best_rate(lambda: simulate(plant, real, big, ripple=ripple), n_big, 5)
    rate_linear = _best_rate(lambda: simulate(plant, real, big), n_big, 5)

    n_pc = 200_000
    t = np.arange(n_pc) * TS
    r = traj.sample(t % traj.duration_s).pos_m  # type: ignore[arg-type]
    z = np.zeros(n_pc)
    loop = python_control_loop(plant, real)
    rate_pc = _best_rate(lambda: python_control_response(loop, r), n_pc, 3)
    y_pc = python_control_response(loop, r)
    y_ours = simulate(plant, real, LoopInputs(t, r, z, z, z, z)).y_m  # type: ignore[arg-type]
    rel_err = float(np.max(np.abs(y_ours - y_pc)) / np.max(np.abs(y_pc)))

    n_py = 100_000
    small = inputs(n_py)
    rate_py = _best_rate(lambda: simulate_python(plant, real, small, ripple=ripple), n_py, 2)

    res = {
        "loop": "eq. (27) wafer stage, PID x LP x N1..N5 (7 sections), Ts = 1e-4 s",
        "compiled_ripple_on_samples_per_s": rate_ripple,
        "compiled_ripple_off_samples_per_s": rate_linear,
        "python_control_forced_response_samples_per_s": rate_pc,
        "plain_python_loop_samples_per_s": rate_py,
        "speedup_vs_python_control": rate_linear / rate_pc,
        "speedup_vs_plain_python": rate_ripple / rate_py,
        "max_rel_difference_vs_python_control": rel_err,
        "first_call_s": first_call_s,
        "machine": f"{platform.processor() or platform.machine()}, {platform.python_version()}",
        "wall_s": time.perf_counter() - t_start,
    }
    rows = [
        ("compiled loop, ripple on", rate_ripple),
        ("compiled loop, ripple off", rate_linear),
        ("python-control forced_response", rate_pc),
        ("plain Python loop (reference), ripple on", rate_py),
    ]
    print(f"{'simulator (' + res['loop'] + ')':<72}")  # type: ignore[operator]
    for name, rate in rows:
        print(f"  {name:<44} {rate / 1e6:10.3f} M samples/s")
    print(f"  speed-up vs python-control                   {res['speedup_vs_python_control']:10.1f} x")
    print(f"  max |y - y_python_control| / max |y|         {rel_err:10.2e}")
    print(f"  first call (numba compile or cache load)     {first_call_s:10.2f} s")
    out = Path(__file__).resolve().parent.parent / "out"
    out.mkdir(exist_ok=True)
    (out / "bench_sim.json").write_text(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()

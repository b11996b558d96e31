#!/usr/bin/env python3
"""What the supervisor's probes cost: an idle graph's CPU with supervision off (``--probe-period 0``) and on.

``.venv/bin/python benchmarks/bench_supervision.py [--rounds 2] [--window 30] [--probe-period 1]`` launches the graph
(one process per node) in turn without and with the probes, lets it settle, and sums the CPU time (user + system,
from ``/proc/<pid>/stat``) of the launcher and every node process over ``--window`` seconds; prints each run's CPU
as a percentage of one core, and the launcher's own line on its probes (answered, the slowest). Writes
``out/bench_supervision.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ift_ros import ros_env

ROOT = Path(__file__).resolve().parents[1]


TICK = os.sysconf("SC_CLK_TCK")


def cpu_s(pid: int) -> float:
    """User + system CPU time of ``pid``, s (0 if it is gone)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / TICK


def run(probe_period_s: float, window_s: float, settle_s: float, domain: int) -> dict[str, float | str]:
    lines: list[str] = []
    with tempfile.TemporaryDirectory(prefix="ift_ros_bench_sup_") as bags:
        env = ros_env.child_env({"ROS_DOMAIN_ID": str(domain), "PYTHONUNBUFFERED": "1"})
        cmd = [sys.executable, str(ROOT / "scripts" / "launch.py"), "--domain-id", str(domain), "--bags-dir", bags]
        cmd += ["--probe-period", str(probe_period_s)]
        proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        assert proc.stdout is not None
        for line in proc.stdout:
            lines.append(line)
            if "graph ready in" in line or "start failed" in line:
                break
        pids = [proc.pid, *(int(p) for p in re.findall(r"started \w+ \(pid (\d+)\)", "".join(lines)))]
        time.sleep(settle_s)
        before = sum(cpu_s(p) for p in pids)
        t0 = time.monotonic()
        time.sleep(window_s)
        used = sum(cpu_s(p) for p in pids) - before
        wall = time.monotonic() - t0
        proc.send_signal(signal.SIGINT)
        rest, _ = proc.communicate(timeout=60)
    summary = next((ln for ln in rest.splitlines() if "supervisor:" in ln), "")
    return {"probe_period_s": probe_period_s, "cpu_percent": 100.0 * used / wall, "summary": summary.strip()}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("--window", type=float, default=30.0, help="s measured per run")
    p.add_argument("--settle", type=float, default=10.0, help="s after ready before measuring")
    p.add_argument("--probe-period", type=float, default=1.0)
    p.add_argument("--domain-id", type=int, default=97)
    a = p.parse_args()
    results = []
    for r in range(a.rounds):
        for period in (0.0, a.probe_period):
            res = run(period, a.window, a.settle, a.domain_id)
            results.append(res)
            print(
                f"round {r + 1}: probe period {period:g} s: idle graph CPU {res['cpu_percent']:.2f} % of a core "
                f"{res['summary']}",
                flush=True,
            )
    out = ROOT / "out" / "bench_supervision.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"cpus": os.cpu_count(), "runs": results}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

#!/usr/bin/env python3
"""Soak test: many consecutive short campaigns through the launched graph, watching every node's memory.

``.venv/bin/python benchmarks/soak.py [--campaigns 50] [--scenario mass_damper_quick] [--mode feedforward]
[--iterations 2] [--domain-id N] [--out out/soak.json]``

The graph runs one process per node (recorder included: every campaign is bagged, into a temporary directory
unless ``--bags-dir``). Each node's RSS (``VmRSS`` of ``/proc/<pid>/status``) is read after the first campaign
(the baseline, so that imports, compiled code and first-use caches are excluded) and after the last. Prints a
table and writes the numbers as JSON (``out/soak.json``); exits 1 if a campaign failed, a node died, or any node's
RSS grew by more than ``--max-growth`` (default 20 %).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from ift_ros.ros.tools.client import GraphClient, set_discovery, tune_request
from ift_ros.ros.tools.launch_options import LaunchOptions
from ift_ros.ros.tools.launcher import Launcher


def rss_kib(pid: int) -> int:
    """Resident set size of ``pid`` in KiB (0 if it is gone)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        pass
    return 0


def soak(a: argparse.Namespace, bags_dir: str) -> dict[str, Any]:
    """Run the campaigns; returns everything measured."""
    set_discovery("LOCALHOST")
    log = open(os.devnull, "w") if not a.verbose else sys.stdout  # noqa: SIM115 (closed below)
    opts = LaunchOptions(scenario=a.scenario, domain_id=a.domain_id, bags_dir=bags_dir, restart=())
    campaigns: list[dict[str, Any]] = []
    try:
        with Launcher(opts, out=log) as launcher, GraphClient(domain_id=a.domain_id) as client:
            pids = {name: p.pid for name, p in launcher.children.items()}
            baseline: dict[str, int] = {}
            trend: list[dict[str, int]] = []
            t0 = time.monotonic()
            for k in range(a.campaigns):
                t = time.perf_counter()
                resp = client.tune(tune_request(mode=a.mode, iterations=a.iterations), timeout_s=300.0)
                campaigns.append(
                    {
                        "n": k + 1,
                        "success": bool(resp.success),
                        "seconds": time.perf_counter() - t,
                        "bag_messages": int(resp.bag_messages),
                        "message": "" if resp.success else str(resp.message),
                    }
                )
                if k == 0:
                    baseline = {name: rss_kib(pid) for name, pid in pids.items()}
                if (k + 1) % a.sample_every == 0:
                    trend.append({"campaign": k + 1, **{name: rss_kib(pid) for name, pid in pids.items()}})
                if not resp.success or launcher.dead():
                    break
            wall = time.monotonic() - t0
            final = {name: rss_kib(pid) for name, pid in pids.items()}
            dead = launcher.dead()
    finally:
        if log is not sys.stdout:
            log.close()
    growth = {n: (final[n] - baseline[n]) / baseline[n] if baseline.get(n) else float("nan") for n in final}
    return {
        "scenario": a.scenario,
        "mode": a.mode,
        "iterations": a.iterations,
        "campaigns_requested": a.campaigns,
        "campaigns_run": len(campaigns),
        "failures": [c for c in campaigns if not c["success"]],
        "dead_nodes": dead,
        "wall_s": wall,
        "campaign_s": {
            "min": min(c["seconds"] for c in campaigns),
            "median": sorted(c["seconds"] for c in campaigns)[len(campaigns) // 2],
            "max": max(c["seconds"] for c in campaigns),
        },
        "rss_kib_after_first": baseline,
        "rss_kib_after_last": final,
        "rss_growth": growth,
        "rss_kib_trend": trend,
        "max_growth": a.max_growth,
        "campaigns": campaigns,
    }


def table(r: dict[str, Any]) -> str:
    lines = [
        f"{r['campaigns_run']}/{r['campaigns_requested']} campaigns ({r['mode']} x{r['iterations']}, "
        f"{r['scenario']}) in {r['wall_s']:.1f} s; per campaign min/median/max "
        f"{r['campaign_s']['min']:.2f}/{r['campaign_s']['median']:.2f}/{r['campaign_s']['max']:.2f} s; "
        f"failures {len(r['failures'])}, dead nodes {r['dead_nodes'] or 'none'}",
        f"{'node':<14}{'RSS after 1st (MiB)':>22}{'RSS after last (MiB)':>22}{'growth':>10}",
    ]
    for n, before in r["rss_kib_after_first"].items():
        after = r["rss_kib_after_last"][n]
        lines.append(f"{n:<14}{before / 1024:>22.1f}{after / 1024:>22.1f}{100 * r['rss_growth'][n]:>9.1f}%")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="soak.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--campaigns", type=int, default=50)
    p.add_argument("--scenario", default="mass_damper_quick")
    p.add_argument("--mode", default="feedforward")
    p.add_argument("--iterations", type=int, default=2)
    p.add_argument("--domain-id", type=int, default=150 + os.getpid() % 50)
    p.add_argument("--bags-dir", default="", help="where the bags go (default: a temporary directory, removed)")
    p.add_argument("--max-growth", type=float, default=0.20, help="largest RSS growth allowed (default 0.20)")
    p.add_argument("--sample-every", type=int, default=10, help="record every node's RSS every N campaigns")
    p.add_argument("--out", default="out/soak.json")
    p.add_argument("--verbose", action="store_true", help="show the graph's log")
    a = p.parse_args(argv)
    if a.campaigns < 2:
        p.error("--campaigns must be >= 2 (the first is the baseline)")
    with tempfile.TemporaryDirectory(prefix="ift_ros_soak_") as tmp:
        r = soak(a, a.bags_dir or tmp)
    print(table(r))
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(r, indent=1) + "\n")
    print(f"wrote {a.out}")
    bad = [n for n, g in r["rss_growth"].items() if not g <= a.max_growth]
    ok = not r["failures"] and not r["dead_nodes"] and r["campaigns_run"] == a.campaigns and not bad
    if not ok:
        print(f"SOAK FAILED: failures {len(r['failures'])}, dead {r['dead_nodes']}, RSS growth above limit {bad}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())

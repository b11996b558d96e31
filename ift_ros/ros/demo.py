"""The graph demo: both papers through ROS 2, start to finish.

1. Launch the graph for ``wafer_stage``, run paper 1's constrained feedback campaign through ``/tuner/tune``,
   shut the graph down.
2. Launch it for ``mass_damper``, run paper 2's feedforward campaign, shut it down.

Both results tables are printed and written as JSON to ``out/demo/`` (``--out``). Exit 0 only if both campaigns
succeeded. ``python -m ift_ros.ros.demo [--domain-id N] [--out DIR]``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ift_ros.cli import result_table
from ift_ros.ros import convert
from ift_ros.ros.client import GraphClient, set_discovery, tune_request
from ift_ros.ros.launcher import Launcher, LaunchOptions

CAMPAIGNS = (
    ("wafer_stage", {"mode": "feedback", "iterations": 10}, "paper 1: constrained feedback IFT"),
    ("mass_damper", {"mode": "feedforward", "iterations": 5}, "paper 2: feedforward tuning"),
)


def run_one(scenario: str, fields: dict[str, Any], *, domain_id: int, out: Path, log: Any) -> dict[str, Any]:
    """Launch the graph for ``scenario``, run one campaign, stop the graph; returns the result as data."""
    opts = LaunchOptions(scenario=scenario, domain_id=domain_id)
    with Launcher(opts, out=log) as launcher, GraphClient(domain_id=domain_id) as client:
        t0 = time.perf_counter()
        resp = client.tune(tune_request(**fields), timeout_s=1800.0)
        result = convert.tune_response_to_dict(resp)
        result["scenario"] = scenario
        result["graph_time_s"] = time.perf_counter() - t0
        result["time_to_ready_s"] = launcher.time_to_ready_s
    path = out / f"{scenario}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=1) + "\n")
    result["path"] = str(path)
    return result


def main(argv: Sequence[str] | None = None) -> int:
    """Run both campaigns; 0 only if both succeeded."""
    p = argparse.ArgumentParser(prog="python -m ift_ros.ros.demo", description=__doc__.splitlines()[0])
    p.add_argument("--domain-id", type=int, default=1 + os.getpid() % 100, help="ROS_DOMAIN_ID (default 1 + pid % 100)")
    p.add_argument("--out", type=Path, default=Path("out/demo"), help="where the JSON results go (default out/demo)")
    p.add_argument("--quiet", action="store_true", help="do not show the nodes' log lines")
    a = p.parse_args(argv)
    set_discovery("LOCALHOST")
    log = open(os.devnull, "w") if a.quiet else sys.stdout  # noqa: SIM115
    ok = True
    for scenario, fields, title in CAMPAIGNS:
        print(f"\n== {title} ({scenario}) on domain {a.domain_id}", flush=True)
        try:
            result = run_one(scenario, fields, domain_id=a.domain_id, out=a.out, log=log)
        except Exception as exc:  # report and go on to the next campaign
            print(f"{scenario}: FAILED to run: {exc}")
            ok = False
            continue
        print(f"{scenario}: {result['message']}")
        print(f"graph ready in {result['time_to_ready_s']:.2f} s; campaign {result['graph_time_s']:.2f} s")
        if result["success"]:
            print(result_table(result))
        print(f"result: {result['path']}")
        ok = ok and bool(result["success"])
    print("\ndemo " + ("succeeded" if ok else "FAILED"))
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())

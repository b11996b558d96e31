"""The graph demo: both papers through ROS 2, start to finish.

1. Launch the graph for ``wafer_stage``, run paper 1's constrained feedback campaign through ``/tuner/tune``,
   shut the graph down.
2. Launch it for ``mass_damper``, run paper 2's feedforward campaign, shut it down.

Each campaign is recorded by the ``/recorder`` into ``bags/<campaign id>/``; from each bag the demo re-computes
every tuner decision (``ift-ros retune``) and writes the report (``ift-ros report``). Both results tables are
printed and written as JSON to ``out/demo/`` (``--out``), with the emulator's view of the result (true max|S|,
the plant's m/k and b/k: facts the tuner never saw). Exit 0 only if both campaigns succeeded and both bags
re-tune by :func:`ift_ros.core.study.crosscheck.compare`'s rule.
``python -m ift_ros.ros.tools.demo [--domain-id N] [--out DIR]``.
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

from ift_ros.console import result_table
from ift_ros.core.tune.modes import CampaignMode
from ift_ros.ros import convert
from ift_ros.ros.tools.client import GraphClient, set_discovery, tune_request
from ift_ros.ros.tools.launch_options import LaunchOptions
from ift_ros.ros.tools.launcher import Launcher

CAMPAIGNS = (
    ("wafer_stage", {"mode": "feedback", "iterations": 10}, "paper 1: constrained feedback IFT"),
    ("mass_damper", {"mode": "feedforward", "iterations": 10}, "paper 2: feedforward tuning"),
)


def emulator_view(scenario: str, mode: str, result: dict[str, Any]) -> str:
    """What the emulator (which knows the plant) says of the tuned controller; the tuner never sees this."""
    import numpy as np

    from ift_ros.core.model.controllers import realise
    from ift_ros.core.scenario import load_scenario

    sc = load_scenario(scenario)
    final = result["final_parameters"]
    if mode == CampaignMode.FEEDBACK:
        f = np.logspace(0, np.log10(4999), 6000)
        p = sc.controller.with_feedback(final)
        s = 1 / (1 + realise(p).response(f) * sc.stage.plant.response(f))
        return f"true max|S| of the final controller: {20 * np.log10(np.abs(s).max()):.2f} dB (bound Sb+eps = 10 dB)"
    d = sc.stage.plant.description
    mk, bk = float(d["m"]) / float(d["k"]), float(d["b"]) / float(d["k"])
    return (
        f"plant m/k = {mk:.4f}, b/k = {bk:.4f}; tuned ({final[0]:.4f}, {final[1]:.4f}): "
        f"{100 * abs(final[0] / mk - 1):.3f} %, {100 * abs(final[1] / bk - 1):.3f} % off"
    )


def audit_and_report(bag: str, out: Path) -> dict[str, Any]:
    """Re-tune from the bag and write its report; returns what happened."""
    from ift_ros.report import write_report
    from ift_ros.ros.tools.bag_campaign import campaign_record, retune

    r = retune(Path(bag))
    page = write_report(campaign_record(Path(bag)), out)
    return {"retune_reproduces": r.reproduces, "retune": r.summary(), "report": str(page)}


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
    if result.get("success"):
        result["emulator_view"] = emulator_view(scenario, str(fields.get("mode", "feedback")), result)
        if result.get("bag_path"):
            result.update(audit_and_report(result["bag_path"], out / f"{scenario}_report"))
    path = out / f"{scenario}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=1) + "\n")
    result["path"] = str(path)
    return result


def main(argv: Sequence[str] | None = None) -> int:
    """Run both campaigns; 0 only if both succeeded."""
    p = argparse.ArgumentParser(prog="python -m ift_ros.ros.tools.demo", description=__doc__.splitlines()[0])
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
            print(result["emulator_view"])
        if "retune" in result:
            print(f"bag: {result['bag_path']}\nretune: {result['retune']}\nreport: {result['report']}")
        print(f"result: {result['path']}")
        ok = ok and bool(result["success"]) and bool(result.get("retune_reproduces", False))
    print("\ndemo " + ("succeeded" if ok else "FAILED"))
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())

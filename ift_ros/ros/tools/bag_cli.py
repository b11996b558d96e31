"""``ift-ros`` subcommands that work on bags: ``replay``, ``retune``, ``report``, ``bag info|repair``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from ift_ros.errors import IftRosError


def cmd_retune(a: argparse.Namespace) -> int:
    from ift_ros.ros.bag_campaign import retune

    try:
        r = retune(a.bag)
    except IftRosError as exc:
        print(f"ift-ros retune: {exc}", file=sys.stderr)
        return 2
    print(r.summary())
    names = r.result.parameter_names
    for i, (mine, rec) in enumerate(zip(r.recomputed_rho, r.recorded_rho, strict=False)):
        print(
            f"  {i:>3}: "
            + "  ".join(f"{n}={v:.9g}" for n, v in zip(names, mine, strict=True))
            + ("" if (mine == rec).all() else f"   recorded {rec.tolist()}")
        )
    return 0 if r.exact else 1


def cmd_report(a: argparse.Namespace) -> int:
    from ift_ros.report import write_report
    from ift_ros.ros.bag_campaign import campaign_record

    try:
        rec = campaign_record(a.bag)
    except IftRosError as exc:
        print(f"ift-ros report: {exc}", file=sys.stderr)
        return 2
    out = Path(a.out) if a.out else Path(a.bag) / "report"
    page = write_report(rec, out)
    print(f"report of {a.bag}: {page}")
    return 0


def cmd_replay(a: argparse.Namespace) -> int:
    from ift_ros.ros.tools.replay import run

    return run(a)


def cmd_bag(a: argparse.Namespace) -> int:
    from ift_ros.bag.reader import scan_bag
    from ift_ros.bag.repair import repair_bag

    try:
        if a.action == "repair":
            rep = repair_bag(a.bag)
            state = "was complete" if rep.was_complete else f"was incomplete ({rep.problem})"
            print(f"{rep.path}: {state}; now whole with {rep.messages} messages: {rep.topics}")
            return 0
        scan = scan_bag(a.bag)
    except IftRosError as exc:
        print(f"ift-ros bag {a.action}: {exc}", file=sys.stderr)
        return 2
    info: dict[str, Any] = {
        "path": str(scan.path),
        "complete": scan.complete,
        "problem": scan.problem,
        "messages": len(scan.messages),
        "topics": {t: {"type": v[0], "count": scan.count(t)} for t, v in scan.topics.items()},
    }
    if scan.messages:
        t0, t1 = scan.messages[0].log_time_ns, scan.messages[-1].log_time_ns
        info["duration_s"] = (max(m.log_time_ns for m in scan.messages) - min(t0, t1)) / 1e9
    print(json.dumps(info, indent=2))
    return 0 if scan.complete else 1


def add_parsers(sub: Any) -> None:
    """Add ``replay``, ``retune``, ``report`` and ``bag`` to the ``ift-ros`` command line."""
    from ift_ros.ros.tools.replay import add_arguments

    p = sub.add_parser("replay", help="publish a bag's topics with their recorded timing and QoS")
    add_arguments(p)
    p.set_defaults(func=cmd_replay)
    p = sub.add_parser("retune", help="re-compute every tuner update from a bag and compare with the record")
    p.add_argument("bag", type=Path)
    p.set_defaults(func=cmd_retune)
    p = sub.add_parser("report", help="figures (PNG) and a self-contained HTML page of a campaign bag")
    p.add_argument("bag", type=Path)
    p.add_argument("--out", help="output directory (default: BAG/report)")
    p.set_defaults(func=cmd_report)
    p = sub.add_parser("bag", help="inspect or repair a bag")
    p.add_argument("action", choices=("info", "repair"))
    p.add_argument("bag", type=Path)
    p.set_defaults(func=cmd_bag)

"""``ift-ros`` subcommands that work on bags: ``replay``, ``retune``, ``report``, ``bag info|repair``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from ift_ros.errors import IftRosError


def cmd_retune(a: argparse.Namespace) -> int:
    from ift_ros.ros.tools.bag_campaign import retune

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
    return 0 if r.reproduces else 1


def cmd_report(a: argparse.Namespace) -> int:
    from ift_ros.core.tune.autotune import AUTOTUNE_MODE
    from ift_ros.report import write_report
    from ift_ros.report.autotune import table_sb_db
    from ift_ros.report.html import write_autotune_report
    from ift_ros.ros.tools.bag_campaign import campaign_record, load_campaign, retune_campaign

    out = Path(a.out) if a.out else Path(a.bag) / "report"
    try:
        rc = load_campaign(a.bag)
        if rc.settings.mode == AUTOTUNE_MODE:  # its own account: the placement, |S| and J_e at each stage
            account = retune_campaign(rc).account
            assert account is not None
            sb_db = table_sb_db(rc.settings.feedback.bound)
            page = write_autotune_report(account, sb_db, out, title=f"{rc.campaign_id}: autotune")
            print(f"report of {a.bag}: {page}")
            return 0
        rec = campaign_record(rc)
    except IftRosError as exc:
        print(f"ift-ros report: {exc}", file=sys.stderr)
        return 2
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
    info = bag_info(scan)
    if a.json:
        print(json.dumps(info, indent=2))
    else:
        print(format_bag_info(info))
    return 0 if scan.complete else 1


def _metadata_topics(bag_dir: Path) -> tuple[str, dict[str, str]]:
    """The storage id and each topic's serialization format from a rosbag2 ``metadata.yaml`` (if there is one)."""
    meta = bag_dir / "metadata.yaml"
    if not meta.is_file():
        return "mcap", {}
    import yaml

    doc = (yaml.safe_load(meta.read_text()) or {}).get("rosbag2_bagfile_information", {})
    formats = {
        t["topic_metadata"]["name"]: str(t["topic_metadata"].get("serialization_format", "cdr"))
        for t in doc.get("topics_with_message_count", [])
    }
    return str(doc.get("storage_identifier", "mcap")), formats


def bag_info(scan: Any) -> dict[str, Any]:
    """What ``ift-ros bag info`` shows, as plain data (``--json``)."""
    path = Path(scan.path)
    bag_dir = path.parent if path.is_file() else path
    storage, formats = _metadata_topics(bag_dir)
    times = [m.log_time_ns for m in scan.messages]
    info: dict[str, Any] = {
        "path": str(scan.path),
        "storage": storage,
        "size_bytes": path.stat().st_size if path.is_file() else 0,
        "complete": scan.complete,
        "problem": scan.problem,
        "messages": len(scan.messages),
        "topics": {
            t: {"type": v[0], "count": scan.count(t), "serialization": formats.get(t, "cdr")}
            for t, v in scan.topics.items()
        },
    }
    if times:
        info["start_ns"], info["end_ns"] = min(times), max(times)
        info["duration_s"] = (info["end_ns"] - info["start_ns"]) / 1e9
    return info


def _when(t_ns: int) -> str:
    from datetime import UTC, datetime

    return datetime.fromtimestamp(t_ns / 1e9, UTC).strftime("%b %d %Y %H:%M:%S.%f")[:-3] + f" UTC ({t_ns / 1e9:.9f})"


def format_bag_info(info: dict[str, Any]) -> str:
    """A human summary, like ``ros2 bag info``: the bag, then a table of its topics."""
    from ift_ros.console import table

    size = info["size_bytes"]
    lines = [
        f"Files:          {Path(info['path']).name}",
        f"Bag size:       {size / 2**20:.1f} MiB" if size >= 2**20 else f"Bag size:       {size / 2**10:.1f} KiB",
        f"Storage id:     {info['storage']}",
        f"Duration:       {info.get('duration_s', 0.0):.3f} s",
    ]
    if "start_ns" in info:
        lines += [f"Start:          {_when(info['start_ns'])}", f"End:            {_when(info['end_ns'])}"]
    lines.append(f"Messages:       {info['messages']}")
    whole = "yes" if info["complete"] else f"no: {info['problem']} (`ift-ros bag repair` makes it whole)"
    lines.append(f"Complete:       {whole}")
    rows = [[t, v["type"], str(v["count"]), v["serialization"]] for t, v in info["topics"].items()]
    lines.append(table(["topic", "type", "count", "serialization"], rows, title="Topic information"))
    return "\n".join(lines)


def add_parsers(sub: Any) -> None:
    """Add ``replay``, ``retune``, ``report`` and ``bag`` to the ``ift-ros`` command line."""
    from ift_ros.ros.tools.replay import add_arguments

    p = sub.add_parser("replay", help="publish a bag's topics with their recorded timing and QoS")
    add_arguments(p)
    p.set_defaults(func=cmd_replay)
    from ift_ros.core.study.crosscheck import REL_TOLERANCE

    p = sub.add_parser(
        "retune",
        help="re-compute every tuner update from a bag and compare with the record: exit 0 if bit for bit or "
        f"within a relative {REL_TOLERANCE:.0e} (the measured difference is printed), 1 if a decision, the iteration "
        "count or a parameter beyond that differs",
    )
    p.add_argument("bag", type=Path)
    p.set_defaults(func=cmd_retune)
    p = sub.add_parser("report", help="figures (PNG) and a self-contained HTML page of a campaign bag")
    p.add_argument("bag", type=Path)
    p.add_argument("--out", help="output directory (default: BAG/report)")
    p.set_defaults(func=cmd_report)
    p = sub.add_parser("bag", help="inspect or repair a bag")
    p.add_argument("action", choices=("info", "repair"))
    p.add_argument("bag", type=Path)
    p.add_argument("--json", action="store_true", help="info as JSON, for scripts")
    p.set_defaults(func=cmd_bag)

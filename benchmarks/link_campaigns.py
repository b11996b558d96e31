#!/usr/bin/env python3
"""Benchmark: campaigns across the two-host split, the bytes each puts on the link, on a plain or a shaped link.

Two network namespaces joined by a veth pair (:mod:`ift_ros.ros.tools.hosts`; root needed) stand for the real-time
box and the workstation, found through ``--static-peers``. The recorder runs on the box beside the stage
(``--recorder box``, the default: the box runs the stage, the controller and the recorder, the workstation the
orchestrator and the tuner) or on the workstation (``--recorder workstation``). With ``--rate-mbit R`` both ends of
the link are shaped to ``R`` Mbit/s by a token bucket (:meth:`~ift_ros.ros.tools.hosts.TwoHosts.shape`); with
``--tunnel`` the two hosts talk through the userspace WireGuard tunnel of :mod:`ift_ros.ros.tools.lan`, DDS on the
tunnel only.

For each scenario (``wafer_stage``: 10 feedback iterations; ``mass_damper``: 10 feedforward iterations, each its
scenario's own campaign), ``--campaigns N`` times: both launchers start afresh, a client in the workstation runs the
campaign, and both stop. Each campaign is judged against the offline campaign (the same rho history and decisions to
:data:`~ift_ros.core.study.crosscheck.RESIMULATED_REL_TOLERANCE`, the bag complete); the bytes each way across the
link are counted for it, and the packets dropped on the way (each end's queue, the sockets' buffers); the launchers'
logs are searched for a liveness verdict on a node (taken for gone, restarted, deaf or hung: every node here lives).

Writes ``docs/bench/link_campaigns[_tunnel][_<R>mbit].json`` (``--out`` to change it).

``sudo .venv/bin/python benchmarks/link_campaigns.py [--rate-mbit 20 | --tunnel] [--campaigns 10]
[--scenarios wafer_stage,mass_damper] [--iterations 10] [--recorder box|workstation] [--logs DIR]``
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from ift_ros import ros_env
from ift_ros.ros.tools.hosts import TwoHosts
from ift_ros.ros.tools.lan import Lan
from ift_ros.testing.graphs import LaunchedGraph

ROOT = Path(__file__).resolve().parents[1]
MODES = {"wafer_stage": "feedback", "mass_damper": "feedforward"}
"""The campaign each scenario runs: its own mode (paper 1's feedback campaign, paper 2's feedforward one)."""
NODES = {
    "box": ("stage,controller,recorder", "orchestrator,tuner"),
    "workstation": ("stage,controller", "orchestrator,tuner,recorder"),
}
"""Where the recorder runs: the nodes of the real-time box and of the workstation."""
VERDICTS = re.compile(r"went away|is gone|not answering|restart|deaf|hung|died", re.IGNORECASE)
"""A launcher line that gives a liveness verdict on a node."""


def measure(domain_id: int, scenario: str, iterations: int, peers: str, interface: str = "") -> dict[str, Any]:
    """The client's part (run inside the workstation namespace): one campaign, judged against the offline one."""
    from ift_ros.core.scenario import load_scenario
    from ift_ros.core.study.crosscheck import RESIMULATED_REL_TOLERANCE, compare
    from ift_ros.core.tune.campaign import run_campaign
    from ift_ros.ros import convert
    from ift_ros.ros.tools.client import GraphClient, set_discovery, tune_request

    set_discovery("LOCALHOST", peers, interface=interface)
    sc = load_scenario(scenario)
    offline = run_campaign(sc.rig(), dataclasses.replace(sc.campaign, iterations=iterations))
    with GraphClient(domain_id=domain_id) as client:
        t0 = time.perf_counter()
        request = tune_request(mode=MODES[scenario], iterations=iterations)
        resp = client.tune(request, timeout_s=900.0)
        wall = time.perf_counter() - t0
    out: dict[str, Any] = {"success": bool(resp.success), "wall_s": wall, "message": str(resp.message)}
    if resp.success:
        decisions = ([bool(r.accepted) for r in resp.history], [s.accepted for s in offline.steps])
        same = compare(
            convert.rho_history(resp.history), offline.rho_history, decisions=decisions,
            rel_tolerance=RESIMULATED_REL_TOLERANCE,
        )  # fmt: skip
        out["equals_offline"] = bool(same.ok)
        out["bag_complete"] = "incomplete" not in resp.message and "not closed" not in resp.message
    return out


def drops(hosts: TwoHosts | Lan) -> dict[str, int]:
    """Packets lost so far on the way: dropped by each end's queue (``tc``), and UDP datagrams each namespace's
    sockets had no room for (``RcvbufErrors``, ``SndbufErrors``)."""
    out: dict[str, int] = {}
    for name, h in (("box", hosts.rt), ("workstation", hosts.ws)):
        tc = subprocess.run(h.command(["tc", "-s", "qdisc", "show", "dev", h.link]), capture_output=True, text=True)
        m = re.search(r"dropped (\d+)", tc.stdout)
        out[f"{name}_queue_dropped"] = int(m.group(1)) if m else 0
        snmp = subprocess.run(h.command(["cat", "/proc/net/snmp"]), capture_output=True, text=True).stdout
        udp = [line.split() for line in snmp.splitlines() if line.startswith("Udp:")]
        if len(udp) == 2:
            row = dict(zip(udp[0][1:], map(int, udp[1][1:]), strict=True))
            out[f"{name}_udp_rcvbuf_errors"] = row.get("RcvbufErrors", 0)
            out[f"{name}_udp_sndbuf_errors"] = row.get("SndbufErrors", 0)
    return out


def one_campaign(hosts: TwoHosts | Lan, scenario: str, a: argparse.Namespace, logs: list[str]) -> dict[str, Any]:
    """Launch the split graph on ``scenario`` afresh (the campaign is then the offline one: the scenario's
    controller, the same experiment ids), run one campaign from the workstation, count its bytes; the launchers'
    lines go to ``logs``."""
    client: list[str] = ["--peers", hosts.rt.address]
    if isinstance(hosts, Lan):  # DDS on the tunnel only, each end naming the other's tunnel address
        ws_end, rt_end = hosts.ws_tunnel, hosts.rt_tunnel
        ws_args = ["--interface", ws_end.interface, "--static-peers", rt_end.address]
        rt_args = ["--interface", rt_end.interface, "--static-peers", ws_end.address]
        client = ["--interface", ws_end.interface, "--peers", rt_end.address]
    else:
        ws_args, rt_args = ["--static-peers", hosts.rt.address], ["--static-peers", hosts.ws.address]
    common = ("--scenario", scenario)
    box, station = NODES[a.recorder]
    ws = LaunchedGraph(a.domain_id, *common, "--nodes", station, *ws_args, prefix=hosts.ws.command([]))
    rt = None
    try:
        env = {"FASTRTPS_DEFAULT_PROFILES_FILE": a.box_profile, **a.box_env} if a.box_profile else None
        rt = LaunchedGraph(a.domain_id, *common, "--nodes", box, *rt_args, prefix=hosts.rt.command([]), env=env)
        ws.wait_for_line("peers up:", 60.0)
        rx0, tx0 = hosts.ws.link_bytes()
        d0 = drops(hosts)
        proc = subprocess.run(
            hosts.ws.command([sys.executable, __file__, "--measure", "--domain-id", str(a.domain_id),
                              "--scenario", scenario, "--iterations", str(a.iterations), *client]),
            env=ros_env.child_env({"ROS_DOMAIN_ID": str(a.domain_id)}),
            capture_output=True, text=True, timeout=1200,
        )  # fmt: skip
        rx1, tx1 = hosts.ws.link_bytes()
        if proc.returncode != 0:
            run: dict[str, Any] = {"success": False, "message": f"client failed: {proc.stderr[-2000:]}"}
        else:
            run = json.loads(proc.stdout.strip().splitlines()[-1])
        run.update(bytes_to_workstation=rx1 - rx0, bytes_from_workstation=tx1 - tx0)
        run["dropped"] = {k: v - d0[k] for k, v in drops(hosts).items()}
    finally:
        for g in (rt, ws):
            if g is not None:
                g.stop()
        logs.extend(line for g in (ws, rt) if g is not None for line in g.lines)
    run["liveness_lines"] = [line for line in logs if VERDICTS.search(line)]
    return run


def run_scenario(hosts: TwoHosts | Lan, scenario: str, a: argparse.Namespace) -> dict[str, Any]:
    """``a.campaigns`` campaigns on ``scenario``, each on a graph of its own."""
    runs: list[dict[str, Any]] = []
    for i in range(a.campaigns):
        logs: list[str] = []
        run = one_campaign(hosts, scenario, a, logs)
        runs.append(run)
        if a.logs is not None:
            a.logs.mkdir(parents=True, exist_ok=True)
            (a.logs / f"{scenario}_{i + 1}.log").write_text("\n".join(logs) + "\n")
        print(
            f"{scenario} {i + 1}/{a.campaigns}: {'ok' if run['success'] else 'FAILED'} "
            f"{run.get('wall_s', float('nan')):.1f} s, {run['bytes_to_workstation'] / 1e6:.1f} MB to the "
            f"workstation, {run['bytes_from_workstation'] / 1e6:.2f} MB back, = offline: "
            f"{run.get('equals_offline')}, bag complete: {run.get('bag_complete')}; liveness lines: "
            f"{len(run['liveness_lines'])}; dropped {run['dropped']}"
            + ("" if run["success"] else f"; {run['message'][:300]}"),
            flush=True,
        )
    ok = [r for r in runs if r["success"] and r.get("equals_offline") and r.get("bag_complete")]
    return {
        "mode": MODES[scenario],
        "iterations": a.iterations,
        "campaigns": len(runs),
        "succeeded_equal_complete": len(ok),
        "with_liveness_lines": sum(1 for r in runs if r["liveness_lines"]),
        "median_bytes_to_workstation": statistics.median(r["bytes_to_workstation"] for r in runs),
        "median_bytes_from_workstation": statistics.median(r["bytes_from_workstation"] for r in runs),
        "median_wall_s": statistics.median(r["wall_s"] for r in ok) if ok else None,
        "runs": runs,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--domain-id", type=int, default=1 + os.getpid() % 100)
    p.add_argument("--rate-mbit", type=float, default=0.0, help="shape the link to this rate (default: unshaped)")
    p.add_argument("--campaigns", type=int, default=3, help="campaigns per scenario (default 3)")
    p.add_argument("--iterations", type=int, default=10)
    p.add_argument("--scenarios", default="wafer_stage,mass_damper")
    p.add_argument("--tunnel", action="store_true", help="over the WireGuard tunnel of ift_ros.ros.tools.lan")
    p.add_argument("--recorder", choices=sorted(NODES), default="box", help="where the recorder runs (default box)")
    p.add_argument("--logs", type=Path, default=None, help="write both launchers' logs into this folder")
    p.add_argument("--box-profile", default="", help="a Fast DDS profile for the box's processes")
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--measure", action="store_true", help=argparse.SUPPRESS)  # the client's part, in a namespace
    p.add_argument("--scenario", default="", help=argparse.SUPPRESS)
    p.add_argument("--peers", default="", help=argparse.SUPPRESS)
    p.add_argument("--interface", default="", help=argparse.SUPPRESS)
    p.add_argument("--box-env", default="", help="NAME=VALUE,... for the box's processes")
    a = p.parse_args(argv)
    if a.tunnel and a.rate_mbit:
        p.error("--rate-mbit shapes the veth link, not the tunnel's bridge: give one of them")
    a.box_env = dict(kv.split("=", 1) for kv in a.box_env.split(",") if kv)
    if a.measure:
        print(json.dumps(measure(a.domain_id, a.scenario, a.iterations, a.peers, a.interface)))
        return 0
    rate = f"_{a.rate_mbit:g}mbit" if a.rate_mbit else ""
    out = a.out or ROOT / "docs" / "bench" / f"link_campaigns{'_tunnel' if a.tunnel else ''}{rate}.json"
    figures: dict[str, Any] = {
        "cpus": os.cpu_count(),
        "rate_mbit": a.rate_mbit or None,
        "recorder_on": a.recorder,
        "link": "WireGuard tunnel (wireguard-go)" if a.tunnel else "veth",
        "scenarios": {},
    }
    with Lan(tunnel=True) if a.tunnel else TwoHosts() as hosts:
        if a.rate_mbit and isinstance(hosts, TwoHosts):
            hosts.shape(a.rate_mbit)
        for scenario in a.scenarios.split(","):
            figures["scenarios"][scenario] = fig = run_scenario(hosts, scenario, a)
            print(
                f"{scenario}: {fig['succeeded_equal_complete']} of {fig['campaigns']} campaigns succeeded, equal to "
                f"the offline one, bag complete; median {fig['median_bytes_to_workstation'] / 1e6:.1f} MB to the "
                f"workstation; campaigns with liveness lines: {fig['with_liveness_lines']}",
                flush=True,
            )
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(figures, indent=1) + "\n")
    print(f"written {out}")
    return 0 if all(f["succeeded_equal_complete"] == f["campaigns"] for f in figures["scenarios"].values()) else 1


if __name__ == "__main__":
    raise SystemExit(main())

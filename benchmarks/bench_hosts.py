#!/usr/bin/env python3
"""Benchmark: the graph on one host against the graph across two emulated hosts (root needed).

Two network namespaces joined by a veth pair (:mod:`ift_ros.ros.tools.hosts`) stand for the real-time box and the
workstation. Layouts, one after the other on the same link:

* ``one_host``: one launcher in the workstation namespace starts all five nodes (localhost discovery);
* ``two_hosts``: the stage and the controller in the real-time box (``--nodes stage,controller``), the
  orchestrator, the tuner and the recorder in the workstation (``--nodes orchestrator,tuner,recorder``), found
  through ``--static-peers`` (or ``--discovery SUBNET`` with ``--subnet``);
* ``tunnel``: the same split over a WireGuard tunnel between the two hosts (:mod:`ift_ros.ros.tools.lan`: three
  hosts on one bridge, the third idle), DDS on the tunnel only (``--interface``, the other end's tunnel address as
  static peer), the client too.

For each: the launchers' time to ready (and, across hosts, when the workstation's launcher saw its peers), then,
from a client in the workstation namespace: a 10-iteration constrained campaign twice (cold, warm; the first must
repeat the offline campaign to 1e-9) and the median round trips of the calls a campaign is made of
(``benchmarks/bench_graph.py``'s :func:`latencies_ms`): ``get_parameters`` to ``/controller``, a stage experiment and a
controller parameter set cross the link in ``two_hosts``; an IFT triple's three stage experiments do too.

``sudo .venv/bin/python benchmarks/bench_hosts.py [--calls 20] [--subnet] [--layouts one_host,two_hosts,tunnel]
[--out out/bench_hosts.json]``: writes ``out/bench_hosts.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import re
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


def _seconds(g: LaunchedGraph, text: str, pattern: str, timeout_s: float = 60.0) -> float:
    """The figure (``pattern``'s one group: seconds) of the launcher's first line containing ``text``."""
    m = re.search(pattern, g.wait_for_line(text, timeout_s))
    if not m:
        raise SystemExit(f"launcher: no {text!r} line:\n" + "\n".join(g.lines[-30:]))
    return float(m.group(1))


def measure(domain_id: int, iterations: int, calls: int, interface: str = "", peers: str = "") -> dict[str, Any]:
    """The client's part (run inside the workstation namespace): two campaigns and the round trips."""
    import numpy as np
    from bench_graph import latencies_ms  # type: ignore[import-not-found]

    from ift_ros.core.scenario import load_scenario
    from ift_ros.core.tune.campaign import run_campaign
    from ift_ros.ros import convert
    from ift_ros.ros.tools.client import GraphClient, set_discovery, tune_request

    set_discovery("LOCALHOST", peers, interface=interface)
    sc = load_scenario("wafer_stage")
    offline = run_campaign(sc.rig(), dataclasses.replace(sc.campaign, iterations=iterations))
    out: dict[str, Any] = {}
    with GraphClient(domain_id=domain_id) as client:
        times, same = [], False
        for i in range(2):
            t0 = time.perf_counter()
            resp = client.tune(tune_request(mode="feedback", iterations=iterations), timeout_s=600.0)
            times.append(time.perf_counter() - t0)
            if not resp.success:  # a figure too (over a slow tunnel, say): the round trips are still measured
                out["campaign_error"] = str(resp.message)
                out["bag_complete"] = False
                break
            if i == 0:
                same = bool(np.allclose(convert.rho_history(resp.history), offline.rho_history, rtol=1e-9, atol=0))
                out["bag_complete"] = "incomplete" not in resp.message and "not closed" not in resp.message
                out["cold_campaign_message"] = str(resp.message)
        times += [float("nan")] * (2 - len(times))
        out.update(campaign_cold_s=times[0], campaign_warm_s=times[1], equals_offline_1e9=same)
        out["round_trip_median_ms"] = latencies_ms(client, calls)
    return out


def run_layout(hosts: TwoHosts | Lan, layout: str, domain_id: int, a: argparse.Namespace) -> dict[str, Any]:
    launched: list[LaunchedGraph] = []
    fig: dict[str, Any] = {}
    client: list[str] = []
    try:
        if layout == "one_host":
            ws = LaunchedGraph(domain_id, prefix=hosts.ws.command([]))
            launched.append(ws)
            fig["time_to_ready_s"] = ws.time_to_ready_s
        else:
            if isinstance(hosts, Lan):
                ws_end, rt_end = hosts.ws_tunnel, hosts.rt_tunnel
                ws_args = ["--interface", ws_end.interface, "--static-peers", rt_end.address]
                rt_args = ["--interface", rt_end.interface, "--static-peers", ws_end.address]
                client = ["--interface", ws_end.interface, "--peers", rt_end.address]
            elif a.subnet:
                ws_args, rt_args = ["--discovery", "SUBNET"], ["--discovery", "SUBNET"]
                client = ["--peers", hosts.rt.address]  # the client finds the box's nodes by name
            else:
                ws_args, rt_args = ["--static-peers", hosts.rt.address], ["--static-peers", hosts.ws.address]
                client = ["--peers", hosts.rt.address]
            ws_nodes = ("--nodes", "orchestrator,tuner,recorder")
            ws = LaunchedGraph(domain_id, *ws_nodes, *ws_args, prefix=hosts.ws.command([]))
            launched.append(ws)
            rt = LaunchedGraph(domain_id, "--nodes", "stage,controller", *rt_args, prefix=hosts.rt.command([]))
            launched.append(rt)
            fig["workstation_ready_s"], fig["realtime_box_ready_s"] = ws.time_to_ready_s, rt.time_to_ready_s
            fig["workstation_peers_up_s"] = _seconds(ws, "peers up:", r"\(([0-9.]+) s after start\)")
        rx0, tx0 = hosts.ws.link_bytes()
        proc = subprocess.run(
            hosts.ws.command(
                [sys.executable, __file__, "--measure", "--domain-id", str(domain_id), "--calls", str(a.calls), *client]
            ),
            env=ros_env.child_env({"ROS_DOMAIN_ID": str(domain_id)}),
            capture_output=True,
            text=True,
            timeout=900,
        )
        if proc.returncode != 0:
            raise SystemExit(f"{layout}: client failed:\n{proc.stdout}\n{proc.stderr}")
        fig.update(json.loads(proc.stdout.strip().splitlines()[-1]))
        rx1, tx1 = hosts.ws.link_bytes()
        fig["link_bytes_to_workstation"], fig["link_bytes_from_workstation"] = rx1 - rx0, tx1 - tx0
    finally:
        for g in launched:
            g.stop()
    return fig


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--domain-id", type=int, default=1 + os.getpid() % 100)
    p.add_argument("--calls", type=int, default=20, help="calls per round-trip figure (default 20)")
    p.add_argument("--iterations", type=int, default=10)
    p.add_argument("--subnet", action="store_true", help="two hosts discover by multicast (default: static peers)")
    p.add_argument("--out", type=Path, default=ROOT / "out" / "bench_hosts.json")
    p.add_argument(
        "--layouts", default="one_host,two_hosts,tunnel", help="which, in order (default one_host,two_hosts,tunnel)"
    )
    p.add_argument("--measure", action="store_true", help=argparse.SUPPRESS)  # the client's part, in a namespace
    p.add_argument("--interface", default="", help=argparse.SUPPRESS)  # the client's, in the tunnel layout
    p.add_argument("--peers", default="", help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.measure:
        print(json.dumps(measure(a.domain_id, a.iterations, a.calls, a.interface, a.peers)))
        return 0
    figures: dict[str, Any] = {"cpus": os.cpu_count(), "discovery": "SUBNET" if a.subnet else "static peers"}
    layouts = a.layouts.split(",")
    with TwoHosts() as two, Lan(tunnel="tunnel" in layouts) as lan:
        for layout in layouts:
            hosts: TwoHosts | Lan = lan if layout == "tunnel" else two
            fig = figures[layout] = run_layout(hosts, layout, a.domain_id, a)
            rt = fig["round_trip_median_ms"]
            ready = (
                f"ready {fig['time_to_ready_s']:.2f} s"
                if layout == "one_host"
                else f"ready: workstation {fig['workstation_ready_s']:.2f} s, real-time box "
                f"{fig['realtime_box_ready_s']:.2f} s, peers up {fig['workstation_peers_up_s']:.2f} s"
            )
            print(
                f"{layout}: {ready}; campaign cold {fig['campaign_cold_s']:.3f} s, warm {fig['campaign_warm_s']:.3f} s,"
                f" = offline: {fig['equals_offline_1e9']}, bag complete: {fig['bag_complete']}; round trips (median"
                " ms): " + ", ".join(f"{k} {v:.2f}" for k, v in rt.items()),
                flush=True,
            )
            if "campaign_error" in fig:
                print(f"{layout}: the campaign failed: {fig['campaign_error']}", flush=True)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(figures, indent=1) + "\n")
    print(f"written {a.out}")
    ok = all(figures[k]["equals_offline_1e9"] and figures[k]["bag_complete"] for k in layouts)
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())

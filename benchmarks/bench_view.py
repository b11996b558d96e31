#!/usr/bin/env python3
"""Benchmark: what the live view costs a campaign.

The same campaign through the launched graph without the view,
with the view and a connected Foxglove client (``scripts/foxglove_client``: subscribed to every channel, decoding
every message), and with the view and a stalled client (connected, subscribed, never reading).

Target (issue: watch a campaign live in Foxglove): each with-view campaign within 5 % of the one without, and the
same result (the campaign's J_e series and final parameters, bit for bit).

``.venv/bin/python benchmarks/bench_view.py [--scenario wafer_stage] [--mode feedback] [--iterations 3] [--runs 3]
[--rounds 2] [--domain-id N] [--json docs/bench/view_overhead.json] [--doc docs/view.md]``: writes
``docs/bench/view_overhead.json`` and ``docs/view.md``.

Each configuration is a graph of its own (``--single-process``), started, given one warm-up campaign (the first
campaign of a process is slower), then ``--runs`` campaigns timed at the client, from the request to the answer
(one client per graph, which has found the tuner in the warm-up: no discovery is timed).
``--rounds`` repeats the sweep, the configurations in the reverse order each round, so a load that comes and goes
on the machine falls on every configuration. The figures are the medians over all timed campaigns.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from ift_ros.ros.errors import GraphError
from ift_ros.ros.tools.client import GraphClient, tune_request
from ift_ros.testing.graphs import LaunchedGraph
from ift_ros.testing.view_client import ViewClient, client_missing

ROOT = Path(__file__).resolve().parents[1]


CONFIGS = ("no view", "view + client", "view + stalled client")
TARGET = 1.05
"""A with-view campaign's wall time over the one without, at most."""


def cpu_s(pid: int) -> float:
    """CPU time (user + system) process ``pid`` has used so far, s; NaN once it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return float("nan")
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _campaign(client: GraphClient, mode: str, iterations: int) -> tuple[float, dict[str, Any]]:
    """One campaign from ``client`` (which has found the tuner: the warm-up's call): its wall from the request to
    the answer, s, and its result."""
    t0 = time.perf_counter()
    resp = client.tune(tune_request(mode=mode, iterations=iterations))
    wall = time.perf_counter() - t0
    if not resp.success:
        raise RuntimeError(f"campaign failed: {resp.message}")
    result = {
        "cost_e": [float(r.cost_e) for r in resp.history],
        "final_parameters": [float(x) for x in resp.final_parameters],
        "final_cost_e": float(resp.final_cost_e),
    }
    return wall, result


def run_config(
    config: str, a: argparse.Namespace, tmp: Path, failures: list[str], cpu: dict[str, list[float]]
) -> tuple[list[float], list[dict[str, Any]], str]:
    """One graph in ``config``: a warm-up campaign, then ``a.runs`` timed ones; returns the walls (s), the results
    and the viewer's closing line, and adds each timed campaign's CPU time (s) of the graph's process, the viewer's
    and the client's to ``cpu``. A campaign that fails is named in ``failures`` and not timed."""
    view = [] if config == "no view" else ["--view", "0"]
    record = [] if a.record else ["--no-record"]
    g = LaunchedGraph(a.domain_id, "--scenario", a.scenario, "--single-process", *record, *view)
    clients: list[ViewClient] = []
    tuner = None
    try:
        if view:
            m = re.search(r"ws://127\.0\.0\.1:\d+", g.wait_for_line("viewer: serving", 30.0))
            if not m:
                raise RuntimeError("the viewer did not start:\n" + "\n".join(g.lines[-20:]))
            clients.append(ViewClient(m.group(0), tmp / f"{len(os.listdir(tmp))}.json", stall="stalled" in config))
        tuner = GraphClient(domain_id=a.domain_id)  # one client for every campaign: no discovery in a timed one
        _campaign(tuner, a.mode, a.iterations)
        walls, results = [], []
        pids = {"graph": g.node_pids["graph"], "viewer": g.node_pids.get("viewer", 0)}
        pids |= {"client": clients[0].proc.pid} if clients else {}
        for _ in range(a.runs):
            before = {k: cpu_s(p) for k, p in pids.items() if p}
            try:
                wall, result = _campaign(tuner, a.mode, a.iterations)
            except (GraphError, RuntimeError) as exc:  # counted, not timed: a loaded machine can lose a peer
                failures.append(f"{config}: {exc}")
                continue
            walls.append(wall)
            results.append(result)
            for k, t0 in before.items():
                cpu.setdefault(k, []).append(cpu_s(pids[k]) - t0)
        for c in clients:
            c.stop()
    finally:
        if tuner is not None:
            tuner.close()
        g.stop()
    closing = next((line for line in reversed(g.lines) if "messages served" in line), "")
    return walls, results, closing.split("viewer: ", 1)[-1]


INTERVAL_RESAMPLES = 4000
"""Bootstrap resamples of the interval of a ratio of medians (:func:`ratio_interval`)."""


def ratio_interval(walls: list[float], base: list[float], seed: int = 0) -> tuple[float, float]:
    """The 95 % bootstrap interval of ``median(walls) / median(base)``: both samples drawn again with replacement
    :data:`INTERVAL_RESAMPLES` times (a fixed seed, so a rendering is reproducible), the 2.5th and 97.5th percentiles
    of the ratios. A ratio whose interval lies below the target is resolved by the data; one whose interval straddles
    it is not, whatever its median says."""
    rng = np.random.default_rng(seed)
    w, b = np.asarray(walls, dtype=float), np.asarray(base, dtype=float)
    ratios = np.median(rng.choice(w, (INTERVAL_RESAMPLES, w.size)), axis=1) / np.median(
        rng.choice(b, (INTERVAL_RESAMPLES, b.size)), axis=1
    )
    lo, hi = np.percentile(ratios, [2.5, 97.5])
    return float(lo), float(hi)


def render(out: dict[str, Any]) -> str:
    """docs/view.md from a run's figures (``--render JSON`` writes it again without measuring)."""
    walls, median, same = out["walls_s"], out["median_s"], out["same_result_as_no_view"]
    base = median["no view"]
    interval = {c: ratio_interval(walls[c], walls["no view"]) for c in CONFIGS[1:]}
    rows = "\n".join(
        f"| {c} | {median[c]:.2f} | {min(walls[c]):.2f} - {max(walls[c]):.2f} | {median[c] / base:.3f} | "
        + (f"{interval[c][0]:.3f} - {interval[c][1]:.3f}" if c in interval else "-")
        + f" | {'yes' if same[c] else 'NO'} |"
        for c in CONFIGS
    )
    resolved = [c for c in interval if interval[c][1] <= out["target_ratio"]]
    unresolved = [c for c in interval if c not in resolved]
    served = "\n".join(f"- {c}: {'; '.join(v)}" for c, v in out["viewer_closing"].items())
    cpu = out["median_cpu_s"]
    cpu_rows = "\n".join(
        f"| {c} | "
        + " | ".join(f"{cpu[c][k]:.2f}" if k in cpu[c] else "-" for k in ("graph", "viewer", "client"))
        + " |"
        for c in CONFIGS
    )
    record = "" if out["recorder"] else " --no-record"
    narrowest = min(max(w) - min(w) for w in walls.values())
    widest_gap = max(median.values()) - min(median.values())
    spread = (
        f"The narrowest range of one configuration ({narrowest:.2f} s) is wider than the largest difference of the "
        f"medians ({widest_gap:.2f} s): at this load the walls do not separate the configurations."
        if narrowest > widest_gap
        else f"The largest difference of the medians is {widest_gap:.2f} s, the narrowest range {narrowest:.2f} s."
    )
    return f"""# The live view (Foxglove)

`scripts/launch.py --view [PORT] [--view-host HOST]` starts the `viewer` node
([ift_ros/ros/nodes/viewer.py](../ift_ros/ros/nodes/viewer.py)), a process of its own: a Foxglove WebSocket server
(`foxglove-sdk`) on 127.0.0.1 unless `--view-host` says otherwise, one channel per topic of
[ift_ros/ros/view.py](../ift_ros/ros/view.py)'s `VIEWED`, with the message's ROS 2 type as its schema (`ros2msg`) and
the CDR bytes DDS delivered as its messages, so the layout
[share/ift_ros/foxglove_layout.json](../share/ift_ros/foxglove_layout.json) reads the live view and a bag alike. The
stage's telemetry is shown at most `telemetry_hz` (20) batches per second, stated in the channel's metadata; the
bag keeps every batch. The view reads the telemetry best effort (`runtime/qos.py`'s `DISPLAY`), so the stage's
writer neither waits for its acknowledgements nor repairs what it missed. A full queue drops display messages, and
the server keeps at most `backlog` messages per client, dropping a stalled client's oldest: no publisher waits for
the view. A client that subscribes to a latched topic (the controller's sets, the FRF, the campaign) is sent its last
message.

The layout is built with the SDK's `foxglove.layouts` (`scripts/view_layout.py` writes it). |S| of the controller
in force on the measured FRF, S_b and the FRF's |P|, in dB over frequency, are computed inside Foxglove by the
layout's user script ([share/ift_ros/sensitivity_script.ts](../share/ift_ros/sensitivity_script.ts)) from
`/orchestrator/frf`, `/controller/realisation` and `/tuner/campaign` (a constant S_b only; a bound given as a
curve is not drawn), so they show live and on a bag alike; `tests/ros/test_view_layout.py` checks the script's |S|
against `core.tune.ift.sensitivity_db`. In a campaign that changes the feedback loop (feedback, combined,
autotune), the tuner publishes `/tuner/sensitivity` (`SensitivityCheck`) for every set it applies and every
candidate its gate refuses (the refinement's refusals in autotune are named in the progress note only): |S| of
the set on the campaign's measured FRF, S_b there (a curve too), `max_s_db`, `g_db`, applied or not and the
gate's reason; the layout plots the latest against S_b, live and on a bag (the recorder keeps the topic);
`tests/ros/nodes/test_recording.py` checks each against scipy's `sosfreqz` of the realisation in force. The server
accepts the subprotocol `foxglove.sdk.v1` only; `@foxglove/ws-protocol` 0.8's client speaks the same protocol under it
(`scripts/foxglove_client/client.mjs`, the tests' client).

## What it costs a campaign

Written by `benchmarks/bench_view.py` ({out["scenario"]}, {out["mode"]}, {out["iterations"]} iterations,
{out["runs_per_round"]} timed campaigns per configuration in each of {out["rounds"]} rounds, after a warm-up campaign;
each configuration a graph of its own, `--single-process`{record}; {out["cpus"]} CPUs shared with other work, load
average {out["load_avg_at_end"][0]:.2f} at the end). Wall time of a campaign at the client, from the request to the
answer (one client per graph, which found the tuner in the warm-up):

| configuration | median (s) | range (s) | ratio to no view | 95 % interval of the ratio | same result |
| --- | --- | --- | --- | --- | --- |
{rows}

CPU time per campaign (median, s), of the graph's process, the viewer's and the client's (node): what the view
takes from the machine, whatever else runs on it:

| configuration | graph | viewer | client |
| --- | --- | --- | --- |
{cpu_rows}

Within the target: {", ".join(c for c in CONFIGS[1:] if out["within_target"][c]) or "none"}; not within:
{", ".join(c for c in CONFIGS[1:] if not out["within_target"][c]) or "none"}. {spread} The interval is the
bootstrap's ({INTERVAL_RESAMPLES} resamples of each configuration's walls): below the target for
{", ".join(resolved) or "none"}; reaching above it for {", ".join(unresolved) or "none"}, where these walls do not
show the ratio to be within the target, whatever its median.

Target: each ratio at most {out["target_ratio"]:g}; "same result": every campaign's J_e series, final parameters and
final J_e equal, bit for bit, to those of the campaign in the same place of the first graph without the view (a
campaign starts from the controller the one before it left).

What the viewer served (its closing log line, per graph):

{served}

Campaigns that failed (not timed): {"; ".join(out["failed_campaigns"]) or "none"}.
"""


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default="wafer_stage")
    p.add_argument("--mode", default="feedback")
    p.add_argument("--iterations", type=int, default=3)
    p.add_argument("--runs", type=int, default=3, help="timed campaigns per configuration and round")
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("--no-record", dest="record", action="store_false", help="without the recorder (default: with)")
    p.add_argument("--domain-id", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "61") or 61))
    p.add_argument("--json", type=Path, default=ROOT / "docs" / "bench" / "view_overhead.json")
    p.add_argument("--doc", type=Path, default=ROOT / "docs" / "view.md")
    p.add_argument("--render", type=Path, default=None, metavar="JSON", help="write --doc from a run's JSON; no run")
    a = p.parse_args()
    if a.render is not None:
        a.doc.write_text(render(json.loads(a.render.read_text())))
        return 0
    if client_missing():
        print(f"bench_view: {client_missing()}", file=sys.stderr)
        return 2
    walls: dict[str, list[float]] = {c: [] for c in CONFIGS}
    results: dict[str, list[dict[str, Any]]] = {c: [] for c in CONFIGS}
    viewer: dict[str, list[str]] = {c: [] for c in CONFIGS[1:]}
    failures: list[str] = []
    cpu: dict[str, dict[str, list[float]]] = {c: {} for c in CONFIGS}
    with tempfile.TemporaryDirectory(prefix="bench_view_") as tmp:
        for r in range(a.rounds):
            for config in CONFIGS if r % 2 == 0 else tuple(reversed(CONFIGS)):
                w, res, closing = run_config(config, a, Path(tmp), failures, cpu[config])
                walls[config] += w
                results[config] += res
                if config in viewer:
                    viewer[config].append(closing)
                print(f"round {r + 1} {config}: " + ", ".join(f"{x:.2f} s" for x in w), flush=True)
    median = {c: statistics.median(w) for c, w in walls.items()}
    base = median["no view"]
    # each graph runs the same sequence (a campaign starts from the controller the one before left): the k-th timed
    # campaign of every graph is compared with the k-th of the first graph without the view
    reference = results["no view"][: a.runs]
    same = {c: all(res == reference[i % a.runs] for i, res in enumerate(results[c])) for c in CONFIGS}
    out = {
        "scenario": a.scenario,
        "mode": a.mode,
        "iterations": a.iterations,
        "runs_per_round": a.runs,
        "rounds": a.rounds,
        "recorder": a.record,
        "cpus": os.cpu_count(),
        "load_avg_at_end": list(os.getloadavg()),
        "walls_s": walls,
        "median_s": median,
        "ratio_to_no_view": {c: median[c] / base for c in CONFIGS},
        "target_ratio": TARGET,
        "within_target": {c: median[c] / base <= TARGET for c in CONFIGS},
        "same_result_as_no_view": same,
        "viewer_closing": viewer,
        "failed_campaigns": failures,
        "cpu_s_per_campaign": cpu,
        "median_cpu_s": {c: {k: statistics.median(v) for k, v in d.items()} for c, d in cpu.items()},
    }
    a.json.parent.mkdir(parents=True, exist_ok=True)
    a.json.write_text(json.dumps(out, indent=2) + "\n")
    a.doc.write_text(render(out))
    print(json.dumps({"median_s": median, "ratio": out["ratio_to_no_view"], "same": same}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

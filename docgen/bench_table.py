#!/usr/bin/env python3
"""Print the Markdown tables of docs/results.md from the JSON that the graph and two-host benchmarks write.

    .venv/bin/python docgen/bench_table.py graph docs/bench/bench_graph_loopback_run*.json
    .venv/bin/python docgen/bench_table.py hosts docs/bench/bench_hosts_run*.json

``graph``: one column per run of ``benchmarks/bench_graph.py`` (each ratio taken within its run against the
bare-rclpy floor of ``benchmarks/bench_floor.py``); ``hosts``: one host against two hosts, per run of
``benchmarks/bench_hosts.py``.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

Row = tuple[str, Callable[[dict[str, Any]], str]]


def _ms(key: str) -> Callable[[dict[str, Any]], str]:
    return lambda d: f"{d['round_trip_median_ms'][key]:.2f}"


GRAPH_ROWS: tuple[Row, ...] = (
    ("`get_parameters` to `/controller`, median [ms]", _ms("get_parameters")),
    ("floor: `get_parameters` to a bare node [ms]", lambda d: f"{d['floor']['get_parameters_ms']:.2f}"),
    ("ratio (target <= 1.5)", lambda d: f"{d['ratios']['get_parameters_vs_floor']:.2f}"),
    (
        "stage experiment, median [ms] (its simulation)",
        lambda d: f"{_ms('stage_experiment')(d)} ({_ms('stage_simulation')(d)})",
    ),
    ("floor: trace round trip [ms]", lambda d: f"{d['floor']['trace_round_trip_ms']:.2f}"),
    ("stage overhead / floor (target <= 1.5)", lambda d: f"{d['ratios']['stage_overhead_vs_floor_trace']:.2f}"),
    ("IFT triple via the orchestrator (t_s, e_m, y_m), median [ms]", _ms("ift_triple")),
    ("triple overhead / floor (target <= 4)", lambda d: f"{d['ratios']['triple_overhead_vs_floor_trace']:.2f}"),
    ("the triple with whole traces [ms]", _ms("ift_triple_whole_traces")),
    ("controller parameter set of `kp` (the gate judges it) [ms]", _ms("controller_parameter_set")),
    (
        "10-iteration campaign, warm: graph / offline [s]",
        lambda d: f"{d['graph_warm_s']:.3f} / {d['offline_warm_s']:.3f}",
    ),
    ("warm ratio (target <= 1.3)", lambda d: f"{d['ratio_warm']:.2f}"),
    ("the same, cold: graph / offline [s]", lambda d: f"{d['graph_cold_s']:.3f} / {d['offline_cold_s']:.3f}"),
    ("cold ratio (target <= 1.5)", lambda d: f"{d['ratio_cold']:.2f}"),
    (
        "lockstep [k samples/s] / floor ping-pong",
        lambda d: f"{d['lockstep_samples_per_s'] / 1e3:.2f} / {d['floor']['ping_pong_per_s'] / 1e3:.2f}",
    ),
    ("lockstep ratio (target >= 0.7)", lambda d: f"{d['ratios']['lockstep_vs_floor_ping_pong']:.2f}"),
    ("graph campaign == offline campaign (1e-9)", lambda d: "yes" if d["graph_equals_offline_1e9"] else "no"),
    ("launcher, time to ready (5 processes) [s]", lambda d: f"{d['time_to_ready_s']:.2f}"),
    ("embedded at `real_time_factor` 1, achieved", lambda d: f"{d['achieved_real_time_factor_at_1']['embedded']:.4f}"),
)


def _layout(key: str, fmt: Callable[[dict[str, Any]], str]) -> Callable[[dict[str, Any]], str]:
    return lambda d: fmt(d[key]) if key in d else "-"


HOSTS_ROWS: tuple[Row, ...] = tuple(
    (f"{label} ({layout.replace('_', ' ')})", _layout(layout, fmt))
    for label, fmt in (
        ("`get_parameters` to `/controller` [ms]", _ms("get_parameters")),
        (
            "stage experiment (its simulation) [ms]",
            lambda d: f"{_ms('stage_experiment')(d)} ({_ms('stage_simulation')(d)})",
        ),
        ("IFT triple via the orchestrator [ms]", _ms("ift_triple")),
        ("the same with whole traces [ms]", _ms("ift_triple_whole_traces")),
        ("controller parameter set [ms]", _ms("controller_parameter_set")),
        (
            "10-iteration campaign, cold / warm [s]",
            lambda d: f"{d['campaign_cold_s']:.2f} / {d['campaign_warm_s']:.2f}",
        ),
        (
            "campaign == offline (1e-9), bag complete",
            lambda d: f"{'yes' if d['equals_offline_1e9'] else 'no'}, {'yes' if d['bag_complete'] else 'no'}",
        ),
        ("bytes to the workstation over the link [MB]", lambda d: f"{d['link_bytes_to_workstation'] / 1e6:.0f}"),
    )
    for layout in ("one_host", "two_hosts")
)


def table(rows: Sequence[Row], runs: Sequence[dict[str, Any]]) -> str:
    """One row per figure, one column per run."""
    lines = ["| figure | " + " | ".join(f"run {i + 1}" for i in range(len(runs))) + " |"]
    lines.append("| --- " * (len(runs) + 1) + "|")
    for label, fmt in rows:
        lines.append(f"| {label} | {' | '.join(fmt(d) for d in runs)} |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("kind", choices=("graph", "hosts"))
    ap.add_argument("json", nargs="+", type=Path)
    args = ap.parse_args(argv)
    runs = [json.loads(p.read_text()) for p in sorted(args.json)]
    print(table(GRAPH_ROWS if args.kind == "graph" else HOSTS_ROWS, runs))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

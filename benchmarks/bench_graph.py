#!/usr/bin/env python3
"""Benchmark: the ROS 2 graph against the same campaign offline and against the bare-rclpy floor.

A 10-iteration constrained feedback campaign through the ROS 2 graph (embedded mode) against the
same campaign offline in one process; the round trips a campaign is made of against the bare-rclpy floor measured
in the same run (:mod:`bench_floor`: a parameter round trip, a service answering with a trace as large as the
stage's, a topic ping-pong, each between two processes); the launcher's time to ready, lockstep's samples/s and
the achieved real-time factor at ``real_time_factor = 1``.

Targets, each printed as a ratio beside its figure and written to the JSON:

* ``get_parameters`` to ``/controller`` <= 1.5x the floor's parameter round trip;
* a stage experiment <= its simulation time (the stage's reported wall time) + 1.5x the floor's trace round trip;
* an IFT triple via the orchestrator <= its three simulations + 4x the floor's trace round trip;
* the warm campaign <= 1.3x offline, the cold one <= 1.5x, the same parameter sequence to 1e-9;
* lockstep samples/s >= 0.7x the floor's ping-pong round trips/s.

``.venv/bin/python benchmarks/bench_graph.py [--domain-id N] [--out out/bench_graph.json]``: writes
``out/bench_graph.json``.

"cold" is each side's first campaign in a fresh process (the graph's first after the launcher is ready; the
offline one right after loading the scenario), "warm" the second. Both graph campaigns are timed at the client,
from the request to the answer; the first must repeat the offline campaign's parameter sequence (1e-9).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import bench_floor  # type: ignore[import-not-found]
import numpy as np
from ift_ros_msgs.srv import RunExperiment, RunIftTriple, Tune
from rcl_interfaces.srv import GetParameters, SetParameters, SetParametersAtomically
from rclpy.parameter import Parameter

from ift_ros import ros_env
from ift_ros.core.scenario import load_scenario
from ift_ros.core.tune.campaign import run_campaign
from ift_ros.ros import convert
from ift_ros.ros.nodes.graph_rig import IFT_SIGNALS
from ift_ros.ros.tools.client import GraphClient, set_discovery, tune_request
from ift_ros.ros.tools.launch_options import LaunchOptions
from ift_ros.ros.tools.launcher import Launcher


def offline(scenario: str, iterations: int) -> tuple[list[float], Any]:
    """Two offline campaigns in this process (cold, warm); returns their times and the first result."""
    sc = load_scenario(scenario)
    settings = dataclasses.replace(sc.campaign, iterations=iterations)
    times, first = [], None
    for _ in range(2):
        ex = sc.rig()
        t0 = time.perf_counter()
        res = run_campaign(ex, settings)
        times.append(time.perf_counter() - t0)
        first = first or res
    return times, first


def set_stage(client: GraphClient, **values: object) -> None:
    req = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
    results = client.call(SetParameters, "stage/set_parameters", req, 10.0).results
    if not all(r.successful for r in results):
        raise RuntimeError([r.reason for r in results])


def stage_run(client: GraphClient, **fields: Any) -> Any:
    resp = client.call(RunExperiment, "stage/run_experiment", RunExperiment.Request(**fields), 300.0)
    if not resp.success:
        raise RuntimeError(resp.message)
    return resp


def latencies_ms(client: GraphClient, calls: int = 30) -> dict[str, float]:
    """Median round trip (ms, at this client) of the calls a campaign is made of, each repeated ``calls`` times
    (after two unmeasured ones), and the stage's median simulation time."""
    sims: list[float] = []

    def median_ms(make: Any, srv: Any, name: str) -> float:
        times = []
        for i in range(-2, calls):
            t0 = time.perf_counter()
            resp = client.call(srv, name, make(i), 60.0)
            if i >= 0:
                times.append(1e3 * (time.perf_counter() - t0))
                if srv is RunExperiment:
                    sims.append(1e3 * resp.wall_time_s)
        return float(statistics.median(times))

    kp = 1.3e7  # inside the safety bound on the measured FRF
    out = {
        "get_parameters": median_ms(
            lambda i: GetParameters.Request(names=["kp"]), GetParameters, "controller/get_parameters"
        ),
        "stage_experiment": median_ms(
            lambda i: RunExperiment.Request(experiment_id=800_100 + i), RunExperiment, "stage/run_experiment"
        ),
        "ift_triple": median_ms(  # as the tuner calls it: the signals the feedback update reads
            lambda i: RunIftTriple.Request(first_experiment_id=810_100 + 3 * i, signals=list(IFT_SIGNALS)),
            RunIftTriple,
            "orchestrator/run_ift_triple",
        ),
        "ift_triple_whole_traces": median_ms(
            lambda i: RunIftTriple.Request(first_experiment_id=820_100 + 3 * i),
            RunIftTriple,
            "orchestrator/run_ift_triple",
        ),
        "controller_parameter_set": median_ms(
            lambda i: SetParametersAtomically.Request(
                parameters=[Parameter("kp", value=kp + 10 * i).to_parameter_msg()]
            ),
            SetParametersAtomically,
            "controller/set_parameters_atomically",
        ),
    }
    out["stage_simulation"] = float(statistics.median(sims))
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--domain-id", type=int, default=1 + os.getpid() % 100)
    p.add_argument("--scenario", default="wafer_stage")
    p.add_argument("--iterations", type=int, default=10)
    p.add_argument("--lockstep-s", type=float, default=0.5, help="lockstep experiment length, s")
    p.add_argument("--out", type=Path, default=Path("out/bench_graph.json"))
    p.add_argument("--show-log", action="store_true", help="show the nodes' log lines")
    a = p.parse_args(argv)
    set_discovery("LOCALHOST")

    off_times, off = offline(a.scenario, a.iterations)
    print(f"offline: cold {off_times[0]:.3f} s, warm {off_times[1]:.3f} s", flush=True)

    log = sys.stdout if a.show_log else open(os.devnull, "w")  # noqa: SIM115
    # no recorder: this measures the graph itself (benchmarks/bench_recorder.py measures recording)
    opts = LaunchOptions(scenario=a.scenario, domain_id=a.domain_id, record=False)
    figures: dict[str, Any] = {"scenario": a.scenario, "iterations": a.iterations, "cpus": os.cpu_count()}
    floor_domain = 1 + (a.domain_id + 50) % 101
    server = bench_floor.start_server(ros_env.child_env({"ROS_DOMAIN_ID": str(floor_domain)}))
    try:
        with GraphClient(domain_id=floor_domain) as floor_client:
            floor = bench_floor.measure(floor_client)
    finally:
        bench_floor.stop_server(server)
    print(
        f"bare rclpy floor: get_parameters {floor['get_parameters_ms']:.2f} ms, trace round trip "
        f"{floor['trace_round_trip_ms']:.2f} ms, ping-pong {floor['ping_pong_per_s']:.0f}/s",
        flush=True,
    )
    with Launcher(opts, out=log) as launcher, GraphClient(domain_id=a.domain_id) as client:
        figures["time_to_ready_s"] = launcher.time_to_ready_s
        print(f"launcher: ready in {launcher.time_to_ready_s:.2f} s", flush=True)
        client.spin_until(lambda: False, 0.5)
        graph_times, first = [], None
        for _ in range(2):
            req = tune_request(mode="feedback", iterations=a.iterations)
            probe = client.node.create_client(Tune, "tuner/tune")
            client.spin_until(probe.service_is_ready, 30.0)  # discovery is not part of the campaign's time
            client.node.destroy_client(probe)
            t0 = time.perf_counter()
            resp = client.tune(req, timeout_s=600.0)
            graph_times.append(time.perf_counter() - t0)
            if not resp.success:
                raise SystemExit(f"graph campaign failed: {resp.message}")
            first = first or resp
        assert first is not None
        hist = convert.rho_history(first.history)
        same = bool(np.allclose(hist, off.rho_history, rtol=1e-9, atol=0.0))
        print(f"graph:   cold {graph_times[0]:.3f} s, warm {graph_times[1]:.3f} s; same sequence as offline: {same}")

        latency = latencies_ms(client)
        print("round trips (median ms): " + ", ".join(f"{k} {v:.2f}" for k, v in latency.items()), flush=True)

        rtf = {}
        set_stage(client, real_time_factor=1.0)
        rtf["embedded"] = stage_run(client, experiment_id=900_000).real_time_factor
        set_stage(client, loop_mode="lockstep", real_time_factor=0.0)
        resp = stage_run(client, experiment_id=900_001, duration_s=a.lockstep_s)
        lockstep_rate = len(resp.trace.t_s) / resp.wall_time_s
        set_stage(client, real_time_factor=1.0)
        rtf["lockstep"] = stage_run(client, experiment_id=900_002, duration_s=a.lockstep_s).real_time_factor
        set_stage(client, loop_mode="embedded", real_time_factor=0.0)
        print(f"lockstep: {lockstep_rate:.0f} samples/s; achieved real-time factor at 1: {rtf}")

    trace_ms = floor["trace_round_trip_ms"]
    sim_ms = latency["stage_simulation"]
    ratios = {
        "get_parameters_vs_floor": latency["get_parameters"] / floor["get_parameters_ms"],
        "stage_overhead_vs_floor_trace": (latency["stage_experiment"] - sim_ms) / trace_ms,
        "triple_overhead_vs_floor_trace": (latency["ift_triple"] - 3.0 * sim_ms) / trace_ms,
        "campaign_warm_vs_offline": graph_times[1] / off_times[1],
        "campaign_cold_vs_offline": graph_times[0] / off_times[0],
        "lockstep_vs_floor_ping_pong": lockstep_rate / floor["ping_pong_per_s"],
    }
    targets = {
        "get_parameters_vs_floor": ("<=", 1.5),
        "stage_overhead_vs_floor_trace": ("<=", 1.5),
        "triple_overhead_vs_floor_trace": ("<=", 4.0),
        "campaign_warm_vs_offline": ("<=", 1.3),
        "campaign_cold_vs_offline": ("<=", 1.5),
        "lockstep_vs_floor_ping_pong": (">=", 0.7),
    }
    met = {k: (v <= targets[k][1] if targets[k][0] == "<=" else v >= targets[k][1]) for k, v in ratios.items()}
    for k, v in ratios.items():
        print(f"  {k:32s} {v:6.2f}  (target {targets[k][0]} {targets[k][1]:g}: {'met' if met[k] else 'NOT met'})")
    figures.update(
        floor=floor,
        ratios=ratios,
        targets={k: f"{op} {x:g}" for k, (op, x) in targets.items()},
        targets_met=met,
        offline_cold_s=off_times[0],
        offline_warm_s=off_times[1],
        graph_cold_s=graph_times[0],
        graph_warm_s=graph_times[1],
        ratio_cold=graph_times[0] / off_times[0],
        ratio_warm=graph_times[1] / off_times[1],
        graph_equals_offline_1e9=same,
        lockstep_samples_per_s=lockstep_rate,
        round_trip_median_ms=latency,
        achieved_real_time_factor_at_1=rtf,
    )
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(figures, indent=1) + "\n")
    print(f"written {a.out}")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())

#!/usr/bin/env python3
"""Benchmark: a 10-iteration constrained feedback campaign through the ROS 2 graph (embedded mode) against the
same campaign offline in one process; plus the launcher's time to ready, lockstep's samples/s and the achieved
real-time factor at ``real_time_factor = 1``. Goal: graph time at most 2x offline.

``.venv/bin/python scripts/bench_graph.py [--domain-id N] [--out out/bench_graph.json]``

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

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np
from ift_ros_msgs.srv import RunExperiment, RunIftTriple, Tune
from rcl_interfaces.srv import GetParameters, SetParameters, SetParametersAtomically
from rclpy.parameter import Parameter

from ift_ros.core.campaign import run_campaign
from ift_ros.core.scenario import load_scenario
from ift_ros.ros import convert
from ift_ros.ros.tools.client import GraphClient, set_discovery, tune_request
from ift_ros.ros.tools.launcher import Launcher, LaunchOptions


def offline(scenario: str, iterations: int) -> tuple[list[float], Any]:
    """Two offline campaigns in this process (cold, warm); returns their times and the first result."""
    sc = load_scenario(scenario)
    settings = dataclasses.replace(sc.campaign, iterations=iterations)
    times, first = [], None
    for _ in range(2):
        ex = sc.executor()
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


def latencies_ms(client: GraphClient, calls: int = 15) -> dict[str, float]:
    """Median round trip (ms, at this client) of the calls a campaign is made of, each repeated ``calls`` times."""

    def median_ms(make: Any, srv: Any, name: str) -> float:
        times = []
        for i in range(calls):
            t0 = time.perf_counter()
            client.call(srv, name, make(i), 60.0)
            times.append(1e3 * (time.perf_counter() - t0))
        return float(statistics.median(times))

    kp = 1.3e7  # inside the safety bound on the measured FRF
    return {
        "get_parameters (no work)": median_ms(
            lambda i: GetParameters.Request(names=["real_time_factor"]), GetParameters, "stage/get_parameters"
        ),
        "stage experiment": median_ms(
            lambda i: RunExperiment.Request(experiment_id=800_000 + i), RunExperiment, "stage/run_experiment"
        ),
        "IFT triple via the orchestrator": median_ms(
            lambda i: RunIftTriple.Request(first_experiment_id=810_000 + 3 * i),
            RunIftTriple,
            "orchestrator/run_ift_triple",
        ),
        "controller parameter set": median_ms(
            lambda i: SetParametersAtomically.Request(parameters=[Parameter("kp", value=kp + i).to_parameter_msg()]),
            SetParametersAtomically,
            "controller/set_parameters_atomically",
        ),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--domain-id", type=int, default=1 + os.getpid() % 100)
    p.add_argument("--scenario", default="wafer_stage")
    p.add_argument("--iterations", type=int, default=10)
    p.add_argument("--lockstep-s", type=float, default=0.2, help="lockstep experiment length, s")
    p.add_argument("--out", type=Path, default=Path("out/bench_graph.json"))
    p.add_argument("--show-log", action="store_true", help="show the nodes' log lines")
    a = p.parse_args(argv)
    set_discovery("LOCALHOST")

    off_times, off = offline(a.scenario, a.iterations)
    print(f"offline: cold {off_times[0]:.3f} s, warm {off_times[1]:.3f} s", flush=True)

    log = sys.stdout if a.show_log else open(os.devnull, "w")  # noqa: SIM115
    # no recorder: this measures the graph itself (scripts/bench_recorder.py measures recording)
    opts = LaunchOptions(scenario=a.scenario, domain_id=a.domain_id, record=False)
    figures: dict[str, Any] = {"scenario": a.scenario, "iterations": a.iterations, "cpus": os.cpu_count()}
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
        print("round trips (median ms): " + ", ".join(f"{k} {v:.1f}" for k, v in latency.items()), flush=True)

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

    figures.update(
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
        goal="graph time <= 2x offline",
        goal_met_cold=graph_times[0] <= 2.0 * off_times[0],
        goal_met_warm=graph_times[1] <= 2.0 * off_times[1],
    )
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(figures, indent=1) + "\n")
    print(
        f"ratio graph/offline: cold {figures['ratio_cold']:.2f}x, warm {figures['ratio_warm']:.2f}x "
        f"(goal <= 2x); written {a.out}"
    )
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())

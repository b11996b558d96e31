"""Two graphs on one domain, each under its namespace (``launch.py --namespace``), tuned at the same time.

Each campaign must be the one its graph gives alone (the offline campaign of its scenario, same seed), and each
graph's recorder must write a complete bag of its own graph's topics only. The graphs run different scenarios, so
a campaign that reached the other graph's stage or controller would not match its offline twin.
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from ift_ros_msgs.msg import TuningProgress
from rcl_interfaces.srv import GetParameters

from ift_ros.bag.reader import scan_bag
from ift_ros.core.scenario import load_scenario
from ift_ros.core.study.crosscheck import RESIMULATED_REL_TOLERANCE as RESIMULATED
from ift_ros.core.study.crosscheck import compare
from ift_ros.core.tune.campaign import run_campaign
from ift_ros.ros.names import GRAPH_NODES
from ift_ros.ros.runtime import STREAM
from ift_ros.ros.tools.bag_campaign import retune
from ift_ros.ros.tools.client import GraphClient
from ift_ros.testing.graphs import graph_env, launched, start_cli_tune

pytestmark = pytest.mark.ros

CAMPAIGNS = {
    "x": ("wafer_stage", "feedback", 6),
    "y": ("mass_damper", "feedforward", 5),
}
"""Namespace -> (scenario, mode, iterations)."""
PACE = ("--real-time-factor", "4")
"""The stages run at 4x real time, so each campaign lasts seconds (unpaced: under one second) and the two overlap
whatever the clients' start-up skew; pacing changes no trace."""


def _result(proc: subprocess.Popen[str], out: Path) -> dict[str, Any]:
    proc.wait(300.0)
    text = proc.stdout.read() if proc.stdout else ""
    assert proc.returncode == 0, text
    result: dict[str, Any] = json.loads(out.read_text())
    return result


def _history(res: dict[str, Any]) -> np.ndarray:
    return np.vstack([res["history"][0]["parameters"], *[r["parameters_next"] for r in res["history"]]])


def test_two_namespaced_graphs_tuned_at_once_each_as_alone(domain_id: int, tmp_path: Path) -> None:
    (sx, mx, nx), (sy, my, ny) = CAMPAIGNS["x"], CAMPAIGNS["y"]
    replay_args = ["--rate", "0", "--namespace", "z", "--topics", "/x/tuner/progress", "--wait-subscribers", "10"]
    with (
        launched(domain_id, "--namespace", "x", "--scenario", sx, *PACE) as gx,
        launched(domain_id, "--namespace", "/y", "--scenario", sy, *PACE) as gy,
    ):
        assert "namespace /x" in gx.text and "namespace /y" in gy.text
        with GraphClient(domain_id=domain_id) as probe:  # both graphs on the domain, every node under its namespace

            def names() -> set[str]:
                return {f"{ns.rstrip('/')}/{n}" for n, ns in probe.node.get_node_names_and_namespaces()}

            want = {f"/{ns}/{n}" for ns in CAMPAIGNS for n in GRAPH_NODES}
            assert probe.spin_until(lambda: want <= names(), 20.0), names()
            assert not {f"/{n}" for n in GRAPH_NODES} & names()  # nothing at the root
            services = {s for s, _ in probe.node.get_service_names_and_types()}
            assert {"/x/tuner/tune", "/y/tuner/tune", "/x/recorder/start", "/y/recorder/stop"} <= services
            assert not {"/tuner/tune", "/recorder/start"} & services
        px, out_x = start_cli_tune(
            domain_id, "--namespace", "x", "--mode", mx, "--iterations", str(nx), "--no-progress", tmp=tmp_path
        )
        py, out_y = start_cli_tune(
            domain_id, "--namespace", "y", "--mode", my, "--iterations", str(ny), "--no-progress", tmp=tmp_path
        )
        res = {"x": _result(px, out_x), "y": _result(py, out_y)}
        # `ros2 param get /x/controller kp` shows x's result; y's controller has its own
        with GraphClient(domain_id=domain_id, namespace="x") as client:
            kp = client.call(GetParameters, "controller/get_parameters", GetParameters.Request(names=["kp"]), 10.0)
            assert kp.values[0].double_value == res["x"]["final_parameters"][0]
        with GraphClient(domain_id=domain_id, namespace="y") as client:
            ff = client.call(GetParameters, "controller/get_parameters", GetParameters.Request(names=["ff_acc"]), 10.0)
            assert ff.values[0].double_value == res["y"]["final_parameters"][0]
    spans = {}
    for ns, (scenario, mode, iterations) in CAMPAIGNS.items():
        r = res[ns]
        assert r["success"] and len(r["history"]) == iterations, r["message"]
        sc = load_scenario(scenario)
        alone = run_campaign(sc.rig(), dataclasses.replace(sc.campaign, mode=mode, iterations=iterations))
        assert compare(_history(r), alone.rho_history, rel_tolerance=RESIMULATED).ok
        # each bag: complete, only its own graph's topics, and the campaign re-computes from it exactly
        assert "incomplete" not in r["message"] and "not closed" not in r["message"], r["message"]
        scan = scan_bag(Path(r["bag_path"]))
        assert scan.complete, scan.problem
        assert scan.topics and all(t.startswith(f"/{ns}/") for t in scan.topics), sorted(scan.topics)
        for topic in ("stage/trace", "stage/telemetry", "controller/params", "tuner/progress", "parameter_events"):
            assert scan.count(f"/{ns}/{topic}") > 0, (topic, sorted(scan.topics))
        counts = {t: scan.count(t) for t in scan.topics}
        assert scan.count(f"/{ns}/tuner/progress") == iterations + 1, (counts, r["message"])  # each iteration, the end
        rt = retune(Path(r["bag_path"]))
        assert rt.reproduces, rt.summary()
        # the stage streams telemetry during every experiment, the FRF's first (a trace comes at an experiment's end)
        times = [m.log_time_ns for m in scan.messages if m.topic == f"/{ns}/stage/telemetry"]
        spans[ns] = (min(times), max(times))
    # `ift-ros replay --namespace z` re-publishes x's campaign under /z
    with GraphClient(domain_id=domain_id, namespace="z") as client:
        got: list[Any] = []
        client.node.create_subscription(TuningProgress, "tuner/progress", got.append, STREAM)
        replay = subprocess.Popen(
            [sys.executable, "-m", "ift_ros.cli", "replay", res["x"]["bag_path"], *replay_args],
            env=graph_env(domain_id),
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        try:
            assert client.spin_until(lambda: len(got) == nx + 1, 60.0), len(got)
        finally:
            replay.wait(60.0)
        assert replay.returncode == 0, replay.stdout.read() if replay.stdout else ""
        assert [m.campaign_id for m in got] == [res["x"]["campaign_id"]] * (nx + 1)
    # the two campaigns ran at the same time: their stages' experiments overlap in time
    (ax, bx), (ay, by) = spans["x"], spans["y"]
    assert ax < by and ay < bx, f"campaigns did not overlap: x {spans['x']}, y {spans['y']}"
    print(f"x {(bx - ax) / 1e9:.2f} s, y {(by - ay) / 1e9:.2f} s, overlap {(min(bx, by) - max(ax, ay)) / 1e9:.2f} s")

"""Benchmark of the /recorder: its sustained rate while telemetry streams, and whether it drops anything.

Two runs, on a launched graph (with the recorder):

1. **Real time**: the stage at ``real_time_factor`` 1 runs a 10 s experiment, streaming its 10 kHz loop as
   telemetry (1000 samples per message) while the recorder records; then the bag is checked message by message:
   every telemetry batch present, in order, no gap in ``first_index``.
2. **Flood**: this process publishes ``TelemetryBatch`` messages (1000 samples, 32 kB of CDR each) as fast as it
   can for a few seconds, numbered; the bag must hold every one of them.

Prints messages/s, MB/s and drops for both, and writes ``out/bench_recorder.json``.
``.venv/bin/python benchmarks/bench_recorder.py [--seconds 10] [--flood-seconds 5]``.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from ift_ros_msgs.msg import TelemetryBatch
from ift_ros_msgs.srv import RunExperiment, StartBag, StopBag
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.serialization import deserialize_message

from ift_ros.bag.reader import scan_bag
from ift_ros.ros.runtime import TELEMETRY
from ift_ros.ros.tools.client import GraphClient, set_discovery
from ift_ros.ros.tools.launch_options import LaunchOptions
from ift_ros.ros.tools.launcher import Launcher

OUT = Path(__file__).resolve().parent.parent / "out"


def _batches(bag: Path) -> tuple[list[tuple[int, int]], int, float]:
    scan = scan_bag(bag)
    keys = []
    for m in scan.on("/stage/telemetry"):
        b = deserialize_message(m.data, TelemetryBatch)
        keys.append((int(b.experiment_id), int(b.first_index)))
    size = sum(len(m.data) for m in scan.on("/stage/telemetry"))
    return keys, size, (scan.messages[-1].log_time_ns - scan.messages[0].log_time_ns) / 1e9 if scan.messages else 0.0


def real_time(c: GraphClient, seconds: float) -> dict[str, Any]:
    value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=1.0)
    c.call(
        SetParameters,
        "stage/set_parameters",
        SetParameters.Request(parameters=[Parameter(name="real_time_factor", value=value)]),
        10.0,
    )
    start = c.call(StartBag, "recorder/start", StartBag.Request(name=f"bench_rt_{os.getpid()}"), 10.0)
    assert start.success, start.message
    t0 = time.perf_counter()
    resp = c.call(
        RunExperiment,
        "stage/run_experiment",
        RunExperiment.Request(experiment_id=777_001, kind="nominal", duration_s=seconds, reference=False),
        seconds * 3 + 30.0,
    )
    wall = time.perf_counter() - t0
    stop = c.call(StopBag, "recorder/stop", StopBag.Request(), 60.0)
    assert resp.success and stop.success, (resp.message, stop.message)
    keys, size, _ = _batches(Path(stop.bag_path))
    n_samples = len(resp.trace.t_s)
    expected = [(777_001, k) for k in range(0, n_samples, 1000)]
    got = [k for k in keys if k[0] == 777_001]
    return {
        "experiment_s": seconds,
        "achieved_real_time_factor": float(resp.real_time_factor),
        "telemetry_messages": len(got),
        "telemetry_expected": len(expected),
        "dropped": len(set(expected) - set(got)) + int(stop.dropped),
        "in_order": got == expected,
        "messages_per_s": len(got) / wall,
        "mb_per_s": size / wall / 1e6,
        "samples_per_s_equivalent": n_samples / wall,
        "bag": stop.bag_path,
    }


def flood(c: GraphClient, seconds: float) -> dict[str, Any]:
    pub = c.node.create_publisher(TelemetryBatch, "/bench/telemetry", TELEMETRY)
    start = c.call(StartBag, "recorder/start", StartBag.Request(name=f"bench_flood_{os.getpid()}"), 10.0)
    assert start.success, start.message
    # the recorder discovers the new topic on its next pass; wait until it subscribed
    c.spin_until(lambda: pub.get_subscription_count() > 0, 10.0)
    rng = np.random.default_rng(0)
    arr = rng.standard_normal(1000)
    sent = 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        pub.publish(
            TelemetryBatch(experiment_id=1, first_index=sent, ts_s=1e-4, r_m=arr, y_m=arr, e_m=arr, force_n=arr)
        )
        sent += 1
        if sent % 50 == 0:
            c.executor.spin_once(timeout_sec=0.0)
    wall = time.perf_counter() - t0
    stop = c.call(StopBag, "recorder/stop", StopBag.Request(), 120.0)
    assert stop.success, stop.message
    scan = scan_bag(Path(stop.bag_path))
    got = [deserialize_message(m.data, TelemetryBatch).first_index for m in scan.on("/bench/telemetry")]
    size = sum(len(m.data) for m in scan.on("/bench/telemetry"))
    c.node.destroy_publisher(pub)
    return {
        "seconds": wall,
        "published": sent,
        "recorded": len(got),
        "dropped": sent - len(got),
        "in_order": got == list(range(sent))[: len(got)],
        "messages_per_s": sent / wall,
        "mb_per_s": size / wall / 1e6,
        "samples_per_s_equivalent": 1000 * sent / wall,
        "recorder_queue_drops": int(stop.dropped),
    }


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=10.0, help="real-time experiment length, s")
    p.add_argument("--flood-seconds", type=float, default=5.0, help="flood duration, s")
    p.add_argument("--domain-id", type=int, default=1 + os.getpid() % 100)
    a = p.parse_args()
    set_discovery("LOCALHOST")
    bags = tempfile.mkdtemp(prefix="ift_bench_bags_")
    with (
        open(os.devnull, "w") as log,
        Launcher(LaunchOptions(scenario="wafer_stage", domain_id=a.domain_id, bags_dir=bags), out=log),
        GraphClient(domain_id=a.domain_id) as c,
    ):
        rt = real_time(c, a.seconds)
        fl = flood(c, a.flood_seconds)
    res = {"real_time": rt, "flood": fl, "bags_dir": bags}
    print(f"real time (10 kHz loop streamed at rtf {rt['achieved_real_time_factor']:.3f}, {a.seconds:g} s):")
    print(
        f"  {rt['telemetry_messages']}/{rt['telemetry_expected']} telemetry messages recorded, dropped "
        f"{rt['dropped']}, in order {rt['in_order']}; {rt['messages_per_s']:.1f} msg/s, {rt['mb_per_s']:.3f} MB/s, "
        f"{rt['samples_per_s_equivalent']:.0f} samples/s"
    )
    print(f"flood ({fl['seconds']:.1f} s, 32 kB messages as fast as this process publishes):")
    print(
        f"  published {fl['published']}, recorded {fl['recorded']}, dropped {fl['dropped']}, in order "
        f"{fl['in_order']}; {fl['messages_per_s']:.0f} msg/s, {fl['mb_per_s']:.1f} MB/s, "
        f"{fl['samples_per_s_equivalent'] / 1e3:.0f} k samples/s equivalent"
    )
    OUT.mkdir(exist_ok=True)
    (OUT / "bench_recorder.json").write_text(json.dumps(res, indent=2))
    return 0 if rt["dropped"] == 0 and fl["dropped"] == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())

#!/usr/bin/env python3
"""The bare-rclpy floor the graph's figures are held against, measured between two processes.

``--serve`` runs the server process: one node ``/floor`` with one parameter, a ``RunExperiment`` service that
answers with a trace as large as the stage's (10 signals of ``--samples`` samples, filled from ``array.array``),
and an echo that answers each ``LoopSample`` with a ``ControlSample`` (lockstep's message types and QoS). It is
plain rclpy: a ``SingleThreadedExecutor`` spun in the main thread, synchronous callbacks.

:func:`measure` is the client side, run in the benchmark's process with a
:class:`~ift_ros.ros.tools.client.GraphClient` (a client node spinning its own executor until the answer is
there, as rclpy's examples do): median ``get_parameters`` and trace round trips, and the ping-pong rate.
"""

from __future__ import annotations

import argparse
import array
import contextlib
import os
import signal
import statistics
import subprocess
import sys
import time
from typing import Any

from ift_ros.ros.tools.client import GraphClient

SAMPLES = 5251
"""A tuning experiment of the wafer_stage scenario: 0.525 s at 10 kHz."""


def serve(samples: int) -> None:
    """The server process (until SIGINT/SIGTERM)."""
    import numpy as np
    import rclpy
    from ift_ros_msgs.msg import ControlSample, LoopSample
    from ift_ros_msgs.srv import RunExperiment
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    from ift_ros.core.emulate.trace import TRACE_SIGNALS
    from ift_ros.ros.runtime import LOCKSTEP

    rclpy.init()
    node = rclpy.create_node("floor")
    node.declare_parameter("x", 1.0)
    values = array.array("d")
    values.frombytes(np.random.default_rng(0).standard_normal(samples).tobytes())

    def trace(_req: Any, resp: Any) -> Any:
        for name in TRACE_SIGNALS:
            setattr(resp.trace, name, array.array("d", values))
        resp.success = True
        return resp

    node.create_service(RunExperiment, "~/trace", trace)
    pub = node.create_publisher(ControlSample, "~/control", LOCKSTEP)

    def echo(m: Any) -> None:
        pub.publish(ControlSample(experiment_id=m.experiment_id, index=m.index, u_fb_n=m.e_m))

    node.create_subscription(LoopSample, "~/loop_sample", echo, LOCKSTEP)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    print("floor ready", flush=True)
    with contextlib.suppress(KeyboardInterrupt, ExternalShutdownException):
        executor.spin()


def start_server(env: dict[str, str], samples: int = SAMPLES) -> subprocess.Popen[str]:
    """Start :func:`serve` in a process of its own; returns once it is ready."""
    proc = subprocess.Popen(
        [sys.executable, __file__, "--serve", "--samples", str(samples)],
        env=env,
        stdout=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None
    line = proc.stdout.readline()
    if "floor ready" not in line:
        proc.kill()
        raise RuntimeError(f"floor server did not start: {line!r}")
    return proc


def stop_server(proc: subprocess.Popen[str]) -> None:
    """Stop the server process (SIGINT, then SIGKILL)."""
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(10)


def median_ms(fn: Any, calls: int) -> float:
    """Median wall time of ``fn()`` over ``calls`` calls, ms."""
    times = []
    for _ in range(calls):
        t0 = time.perf_counter()
        fn()
        times.append(1e3 * (time.perf_counter() - t0))
    return float(statistics.median(times))


def measure(client: GraphClient, *, calls: int = 50, pings: int = 2000) -> dict[str, float]:
    """The floor's figures, from ``client`` (on the server's domain): ms and round trips/s."""
    from ift_ros_msgs.msg import ControlSample, LoopSample
    from ift_ros_msgs.srv import RunExperiment
    from rcl_interfaces.srv import GetParameters

    from ift_ros.ros.runtime import LOCKSTEP

    gp = GetParameters.Request(names=["x"])
    for _ in range(5):  # discovery and first-call costs are not part of the figure
        client.call(GetParameters, "floor/get_parameters", gp, 10.0)
        client.call(RunExperiment, "floor/trace", RunExperiment.Request(), 10.0)
    out = {
        "get_parameters_ms": median_ms(lambda: client.call(GetParameters, "floor/get_parameters", gp, 10.0), calls),
        "trace_round_trip_ms": median_ms(
            lambda: client.call(RunExperiment, "floor/trace", RunExperiment.Request(), 10.0), calls
        ),
    }
    got: list[int] = []
    sub = client.node.create_subscription(ControlSample, "floor/control", lambda m: got.append(m.index), LOCKSTEP)  # type: ignore[attr-defined]
    pub = client.node.create_publisher(LoopSample, "floor/loop_sample", LOCKSTEP)
    client.spin_until(lambda: pub.get_subscription_count() > 0 and sub.get_publisher_count() > 0, 10.0)
    t0 = time.perf_counter()
    for k in range(pings):
        pub.publish(LoopSample(experiment_id=1, index=k, e_m=float(k), r_m=0.0))
        if not client.spin_until(lambda k=k: bool(got) and got[-1] == k, 5.0):  # type: ignore[misc]
            raise RuntimeError(f"floor ping {k} not answered")
    out["ping_pong_per_s"] = pings / (time.perf_counter() - t0)
    client.node.destroy_subscription(sub)
    client.node.destroy_publisher(pub)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--serve", action="store_true", help="run the server process")
    p.add_argument("--samples", type=int, default=SAMPLES)
    p.add_argument("--domain-id", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "0") or 0))
    a = p.parse_args(argv)
    if a.serve:
        serve(a.samples)
        return 0
    from ift_ros import ros_env
    from ift_ros.ros.tools.client import set_discovery

    set_discovery("LOCALHOST")
    server = start_server(ros_env.child_env({"ROS_DOMAIN_ID": str(a.domain_id)}), a.samples)
    try:
        with GraphClient(domain_id=a.domain_id) as client:
            print(measure(client))
    finally:
        stop_server(server)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

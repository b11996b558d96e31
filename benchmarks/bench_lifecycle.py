#!/usr/bin/env python3
"""The managed stage with the project's executor and runtime: what its lifecycle services and its experiments cost.

Starts ``python -m ift_ros.ros.nodes.stage`` and ``python -m ift_ros.ros.nodes.controller`` as processes (each spun by
:func:`~ift_ros.ros.runtime.run_nodes`' single-threaded executor, as the launcher starts them) and, from a
:class:`~ift_ros.ros.tools.client.GraphClient`, measures the round trip of ``GetState`` (what ``ros2 lifecycle get``
sends), of a 10 ms ``RunExperiment``, of a deactivate-activate cycle, and how long after a deactivate a paced 3 s
experiment in flight is answered. ``--stage-python PY`` runs the stage with another interpreter (another checkout's
``.venv/bin/python``, run from that checkout, e.g. one whose stage is a plain node) for the ``RunExperiment``
comparison.

    .venv/bin/python benchmarks/bench_lifecycle.py [--domain-id 77] [--n 200] [--stage-python PY]
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]


def stats_ms(xs: list[float]) -> str:
    xs = sorted(1e3 * x for x in xs)
    p95 = xs[min(len(xs) - 1, int(0.95 * len(xs)))]
    return f"median {statistics.median(xs):.2f} ms, p95 {p95:.2f} ms, max {xs[-1]:.2f} ms (n={len(xs)})"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--domain-id", type=int, default=77)
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--stage-python", default=sys.executable)
    a = ap.parse_args()

    from ift_ros import ros_env
    from ift_ros.ros.tools.client import set_discovery

    set_discovery("LOCALHOST")
    from ift_ros_msgs.srv import RunExperiment
    from lifecycle_msgs.srv import ChangeState, GetAvailableTransitions, GetState
    from rcl_interfaces.srv import SetParameters

    from ift_ros.ros.tools.client import GraphClient

    env = ros_env.child_env(
        {"ROS_DOMAIN_ID": str(a.domain_id), "PYTHONUNBUFFERED": "1", "PYTHONDONTWRITEBYTECODE": "1"}
    )
    set_discovery("LOCALHOST", env=env)
    args = ["--ros-args", "-p", "autostart:=true", "-p", "telemetry_batch:=1000"]
    procs = [
        subprocess.Popen(  # from its checkout (python -m puts the working directory first on the path)
            [a.stage_python, "-m", "ift_ros.ros.nodes.stage", *args],
            env=env,
            cwd=Path(a.stage_python).parent.parent.parent,
            stdout=subprocess.DEVNULL,
        ),
        subprocess.Popen(
            [sys.executable, "-m", "ift_ros.ros.nodes.controller", *args], env=env, stdout=subprocess.DEVNULL
        ),
    ]
    try:
        with GraphClient(domain_id=a.domain_id) as c:

            def timed(srv: Any, name: str, req: Any) -> tuple[float, Any]:
                t0 = time.perf_counter()
                resp = c.call(srv, name, req, 60.0, discovery_timeout_s=60.0)
                return time.perf_counter() - t0, resp

            def run(**kw: Any) -> tuple[float, Any]:
                return timed(RunExperiment, "stage/run_experiment", RunExperiment.Request(**kw))

            while not run(experiment_id=1, duration_s=0.01)[1].success:  # its controller loaded
                time.sleep(0.1)
            runs = [run(experiment_id=10 + i, duration_s=0.01)[0] for i in range(a.n)]
            print(f"RunExperiment 10 ms at standstill ({a.stage_python}): {stats_ms(runs)}")
            if a.stage_python != sys.executable:
                return 0
            gets = [timed(GetState, "stage/get_state", GetState.Request())[0] for _ in range(a.n)]
            print(f"GetState (ros2 lifecycle get): {stats_ms(gets)}")
            trans = c.call(
                GetAvailableTransitions, "stage/get_transition_graph", GetAvailableTransitions.Request(), 10.0
            ).available_transitions
            by_label = {t.transition.label: t.transition for t in trans}
            cycles = []
            for _ in range(max(a.n // 10, 5)):
                t0 = time.perf_counter()
                for label in ("deactivate", "activate"):
                    assert c.call(
                        ChangeState, "stage/change_state", ChangeState.Request(transition=by_label[label]), 10.0
                    ).success
                cycles.append(time.perf_counter() - t0)
            print(f"deactivate + activate (ros2 lifecycle set): {stats_ms(cycles)}")
            c.call(SetParameters, "stage/set_parameters", _rtf_request(1.0), 10.0)
            stops = []
            for i in range(5):
                client = c.node.create_client(RunExperiment, "stage/run_experiment")
                fut = client.call_async(RunExperiment.Request(experiment_id=100 + i, duration_s=3.0, reference=False))
                c.spin_until(lambda: False, 0.5)
                t0 = time.perf_counter()
                assert c.call(
                    ChangeState, "stage/change_state", ChangeState.Request(transition=by_label["deactivate"]), 10.0
                ).success
                assert c.spin_until(fut.done, 10.0)
                stops.append(time.perf_counter() - t0)
                assert not fut.result().success and "deactivated" in fut.result().message
                c.call(ChangeState, "stage/change_state", ChangeState.Request(transition=by_label["activate"]), 10.0)
                c.node.destroy_client(client)
            print(f"a paced 3 s experiment answered after its deactivate: {stats_ms(stops)}")
    finally:
        for p in procs:
            p.send_signal(signal.SIGINT)  # as the launcher stops its nodes
        for p in procs:
            p.wait(10.0)
    return 0


def _rtf_request(value: float) -> Any:
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    v = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
    return SetParameters.Request(parameters=[Parameter(name="real_time_factor", value=v)])


if __name__ == "__main__":
    os.chdir(REPO)
    raise SystemExit(main())

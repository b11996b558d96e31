"""Deaf nodes, through the launched graph: each node made deaf (the test switch of
:mod:`ift_ros.ros.runtime.deaf`: its executor takes no more requests, its heartbeats go on), idle and mid-campaign,
is found by the launcher's supervisor within its bound, logged with its state and its threads' stacks, and
restarted; the campaign ends as designed, and a node busy with a long paced experiment is never taken for deaf.
Measured times are printed (``-s``) and, with ``IFT_ROS_FAULTS_OUT``, written for docs/faults.md.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

pytestmark = pytest.mark.ros

from ift_ros_msgs.msg import TuningProgress  # noqa: E402
from ift_ros_msgs.srv import IdentifyFrf  # noqa: E402

from ift_ros.bag.reader import scan_bag  # noqa: E402
from ift_ros.ros.nodes.stage_client import ASKING_AGAIN  # noqa: E402
from ift_ros.ros.runtime import STREAM  # noqa: E402
from ift_ros.ros.runtime.deaf import DEAF_ENV, DEAF_LINE, DEAF_SIGNAL  # noqa: E402
from ift_ros.ros.tools.client import GraphClient  # noqa: E402
from ift_ros.ros.tools.supervisor import EVENTS_TOPIC  # noqa: E402
from ift_ros.testing.domains import fresh_domain_id  # noqa: E402
from ift_ros.testing.graphs import LaunchedGraph, cli_tune, launched, start_cli_tune  # noqa: E402
from tests.ros.node_parameters import READY_LINE, get_parameters, set_parameters  # noqa: E402

DEAF_AFTER_S = 3.0
"""The graph's ``--deaf-after`` here (the default is longer): the bound a deaf node is found within, plus a probe
period and the launcher's loop."""
PROBE_PERIOD_S = 0.5
FOUND_WITHIN_S = DEAF_AFTER_S + 2 * PROBE_PERIOD_S + 3.0
"""From the switch to the launcher's ``is deaf`` line, s (the slack: a loaded machine's scheduling)."""
TIMEOUT_S = 30.0
"""The tuner's and orchestrator's ``timeout_s``: above the bound, so that only the supervisor ends a wait."""
RESTART_WAIT_S = 30.0
"""The nodes' ``peer_restart_wait_s``: how long a call waits for a restarted peer (a controller came back 9-13 s
after the switch here, with the machine's two cores shared by several test runs)."""
READY = {**READY_LINE, "controller": "controller version"}
NODES = ("stage", "orchestrator", "tuner", "recorder", "controller")


@pytest.fixture(scope="module")
def graph() -> Iterator[LaunchedGraph]:
    args = [x for n in NODES for x in ("--restart", n)]
    args += ["--max-restarts", "20", "--deaf-after", str(DEAF_AFTER_S), "--probe-period", str(PROBE_PERIOD_S)]
    args += ["-p", f"timeout_s:={TIMEOUT_S}", "-p", f"peer_restart_wait_s:={RESTART_WAIT_S}"]
    with launched(fresh_domain_id(), *args, env={DEAF_ENV: "1"}) as g:
        yield g
    print("\n" + "\n".join(line for line in g.lines if "supervisor:" in line))  # the probes' figures


@pytest.fixture
def client(graph: LaunchedGraph) -> Iterator[GraphClient]:
    with GraphClient(domain_id=graph.domain_id) as c:
        yield c


def _make_deaf(graph: LaunchedGraph, victim: str) -> dict[str, Any]:
    """Make ``victim`` deaf, wait for the supervisor to find it and for the restarted node to be up; returns the
    times (from the switch) and the lines."""
    before = graph.node_pids
    mark = len(graph.lines)
    t0 = time.monotonic()
    os.kill(before[victim], DEAF_SIGNAL)
    assert graph.wait_for_line(f"[{victim}]", 10.0, after=mark) and graph.wait_for_line(DEAF_LINE, 10.0, after=mark)
    found = graph.wait_for_line(f"/{victim} is deaf:", FOUND_WITHIN_S + 10.0, after=mark)
    assert found, graph.text[-3000:]
    t_found = graph.times[graph.lines.index(found)] - t0
    restarted = graph.wait_for_line(f"[launch] {victim} died (exit -9); restarted (pid", 15.0, after=mark)
    assert restarted, graph.text[-3000:]
    up = graph.wait_for_line(READY[victim], 60.0, after=graph.lines.index(restarted))
    assert up, graph.text[-3000:]
    t_up = graph.times[graph.lines.index(up)] - t0
    dump = graph.lines[graph.lines.index(found) : graph.lines.index(restarted)]
    after = graph.node_pids
    assert {n: p for n, p in after.items() if n != victim} == {n: p for n, p in before.items() if n != victim}
    assert after[victim] != before[victim]
    return {"found": found, "found_s": t_found, "up_s": t_up, "dump": dump, "mark": mark}


def _report(what: str, run: dict[str, Any], outcome: str) -> None:
    """Print what happened; with ``IFT_ROS_FAULTS_OUT=<file>`` also append it there (docgen/faults_table.py)."""
    out = os.environ.get("IFT_ROS_FAULTS_OUT")
    if out:
        record = {"kind": "deaf", "victim": what, "found_s": run["found_s"], "restarted_s": run["up_s"]}
        with open(out, "a") as f:
            f.write(json.dumps({**record, "message": outcome.strip()}) + "\n")
    print(f"\n{what}: found deaf {run['found_s']:.2f} s after the switch, up {run['up_s']:.2f} s after it: {outcome}")


def _assert_found_as_designed(run: dict[str, Any], victim: str, state: str) -> None:
    """Found within its bound, logged with its state, its threads' stacks in the log, restarted."""
    assert run["found_s"] < FOUND_WITHIN_S, run["found"]
    assert run["found_s"] > DEAF_AFTER_S - PROBE_PERIOD_S, run["found"]  # not before its bound
    assert f"state {state}" in run["found"] and "restarting it" in run["found"], run["found"]
    stacks = [line for line in run["dump"] if line.startswith(f"[{victim}]") and "most recent call first" in line]
    assert stacks, "\n".join(run["dump"])  # faulthandler's "Thread 0x... (most recent call first):"
    assert any("deaf.py" in line for line in run["dump"]), "\n".join(run["dump"])  # the blocked executor thread


def _next_campaign_succeeds(graph: LaunchedGraph, client: GraphClient, tmp: Path) -> dict[str, Any]:
    set_parameters(client, "stage", real_time_factor=0.0)
    code, res, out = cli_tune(graph.domain_id, "--mode", "feedforward", "--iterations", "2", tmp=tmp, timeout_s=120.0)
    assert code == 0, out
    assert res["success"] and len(res["history"]) == 2, res.get("message")
    return res


def _events(bag: Path) -> list[str]:
    """The supervisor's events the bag recorded."""
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import String

    return [deserialize_message(m.data, String).data for m in scan_bag(bag).on(f"/{EVENTS_TOPIC}")]


@pytest.mark.parametrize("victim", NODES)
def test_a_deaf_idle_node_is_restarted(graph: LaunchedGraph, client: GraphClient, tmp_path: Path, victim: str) -> None:
    version = get_parameters(client, "controller", "kp") if victim == "controller" else None
    run = _make_deaf(graph, victim)
    _report(f"{victim} deaf, idle", run, run["found"])
    _assert_found_as_designed(run, victim, "idle")
    assert get_parameters(client, victim, "use_sim_time") == [False]  # the restarted node answers
    if victim == "controller":
        assert get_parameters(client, "controller", "kp") == version
    _next_campaign_succeeds(graph, client, tmp_path)


@pytest.mark.parametrize("victim", NODES)
def test_a_node_deaf_mid_campaign_is_restarted(
    graph: LaunchedGraph, client: GraphClient, tmp_path: Path, victim: str
) -> None:
    """A 20-iteration paced feedforward campaign; ``victim`` made deaf after its first iteration. A stage made deaf
    mid-experiment stops the campaign; one made deaf between experiments is asked for its contract again, and the
    restarted stage carries the campaign on (the orchestrator's log says which)."""
    set_parameters(client, "stage", real_time_factor=1.0)
    progress: list[Any] = []
    sub = client.node.create_subscription(TuningProgress, "tuner/progress", progress.append, STREAM)
    assert client.spin_until(lambda: sub.get_publisher_count() > 0, 10.0)
    proc, out = start_cli_tune(
        graph.domain_id, "--mode", "feedforward", "--iterations", "20", "--no-progress", tmp=tmp_path
    )
    try:
        assert client.spin_until(lambda: any(p.state == "running" for p in progress), 60.0), "campaign never ran"
        run = _make_deaf(graph, victim)
        proc.wait(TIMEOUT_S * 4)
        if victim != "tuner":
            client.spin_until(lambda: any(p.state in ("done", "failed") for p in progress), 10.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5.0)
    client.node.destroy_subscription(sub)
    output = proc.stdout.read() if proc.stdout is not None else ""
    res = json.loads(out.read_text()) if out.exists() else {}
    _report(f"{victim} deaf mid-campaign", run, f"{run['found']} -> {res.get('message', output.strip())}")
    _assert_found_as_designed(run, victim, "campaign:" if victim in ("tuner", "controller") else "")
    running = [p for p in progress if p.state == "running"]
    asked_again = [ln for ln in graph.lines[run["mark"] :] if ln.startswith("[orchestrator]") and ASKING_AGAIN in ln]
    if victim == "stage" and asked_again:  # deaf between experiments: the call in flight was the contract ask, an
        # idempotent read asked again of the restarted stage; no experiment went to the deaf one: the campaign goes on
        assert proc.returncode == 0 and res["success"], output
        assert "contract_version" in asked_again[0], asked_again
    elif victim in ("stage", "orchestrator"):  # an experiment in flight went to the deaf instance: the campaign stops
        assert proc.returncode == 1 and not res["success"], output
        assert f"/{victim} went away" in res["message"] and "keeps its last accepted set" in res["message"]
    elif victim == "tuner":  # the campaign's tuner is gone: the client says so, the recorder closes the bag
        assert proc.returncode == 2 and "/tuner went away" in output, output
    elif victim == "recorder":  # the campaign goes on; its bag is left for repair
        assert proc.returncode == 0 and res["success"], output
        assert "not closed" in res["message"], res["message"]
    else:  # the controller comes back with the set the campaign last applied: the campaign goes on
        assert proc.returncode == 0 and res["success"], output
        assert "/controller restarted" in res["message"], res["message"]
    if victim != "controller":  # nothing unsafe applied: the controller runs the last completed iteration's set
        from ift_ros.ros import convert

        ff = get_parameters(client, "controller", "ff_acc", "ff_vel")
        assert ff == convert.from_array(running[-1].record.parameters_next).tolist()
    bag = res.get("bag_path", "")
    if victim in ("stage", "orchestrator", "controller") and bag:  # the bag says what happened
        assert scan_bag(Path(bag)).complete
        assert any(f"/{victim} is deaf" in e for e in _events(Path(bag))), _events(Path(bag))
    _next_campaign_succeeds(graph, client, tmp_path)


def test_a_long_paced_experiment_is_never_taken_for_deaf(graph: LaunchedGraph, client: GraphClient) -> None:
    """A 20 s FRF experiment paced to real time: the stage is busy far longer than the deaf bound; its executor
    answers the probes meanwhile, and it is not restarted."""
    set_parameters(client, "stage", real_time_factor=1.0)
    before = graph.node_pids
    mark = len(graph.lines)
    t0 = time.monotonic()
    req = IdentifyFrf.Request(experiment_id=7001, duration_s=20.0)
    ans = client.call(IdentifyFrf, "orchestrator/identify_frf", req, 120.0)
    took = time.monotonic() - t0
    set_parameters(client, "stage", real_time_factor=0.0)
    assert ans.success, ans.message
    assert took > 20.0 > 5 * DEAF_AFTER_S
    assert not any("is deaf" in line for line in graph.lines[mark:]), graph.text[-3000:]
    assert graph.node_pids == before
    outcome = f"answered after {took:.1f} s, success; no node taken for deaf, none restarted"
    out = os.environ.get("IFT_ROS_FAULTS_OUT")
    if out:
        record = {"kind": "deaf", "victim": "a 20 s paced FRF experiment (the stage busy, not deaf)"}
        with open(out, "a") as f:
            f.write(json.dumps({**record, "found_s": math.nan, "restarted_s": math.nan, "message": outcome}) + "\n")
    print(f"\n20 s paced FRF: {outcome} (bound {DEAF_AFTER_S:g} s)")


def test_a_node_deaf_while_busy_is_judged_after_its_work(graph: LaunchedGraph, client: GraphClient) -> None:
    """The stage made deaf 1 s into a 10 s paced FRF experiment: its beats say it is busy until about its end, so
    it is found deaf only after that, plus the bound (taken for deaf at the bound, it would be found ~4 s after
    the switch)."""
    from ift_ros.ros.runtime.calls import Caller

    set_parameters(client, "stage", real_time_factor=1.0)
    caller = Caller(client.node, suffix="busy")
    frf = caller.client(IdentifyFrf, "orchestrator/identify_frf")
    assert caller.spin_until(frf.service_is_ready, 10.0)
    call = caller.send(frf, IdentifyFrf.Request(experiment_id=7002, duration_s=10.0), 120.0)
    try:
        caller.spin_until(lambda: False, 1.0)
        run = _make_deaf(graph, "stage")
    finally:
        caller.abandon(call)
        caller.destroy()
    _report("stage deaf 1 s into a 10 s paced experiment", run, run["found"])
    # its worker ended the experiment meanwhile (its last beats say idle); the answer never left the deaf executor
    assert run["found_s"] > 9.0 + DEAF_AFTER_S - 1.0, run["found"]  # the experiment's length, then the bound
    set_parameters(client, "stage", real_time_factor=0.0)

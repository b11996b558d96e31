"""Failing nodes, through the launched graph (one process per node): the stage, the orchestrator, the tuner and the
recorder are each SIGKILLed mid-campaign.

The campaign in flight fails cleanly and quickly (the dead node's liveliness is lost within about a second; the
configured timeouts bound a hang), the controller keeps its last accepted parameters, the bag is closed (or, when
the recorder itself died, the answer says it was not and ``repair_bag`` makes it whole), the launcher restarts the
node, and the next campaign succeeds without restarting the others. Measured times are printed (``-s``) for
docs/faults.md.
"""

from __future__ import annotations

import json
import os
import signal
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from ift_ros_msgs.msg import TuningProgress
from ift_ros_msgs.srv import StartBag, StopBag
from rclpy.serialization import deserialize_message

from ift_ros.bag.reader import scan_bag
from ift_ros.bag.repair import repair_bag
from ift_ros.ros.errors import GraphError
from ift_ros.ros.runtime import STREAM
from ift_ros.ros.tools.client import GraphClient
from ift_ros.testing.domains import fresh_domain_id
from ift_ros.testing.graphs import LaunchedGraph, cli_tune, launched, start_cli_tune
from tests.ros.node_parameters import READY_LINE, get_parameters, set_parameters

pytestmark = pytest.mark.ros

TIMEOUT_S = 15.0  # the tuner's and orchestrator's timeout_s: the bound if a death went unnoticed
FAIL_WITHIN_S = 5.0  # what the liveliness watch must achieve (measured: ~1-2 s, CLI exit included)


@pytest.fixture(scope="module")
def graph() -> Iterator[LaunchedGraph]:
    args = ["--restart", "stage", "--restart", "orchestrator", "--restart", "tuner", "--restart", "recorder"]
    with launched(fresh_domain_id(), *args, "-p", f"timeout_s:={TIMEOUT_S}") as g:
        yield g
    print("\n" + "\n".join(line for line in g.lines if "supervisor:" in line))  # the probes' figures


@pytest.fixture
def client(graph: LaunchedGraph) -> Iterator[GraphClient]:
    with GraphClient(domain_id=graph.domain_id) as c:
        yield c


def _kill_mid_campaign(
    graph: LaunchedGraph, client: GraphClient, victim: str, tmp: Path, *, delay_s: float = 0.0, iterations: int = 1
) -> dict[str, Any]:
    """Start a 10-iteration feedforward campaign (stage paced to real time: ~0.55 s per experiment), SIGKILL
    ``victim`` after ``iterations`` iterations (+ ``delay_s``) and wait for the campaign's end."""
    set_parameters(client, "stage", real_time_factor=1.0)
    progress: list[Any] = []
    sub = client.node.create_subscription(TuningProgress, "tuner/progress", progress.append, STREAM)
    assert client.spin_until(lambda: sub.get_publisher_count() > 0, 10.0)
    before = graph.node_pids
    proc, out = start_cli_tune(graph.domain_id, "--mode", "feedforward", "--iterations", "10", "--no-progress", tmp=tmp)
    try:

        def ran() -> bool:
            return sum(p.state == "running" for p in progress) >= iterations

        assert client.spin_until(ran, 60.0), "campaign never ran"
        client.spin_until(lambda: False, delay_s)
        mark = len(graph.lines)
        t_kill = time.monotonic()
        os.kill(before[victim], signal.SIGKILL)
        proc.wait(TIMEOUT_S * 4)
        t_end = time.monotonic() - t_kill
        if victim != "tuner":  # a dead tuner says nothing more
            client.spin_until(lambda: any(p.state in ("done", "failed") for p in progress), 5.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5.0)
    client.node.destroy_subscription(sub)
    restarted = graph.wait_for_line(f"[launch] {victim} died (exit -9); restarted (pid", 10.0, after=mark)
    assert restarted, graph.text[-3000:]
    up = graph.wait_for_line(READY_LINE[victim], 60.0, after=graph.lines.index(restarted))
    assert up, graph.text[-3000:]
    t_up = graph.times[graph.lines.index(up)] - t_kill  # the restarted node's constructor is done
    assert get_parameters(client, victim, "use_sim_time") == [False]  # the restarted node answers
    client.spin_until(lambda: False, 0.5)  # and its heartbeat has reached the graph's nodes
    after = graph.node_pids
    assert {n: p for n, p in after.items() if n != victim} == {n: p for n, p in before.items() if n != victim}
    assert after[victim] != before[victim]
    result = json.loads(out.read_text()) if out.exists() else {}
    output = proc.stdout.read() if proc.stdout is not None else ""
    running = [p for p in progress if p.state == "running"]
    return {
        "code": proc.returncode,
        "result": result,
        "output": output,
        "seconds": t_end,
        "restarted_s": t_up,
        "last": running[-1],
        "progress": progress,
    }


def _report(victim: str, run: dict[str, Any], message: str, **extra: Any) -> None:
    """Print what happened; with ``IFT_ROS_FAULTS_OUT=<file>`` also append it there (docgen/faults_table.py)."""
    out = os.environ.get("IFT_ROS_FAULTS_OUT")
    if out:
        record = {
            "victim": victim,
            "answered_s": run["seconds"],
            "restarted_s": run["restarted_s"],
            "exit_code": run["code"],
            "message": message.strip(),
            **extra,
        }
        with open(out, "a") as f:
            f.write(json.dumps(record) + "\n")
    print(
        f"\n{victim} SIGKILL: answered {run['seconds']:.2f} s after the kill; the restarted node was up "
        f"{run['restarted_s']:.2f} s after it: {message.strip()}"
    )


def _controller_kept(client: GraphClient, last_progress: Any) -> None:
    """The controller runs the parameters of the last iteration the campaign completed."""
    from ift_ros.ros import convert

    ff = get_parameters(client, "controller", "ff_acc", "ff_vel")
    assert ff == convert.from_array(last_progress.record.parameters_next).tolist()


def _next_campaign_succeeds(graph: LaunchedGraph, client: GraphClient, tmp: Path) -> dict[str, Any]:
    set_parameters(client, "stage", real_time_factor=0.0)
    code, res, out = cli_tune(graph.domain_id, "--mode", "feedforward", "--iterations", "2", tmp=tmp, timeout_s=120.0)
    assert code == 0, out
    assert res["success"] and len(res["history"]) == 2
    assert res["bag_path"] and (Path(res["bag_path"]) / "metadata.yaml").is_file()
    return res


def test_the_stage_killed_mid_campaign(graph: LaunchedGraph, client: GraphClient, tmp_path: Path) -> None:
    # 0.25 s into the next experiment (0.55 s long at real time): killed between two, the stage is back before the
    # next request and the campaign goes on, as it should (the orchestrator waits for a restarting stage)
    run = _kill_mid_campaign(graph, client, "stage", tmp_path, delay_s=0.25)
    res = run["result"]
    _report("stage", run, res["message"])
    assert run["code"] == 1 and not res["success"], run["output"]
    assert run["seconds"] < FAIL_WITHIN_S
    assert "/stage went away" in res["message"] and "keeps its last accepted set" in res["message"]
    assert res["bag_path"] and scan_bag(Path(res["bag_path"])).complete  # closed properly
    _controller_kept(client, run["last"])
    last_id = max(i for p in run["progress"] if p.state == "running" for i in p.record.experiment_ids)
    nxt = _next_campaign_succeeds(graph, client, tmp_path)
    assert nxt["history"][0]["experiment_ids"][0] > last_id  # ids continue at the tuner


def test_the_orchestrator_killed_mid_campaign(graph: LaunchedGraph, client: GraphClient, tmp_path: Path) -> None:
    run = _kill_mid_campaign(graph, client, "orchestrator", tmp_path)
    res = run["result"]
    _report("orchestrator", run, res["message"])
    assert run["code"] == 1 and not res["success"], run["output"]
    assert run["seconds"] < FAIL_WITHIN_S
    assert "/orchestrator went away" in res["message"]
    assert res["bag_path"] and scan_bag(Path(res["bag_path"])).complete
    _controller_kept(client, run["last"])
    _next_campaign_succeeds(graph, client, tmp_path)


def test_the_tuner_killed_mid_campaign(graph: LaunchedGraph, client: GraphClient, tmp_path: Path) -> None:
    mark = len(graph.lines)
    run = _kill_mid_campaign(graph, client, "tuner", tmp_path, iterations=2)
    _report("tuner", run, run["output"])
    assert run["code"] == 2 and "/tuner went away" in run["output"], run["output"]
    assert run["seconds"] < FAIL_WITHIN_S
    _controller_kept(client, run["last"])
    # the recorder closed the dead tuner's bag itself, so it is whole and the recorder is free
    closing = graph.wait_for_line("/tuner, which started", 10.0, after=mark)
    assert closing, graph.text[-3000:]
    bag = Path(closing.split("which started ")[1].split(", is gone")[0])
    assert graph.wait_for_line(f"closed {bag}", 10.0, after=mark)
    scan = scan_bag(bag)
    # What the tuner published before its campaign ran is there, and so is every progress it published before the
    # last one. That last one, published right before the SIGKILL, reached this test's listener but not the
    # recorder in 3 of 10 runs under load: a message in flight when its publisher is killed can be lost for a
    # reader that had not taken it yet (no writer to resend it); the one before it had an experiment's time.
    assert scan.complete and scan.count("/tuner/campaign") >= 1, scan.problem  # (and the last campaign's, latched)
    campaign = run["last"].campaign_id
    heard = [p.record.iteration for p in run["progress"] if p.state == "running" and p.campaign_id == campaign]
    recorded = {
        p.record.iteration
        for p in (deserialize_message(m.data, TuningProgress) for m in scan.on("/tuner/progress"))
        if p.state == "running" and p.campaign_id == campaign
    }
    assert len(heard) >= 2 and set(heard[:-1]) <= recorded, (heard, sorted(recorded))
    nxt = _next_campaign_succeeds(graph, client, tmp_path)
    _report(
        "tuner (bag)",
        run,
        f"the recorder closed the dead tuner's bag itself ({len(scan.messages)} messages, complete, "
        f"{scan.count('/tuner/progress')} progress); "
        f"the restarted tuner's next campaign: {nxt['message'][:60]}...",
    )


def test_the_recorder_killed_mid_campaign(graph: LaunchedGraph, client: GraphClient, tmp_path: Path) -> None:
    run = _kill_mid_campaign(graph, client, "recorder", tmp_path, delay_s=1.0)
    res = run["result"]
    _report("recorder", run, res["message"])
    assert run["code"] == 0 and res["success"], run["output"]  # the campaign goes on
    assert len(res["history"]) == 10
    assert "not closed" in res["message"] and "ift-ros bag repair" in res["message"]
    # the restarted recorder answers
    stop = client.call(StopBag, "/recorder/stop", StopBag.Request(), 10.0)
    assert not stop.success and "no bag is being recorded" in stop.message
    probe = client.call(StartBag, "/recorder/start", StartBag.Request(path=str(tmp_path / "probe")), 10.0)
    assert probe.success, probe.message
    assert client.call(StopBag, "/recorder/stop", StopBag.Request(), 30.0).success
    # the partial bag: what was flushed is readable, and repair makes it whole
    bag = Path(res["bag_path"])
    partial = scan_bag(bag)
    assert not partial.complete and partial.messages, partial.problem
    report = repair_bag(bag)
    assert not report.was_complete and report.messages == len(partial.messages)
    assert scan_bag(bag).complete
    print(f"partial bag: {len(partial.messages)} messages readable ({partial.problem}); repaired: {report.topics}")
    nxt = _next_campaign_succeeds(graph, client, tmp_path)
    _report(
        "recorder (bag)",
        run,
        f"partial bag: {len(partial.messages)} messages readable ({partial.problem}); repair_bag: "
        f"{report.messages} messages, complete; next campaign: {nxt['message'][:60]}...",
    )


@pytest.mark.parametrize("victim", ["stage", "orchestrator"])
def test_a_campaign_requested_while_a_node_restarts(
    graph: LaunchedGraph, client: GraphClient, tmp_path: Path, victim: str
) -> None:
    """Kill a node and ask for a campaign at once: the calls to it wait for the restarted instance
    (``peer_restart_wait_s``) and the campaign succeeds."""
    set_parameters(client, "stage", real_time_factor=0.0)
    before = graph.node_pids
    mark = len(graph.lines)
    os.kill(before[victim], signal.SIGKILL)
    t_kill = time.monotonic()
    code, res, out = cli_tune(graph.domain_id, "--mode", "feedforward", "--iterations", "2", tmp=tmp_path)
    answered = time.monotonic() - t_kill
    assert code == 0, out
    assert res["success"] and len(res["history"]) == 2, res.get("message")
    restarted = graph.wait_for_line(f"[launch] {victim} died (exit -9); restarted (pid", 10.0, after=mark)
    assert restarted, graph.text[-3000:]
    up = graph.wait_for_line(READY_LINE[victim], 60.0, after=graph.lines.index(restarted))
    assert up, graph.text[-3000:]
    run = {"seconds": answered, "restarted_s": graph.times[graph.lines.index(up)] - t_kill, "code": code}
    _report(f"{victim} (campaign during its restart)", run, f"the campaign succeeded: {res['message'][:60]}...")
    assert graph.node_pids[victim] != before[victim]


def test_a_dead_peer_is_noticed_not_waited_for(graph: LaunchedGraph) -> None:
    """After the kills above, every node of the graph answers (none is a stale, dead entry)."""
    with GraphClient(domain_id=graph.domain_id) as c:
        for node in ("stage", "controller", "orchestrator", "tuner", "recorder"):
            try:
                assert get_parameters(c, node, "use_sim_time") == [False]
            except GraphError as exc:  # pragma: no cover - the failure message is the point
                raise AssertionError(f"{node}: {exc}") from None

"""``/tuner/campaign``: a campaign as a ROS 2 action, sent as ``ros2 action send_goal /tuner/campaign
ift_ros_msgs/action/Tune "{mode: feedforward, iterations: 10}" --feedback`` sends it (an ``ActionClient`` with a
goal of those two fields); feedback per iteration, a cancel mid-campaign and the state it leaves (controller, bag,
retune), one campaign at a time across the action and the service, and ``/tuner/cancel``."""

from __future__ import annotations

import json
import signal
import subprocess
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from ift_ros_msgs.action import Tune as TuneAction
from ift_ros_msgs.msg import Trace as TraceMsg
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.action.client import ActionClient
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.serialization import deserialize_message
from std_srvs.srv import Trigger

from ift_ros.ros.tools.bag_campaign import load_campaign, retune
from ift_ros.ros.tools.client import GraphClient, tune_request
from ift_ros.testing.domains import fresh_domain_id
from ift_ros.testing.graphs import LaunchedGraph, launched, start_cli_tune

pytestmark = pytest.mark.ros

CANCEL_BOUND_S = 15.0  # a cancel ends the campaign after the experiment in flight (3.4 s paced; measured 3.8 s)


@pytest.fixture(scope="module")
def graph(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LaunchedGraph]:
    bags = tmp_path_factory.mktemp("bags")
    with launched(fresh_domain_id(), "--scenario", "mass_damper", "--bags-dir", str(bags)) as g:
        yield g


@pytest.fixture
def client(graph: LaunchedGraph) -> Iterator[GraphClient]:
    with GraphClient(domain_id=graph.domain_id) as c:
        yield c


def _set_stage(client: GraphClient, **values: Any) -> None:
    req = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
    results = client.call(SetParameters, "stage/set_parameters", req, 10.0).results
    assert all(r.successful for r in results), [r.reason for r in results]


def _controller(client: GraphClient, *names: str) -> list[float]:
    resp = client.call(GetParameters, "controller/get_parameters", GetParameters.Request(names=list(names)), 10.0)
    return [float(parameter_value_to_python(v)) for v in resp.values]


def _send(client: GraphClient, feedback: list[Any], **fields: Any) -> Any:
    """Send a goal with just ``fields`` set, as the ros2 CLI does from its YAML; returns the goal handle."""
    action = ActionClient(client.node, TuneAction, "/tuner/campaign")
    assert client.spin_until(action.server_is_ready, 30.0), "no /tuner/campaign"
    goal = TuneAction.Goal()
    for k, v in fields.items():
        setattr(goal, k, v)
    sent = action.send_goal_async(goal, feedback_callback=lambda m: feedback.append(m.feedback.progress))
    assert client.spin_until(sent.done, 10.0)
    return sent.result()


def _wait_tuner_idle(client: GraphClient, timeout_s: float = 30.0) -> None:
    """Until no campaign runs: /tuner/cancel answers "no campaign is running" (for a campaign already being
    cancelled, asking again changes nothing). A campaign whose client left is still closing its bag a moment after
    it logged that it was cancelled; a goal sent meanwhile is rightly rejected."""
    deadline = time.monotonic() + timeout_s
    while client.call(Trigger, "tuner/cancel", Trigger.Request(), 10.0).success:
        assert time.monotonic() < deadline, "a campaign is still running"
        client.spin_until(lambda: False, 0.1)


def _result(client: GraphClient, handle: Any, timeout_s: float = 120.0) -> Any:
    fut = handle.get_result_async()
    assert client.spin_until(fut.done, timeout_s), "no result"
    return fut.result()


def test_a_goal_runs_the_campaign_with_feedback_per_iteration(client: GraphClient) -> None:
    _set_stage(client, real_time_factor=0.0)
    feedback: list[Any] = []
    handle = _send(client, feedback, mode="feedforward", iterations=3)
    assert handle.accepted
    res = _result(client, handle)
    r = res.result
    assert res.status == 4 and r.success and r.state == "done", r.message  # GoalStatus.STATUS_SUCCEEDED
    assert len(r.history) == 3 and list(r.parameter_names) == ["ff_acc", "ff_vel"]
    assert [f.iteration for f in feedback] == [1, 2, 3] and {f.state for f in feedback} == {"running"}
    assert {f.campaign_id for f in feedback} == {r.campaign_id}
    np.testing.assert_array_equal(_controller(client, "ff_acc", "ff_vel"), r.final_parameters)
    assert load_campaign(Path(r.bag_path)).final_state == "done"


def test_a_lost_result_answer_is_asked_for_again(client: GraphClient) -> None:
    """``ift-ros tune``'s wait: once the goal's status says it ended and no result came (the answer lost, as DDS
    here loses service answers), the result is asked for again, not waited for forever."""
    from rclpy.task import Future

    _set_stage(client, real_time_factor=0.0)
    goal = client.send_campaign(tune_request(mode="feedforward", iterations=2))
    try:
        goal._result = Future()  # the first get_result answer never comes
        deadline = time.monotonic() + 60.0
        result = None
        while result is None and time.monotonic() < deadline:
            result = goal.wait(0.5)
        assert result is not None and result.success, "no result"
        assert goal.result_requests == 2
    finally:
        goal.close()


def test_a_cancel_mid_campaign_stops_it_and_leaves_a_whole_bag(client: GraphClient) -> None:
    _set_stage(client, real_time_factor=1.0)  # 3.4 s an experiment: the cancel arrives mid-campaign
    try:
        feedback: list[Any] = []
        handle = _send(client, feedback, mode="feedforward", iterations=10)
        assert handle.accepted
        assert client.spin_until(lambda: len(feedback) >= 1, 60.0), "no feedback"
        t0, cancelled_ns = time.monotonic(), time.time_ns()
        cancel = handle.cancel_goal_async()
        assert client.spin_until(cancel.done, 10.0) and len(cancel.result().goals_canceling) == 1
        res = _result(client, handle)
        took = time.monotonic() - t0
    finally:
        _set_stage(client, real_time_factor=0.0)
    r = res.result
    print(f"cancel: the campaign ended {took:.2f} s after the cancel, after {len(r.history)} iterations")
    assert res.status == 5 and r.state == "cancelled" and not r.success, r.message  # STATUS_CANCELED
    assert 1 <= len(r.history) < 10 and took < CANCEL_BOUND_S
    assert "cancelled after" in r.message and np.isnan(r.final_cost_e)
    # the controller keeps the last accepted set: the result's
    np.testing.assert_array_equal(_controller(client, "ff_acc", "ff_vel"), r.final_parameters)
    # the bag is closed, complete, says cancelled, and retune reproduces the iterations that ran
    rc = load_campaign(Path(r.bag_path))
    assert rc.final_state == "cancelled" and len(rc.records) == len(r.history)
    assert rc.scan.complete and "incomplete" not in r.message, r.message
    assert "final" not in {t.kind for t in rc.campaign_traces}
    # "once the experiment in flight has ended": of the campaign's experiments, one at most ended after the cancel
    # (a trace's stamp is taken by the stage when its experiment ends, on this host's clock)
    first = rc.settings.first_experiment_id
    ended_ns = [
        (m.experiment_id, m.stamp.sec * 10**9 + m.stamp.nanosec)
        for m in (deserialize_message(raw.data, TraceMsg) for raw in rc.scan.on("/stage/trace"))
        if m.experiment_id >= first
    ]
    late = [i for i, t in ended_ns if t > cancelled_ns]
    assert len(late) <= 1, f"experiments {late} ended after the cancel: the campaign went on past the one in flight"
    rt = retune(Path(r.bag_path))
    assert rt.reproduces and rt.iterations == len(r.history), rt.summary()
    np.testing.assert_array_equal(rt.recomputed_rho[-1], r.final_parameters)


def test_one_campaign_at_a_time_and_cancel_from_another_terminal(client: GraphClient, graph: LaunchedGraph) -> None:
    """A campaign started through the service: a goal meanwhile is rejected, and /tuner/cancel stops it."""
    _set_stage(client, real_time_factor=1.0)
    answer: dict[str, Any] = {}

    def tune() -> None:
        with GraphClient(domain_id=graph.domain_id) as other:
            answer["resp"] = other.tune(tune_request(mode="feedforward", iterations=10), timeout_s=120.0)

    t = threading.Thread(target=tune, daemon=True)
    try:
        mark = len(graph.lines)
        t.start()
        assert graph.wait_for_line("campaign mass_damper-", 30.0, after=mark), graph.text[-2000:]
        rejected = _send(client, [], mode="feedforward", iterations=1)
        assert not rejected.accepted
        assert graph.wait_for_line("goal rejected: campaign mass_damper-", 10.0, after=mark)
        ans = client.call(Trigger, "tuner/cancel", Trigger.Request(), 10.0)
        assert ans.success and "cancelling campaign mass_damper-" in ans.message, ans.message
        t.join(CANCEL_BOUND_S + 30.0)
    finally:
        _set_stage(client, real_time_factor=0.0)
    resp = answer["resp"]
    assert not resp.success and "cancelled after" in resp.message, resp.message
    assert load_campaign(Path(resp.bag_path)).final_state == "cancelled"
    idle = client.call(Trigger, "tuner/cancel", Trigger.Request(), 10.0)
    assert not idle.success and idle.message == "no campaign is running"


def _lines(proc: subprocess.Popen[str], into: list[str]) -> threading.Thread:
    def read() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            into.append(line)

    t = threading.Thread(target=read, daemon=True)
    t.start()
    return t


def _wait_line(lines: list[str], text: str, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if any(text in ln for ln in lines):
            return True
        time.sleep(0.05)
    return False


def test_ctrl_c_in_ift_ros_tune_cancels_and_exits_once_the_tuner_confirms(client: GraphClient, tmp_path: Path) -> None:
    _set_stage(client, real_time_factor=1.0)
    lines: list[str] = []
    try:
        proc, out = start_cli_tune(client.domain_id, "--mode", "feedforward", "--iterations", "10", tmp=tmp_path)
        reader = _lines(proc, lines)
        assert _wait_line(lines, "] 1/10 ", 60.0), "".join(lines)  # the progress bar shows the first iteration
        t0 = time.monotonic()
        proc.send_signal(signal.SIGINT)
        assert _wait_line(lines, "ift-ros tune: cancelling", 10.0), "".join(lines)
        code = proc.wait(CANCEL_BOUND_S + 10.0)
        took = time.monotonic() - t0
        reader.join(5.0)
    finally:
        _set_stage(client, real_time_factor=0.0)
    print(f"Ctrl-C: ift-ros tune exited {took:.2f} s later")
    res = json.loads(out.read_text())
    assert code == 130 and res["state"] == "cancelled" and not res["success"], "".join(lines)
    assert 1 <= len(res["history"]) < 10 and "cancelled after" in res["message"]
    np.testing.assert_array_equal(_controller(client, "ff_acc", "ff_vel"), res["final_parameters"])
    assert load_campaign(Path(res["bag_path"])).final_state == "cancelled"


def test_a_second_ctrl_c_exits_at_once(client: GraphClient, graph: LaunchedGraph, tmp_path: Path) -> None:
    _set_stage(client, real_time_factor=1.0)
    lines: list[str] = []
    mark = len(graph.lines)
    try:
        proc, _ = start_cli_tune(client.domain_id, "--mode", "feedforward", "--iterations", "10", tmp=tmp_path)
        reader = _lines(proc, lines)
        assert _wait_line(lines, "] 1/10 ", 60.0), "".join(lines)
        proc.send_signal(signal.SIGINT)
        assert _wait_line(lines, "ift-ros tune: cancelling", 10.0), "".join(lines)
        t0 = time.monotonic()
        proc.send_signal(signal.SIGINT)
        code = proc.wait(10.0)
        took = time.monotonic() - t0
        reader.join(5.0)
        # the tuner still ends the campaign it was asked to cancel
        assert graph.wait_for_line("cancelled after", CANCEL_BOUND_S + 10.0, after=mark), graph.text[-2000:]
        _wait_tuner_idle(client)
    finally:
        _set_stage(client, real_time_factor=0.0)
    print(f"second Ctrl-C: exited {took:.2f} s later")
    assert code == 130 and "exiting without waiting" in "".join(lines), "".join(lines)
    assert took < 5.0  # at once (generous: a loaded machine), not after the experiment in flight


def _set_controller(client: GraphClient, **values: Any) -> Any:
    """What ``ros2 param set /controller NAME VALUE`` does: one SetParameters call; returns its result."""
    req = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
    (result,) = client.call(SetParameters, "controller/set_parameters", req, 10.0).results
    return result


def test_a_hand_on_the_controller_while_a_campaign_runs(client: GraphClient) -> None:
    """A set of a parameter the campaign owns is refused at once with the reason; the safety gate's parameters
    stay settable, and the campaign's answer names the change it saw."""
    _wait_tuner_idle(client)
    kp_before, eps_before = _controller(client, "kp", "safety.epsilon_db")
    _set_stage(client, real_time_factor=1.0)
    try:
        feedback: list[Any] = []
        handle = _send(client, feedback, mode="feedforward", iterations=10)
        assert handle.accepted and client.spin_until(lambda: len(feedback) >= 1, 60.0)
        refused = _set_controller(client, kp=9.0e6)
        assert not refused.successful
        assert "belongs to campaign mass_damper-" in refused.reason and "/tuner/cancel" in refused.reason
        assert _set_controller(client, **{"safety.epsilon_db": 0.4}).successful
        cancel = handle.cancel_goal_async()
        assert client.spin_until(cancel.done, 10.0)
        r = _result(client, handle).result
    finally:
        _set_stage(client, real_time_factor=0.0)
        _set_controller(client, **{"safety.epsilon_db": eps_before})
    assert r.state == "cancelled", r.message
    assert "changed during the campaign, not by it: safety.epsilon_db=0.4" in r.message, r.message
    assert _controller(client, "kp") == [kp_before]  # the refused set changed nothing
    # the campaign is over: the controller is the user's again
    assert _set_controller(client, kp=kp_before * 1.01).successful
    assert _set_controller(client, kp=kp_before).successful

"""End to end: scripts/launch.py as a subprocess, /tuner/tune called from a separate client process (ift-ros tune).

Checks the core's criteria for paper 1 (constrained feedback) and paper 2 (feedforward), that the graph campaign
repeats the offline one exactly, that a busy tuner says so, that a refused request changes nothing, that the
launcher leaves no process behind, and that graphs on different domains do not see each other.
"""

from __future__ import annotations

import dataclasses
import signal
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from ift_ros_msgs.srv import Tune
from rcl_interfaces.srv import GetParameters

from ift_ros.core.model.controllers import realise
from ift_ros.core.scenario import Scenario, load_scenario, shipped_scenarios
from ift_ros.core.study.crosscheck import RESIMULATED_REL_TOLERANCE as RESIMULATED
from ift_ros.core.study.crosscheck import compare
from ift_ros.core.tune.campaign import run_campaign
from ift_ros.ros.tools.client import GraphClient, tune_request
from ift_ros.testing.domains import fresh_domain_id
from ift_ros.testing.graphs import (
    CLI_LAUNCH,
    LaunchedGraph,
    cli_tune,
    launched,
    pid_alive,
    start_cli_tune,
    wait_until,
)

pytestmark = pytest.mark.ros

F_TRUE = np.logspace(0, np.log10(4999), 6000)
GRAPH_NODES = ("stage", "controller", "orchestrator", "tuner", "recorder")


def true_max_s_db(sc: Scenario, rho: list[float]) -> float:
    """max |S| on the true plant (the test may look at the plant; the tuner may not)."""
    p = sc.controller.with_feedback(rho)
    s = 1 / (1 + realise(p).response(F_TRUE) * sc.stage.plant.response(F_TRUE))
    return float(20 * np.log10(np.abs(s).max()))


def controller_param(client: GraphClient, name: str) -> float:
    resp = client.call(GetParameters, "controller/get_parameters", GetParameters.Request(names=[name]), 10.0)
    return float(resp.values[0].double_value)


def test_paper1_constrained_feedback_through_the_graph(domain_id: int, tmp_path: Path) -> None:
    sc = load_scenario("wafer_stage")
    with launched(domain_id, "--scenario", "wafer_stage") as g:
        assert set(g.node_pids) == {"stage", "controller", "orchestrator", "tuner", "recorder"}
        code, res, out = cli_tune(domain_id, "--mode", "feedback", "--iterations", "10", tmp=tmp_path)
        assert code == 0, out
        assert res["success"] and len(res["history"]) == 10
        hist = np.vstack([res["history"][0]["parameters"], *[r["parameters_next"] for r in res["history"]]])
        rel = np.abs(np.diff(hist, axis=0)) / np.abs(hist[:-1])
        assert np.all(rel[-2:] < 0.01), f"rho still moving: {rel[-2:]}"
        cost = [r["cost_e"] for r in res["history"]]
        assert cost[-1] < cost[0] and res["final_cost_e"] < 0.5 * cost[0]  # as the core test (measured: ~3x)
        eps = sc.campaign.feedback.epsilon_db
        assert all(r["g_next_db"] <= eps for r in res["history"] if r["accepted"])
        assert true_max_s_db(sc, res["final_parameters"]) <= 10.0
        with GraphClient(domain_id=domain_id) as client:  # `ros2 param get /controller kp` shows the result
            assert controller_param(client, "kp") == res["final_parameters"][0]
            # a refused request changes nothing: bad initial parameters, bad settings
            for fields, name in (
                ({"initial_parameters": [-1.0, 80.0, 20.0]}, "initial_parameters"),
                ({"sb_db": -3.0}, "sb_db"),
            ):
                bad = client.tune(tune_request(iterations=1, **fields), timeout_s=60.0)
                assert not bad.success and name in bad.message, bad.message
            assert controller_param(client, "kp") == res["final_parameters"][0]
    # the graph campaign is the offline campaign: same ids, same seed, same parameters
    offline = run_campaign(sc.rig(), dataclasses.replace(sc.campaign, iterations=10))
    decisions = ([r["accepted"] for r in res["history"]], [s.accepted for s in offline.steps])
    same = compare(hist, offline.rho_history, decisions=decisions, rel_tolerance=RESIMULATED)
    assert same.ok, same.describe()
    assert compare([res["final_cost_e"]], [offline.final_cost_e], rel_tolerance=RESIMULATED).ok


@pytest.mark.skipif("mass_damper" not in shipped_scenarios(), reason="mass_damper scenario (paper 2) not shipped yet")
def test_paper2_feedforward_through_the_graph(domain_id: int, tmp_path: Path) -> None:
    with launched(domain_id, "--scenario", "mass_damper", "--single-process") as g:
        assert set(g.node_pids) == {"graph"}
        code, res, out = cli_tune(domain_id, "--mode", "feedforward", "--iterations", "5", tmp=tmp_path)
    assert code == 0, out
    assert res["parameter_names"] == ["ff_acc", "ff_vel"]
    k, m, b = 12.0, 5.3, 7.2  # the scenario's plant, P(s) = k / (m s^2 + b s)
    np.testing.assert_allclose(res["final_parameters"], [m / k, b / k], rtol=0.01)
    cost = [r["cost"] for r in res["history"]]
    assert cost[-1] < 1e-2 * cost[0]


def test_the_jerk_gain_is_tuned_through_the_graph_as_offline(domain_id: int, tmp_path: Path) -> None:
    """``ift-ros tune --feedforward-parameters ff_acc ff_vel ff_jerk``: three gains in every step, the controller
    left with the final ones, the same vectors as the offline campaign, and the plant's own feedforward reached:
    ``m/k``, ``b/k`` and no jerk gain (the emulated loop has no delay beyond the hold's half sample)."""
    names = ["ff_acc", "ff_vel", "ff_jerk"]
    with launched(domain_id, "--scenario", "mass_damper_quick", "--single-process"):
        code, res, out = cli_tune(
            domain_id, "--mode", "feedforward", "--iterations", "3", "--feedforward-parameters", *names, tmp=tmp_path
        )
        assert code == 0, out
        with GraphClient(domain_id=domain_id) as client:
            assert [controller_param(client, n) for n in names] == res["final_parameters"]
    assert res["parameter_names"] == names
    hist = np.vstack([res["history"][0]["parameters"], *[r["parameters_next"] for r in res["history"]]])
    k, m, b = 12.0, 5.3, 7.2  # the scenario's plant, P(s) = k / (m s^2 + b s)
    np.testing.assert_allclose(hist[-1, :2], [m / k, b / k], rtol=1e-4)
    assert abs(hist[-1, 2]) < 1e-6 * m / k  # its delay ff_jerk / (m/k) below 1 us (measured 4e-8 s)
    sc = load_scenario("mass_damper_quick")
    ff = dataclasses.replace(sc.campaign.feedforward, parameters=tuple(names))
    offline = run_campaign(sc.rig(), dataclasses.replace(sc.campaign, iterations=3, feedforward=ff))
    assert compare(hist, offline.rho_history, rel_tolerance=RESIMULATED).ok


def test_busy_tuner_answers_busy_and_other_services_stay_responsive(domain_id: int, tmp_path: Path) -> None:
    with launched(domain_id, "--single-process") as _g, GraphClient(domain_id=domain_id) as client:
        first, out = start_cli_tune(domain_id, "--iterations", "30", "--no-progress", tmp=tmp_path)
        try:
            progress: list[object] = []
            from ift_ros_msgs.msg import TuningProgress

            from ift_ros.ros.runtime import STREAM

            client.node.create_subscription(TuningProgress, "tuner/progress", progress.append, STREAM)
            assert client.spin_until(lambda: any(p.state == "running" for p in progress), 60.0), "never started"  # type: ignore[attr-defined]
            t0 = time.monotonic()
            busy = client.call(Tune, "tuner/tune", tune_request(iterations=1), 10.0)
            assert time.monotonic() - t0 < 2.0
            assert not busy.success and "busy" in busy.message
            t0 = time.monotonic()
            get = client.call(GetParameters, "tuner/get_parameters", GetParameters.Request(names=["timeout_s"]), 5.0)
            assert get.values[0].double_value == 120.0 and time.monotonic() - t0 < 2.0
            assert first.poll() is None, "the first campaign should still be running"
        finally:
            first.wait(180.0)
        assert first.returncode == 0, first.stdout.read() if first.stdout else ""
        assert out.exists()


def test_shutdown_on_sigterm_leaves_no_process(domain_id: int) -> None:
    g = LaunchedGraph(domain_id)
    try:
        pids = g.node_pids
        assert len(pids) == 5 and all(pid_alive(p) for p in pids.values())
        assert g.stop(signal.SIGTERM) == 0
        assert wait_until(lambda: not any(pid_alive(p) for p in pids.values()), 10.0), g.text
        assert "stopped cleanly" in g.text
    finally:
        if g.proc.poll() is None:  # a failed assertion must not leave the graph behind
            g.kill()


def test_ift_ros_launch_starts_the_graph_that_tunes_and_stops_on_ctrl_c(domain_id: int, tmp_path: Path) -> None:
    """``ift-ros launch`` is ``scripts/launch.py`` from the console script: its options, a campaign through it, and
    Ctrl-C (SIGINT, by :func:`launched`) ending every node with exit 0."""
    with launched(domain_id, "--scenario", "mass_damper_quick", entry=CLI_LAUNCH) as g:
        assert len(g.node_pids) == 5, g.text
        code, res, out = cli_tune(domain_id, "--mode", "feedforward", "--iterations", "2", tmp=tmp_path)
        assert code == 0 and res["success"] and len(res["history"]) == 2, out
    assert "stopped cleanly" in g.text


def test_graphs_on_different_domains_do_not_see_each_other(domain_id: int) -> None:
    other = fresh_domain_id()
    a = LaunchedGraph(domain_id, "--single-process", "--scenario", "wafer_stage")
    try:
        b = LaunchedGraph(other, "--single-process", "--scenario", "mass_damper")
        try:
            for dom, scenario in ((domain_id, "wafer_stage"), (other, "mass_damper")):
                with GraphClient(domain_id=dom) as client:

                    def seen(c: GraphClient = client) -> list[str]:
                        return [n for n in c.node.get_node_names() if n in GRAPH_NODES]

                    client.spin_until(lambda: len(seen()) >= 5, 20.0)
                    client.spin_until(lambda: False, 1.0)  # a second graph, if visible, would show by now
                    names = seen()
                    assert sorted(names) == ["controller", "orchestrator", "recorder", "stage", "tuner"], names
                    resp = client.call(
                        GetParameters, "stage/get_parameters", GetParameters.Request(names=["scenario"]), 10.0
                    )
                    assert resp.values[0].string_value == scenario
        finally:
            assert b.stop() == 0
    finally:
        assert a.stop() == 0


FILTER_SET = ["kp", "fd_hz", "fi_hz", "notch1.fz_hz", "notch1.fp_hz"]


def _notch_fz(client: GraphClient) -> list[float]:
    resp = client.call(GetParameters, "controller/get_parameters", GetParameters.Request(names=["notch_fz_hz"]), 10.0)
    return list(resp.values[0].double_array_value)


@pytest.mark.parametrize("notch_gain", ["literal", "squared"])
def test_filter_parameters_through_the_graph(domain_id: int, tmp_path: Path, notch_gain: str) -> None:
    """A campaign of kp, fd, fi and N1's frequencies through /tuner/tune is the offline campaign (1e-9), under
    either reading of eq. (30) (the controller node realises the scenario's); the bag retunes it exactly; bad sets
    are refused by name and change nothing."""
    from ift_ros.core.scenario import safe_load
    from ift_ros.report.figures import available_figures
    from ift_ros.ros.tools.bag_campaign import campaign_record, load_campaign, retune

    shipped = load_scenario("wafer_stage_detuned_notch")
    data = safe_load(Path(shipped.source).read_text())
    data["controller"]["notch_gain"] = notch_gain
    path = tmp_path / f"detuned_{notch_gain}.yaml"
    path.write_text(yaml.safe_dump(data))
    sc = load_scenario(path)
    iterations = 3
    with launched(domain_id, "--scenario", str(path), "--single-process") as _g, GraphClient(domain_id=domain_id) as c:
        fz0 = _notch_fz(c)
        for bad, why in (
            (["kp", "notch6.fz_hz"], "has 5 notches"),
            (["kp", "kp"], "named twice"),
            (["kp", ""], "unknown parameter ''"),
            (["kp", "notch1.gain"], "unknown parameter 'notch1.gain'"),
        ):
            resp = c.tune(tune_request(iterations=1, feedback_parameters=bad), timeout_s=60.0)
            assert not resp.success and "feedback_parameters" in resp.message and why in resp.message, resp.message
            assert not resp.bag_path and _notch_fz(c) == fz0
        resp = c.tune(tune_request(iterations=iterations, feedback_parameters=FILTER_SET), timeout_s=300.0)
        assert resp.success, resp.message
        assert list(resp.parameter_names) == FILTER_SET and resp.notch_gain == notch_gain
        assert f"eq. (30) notch gain read {notch_gain}" in resp.message
        final = list(resp.final_parameters)
        assert _notch_fz(c)[0] == final[3] and _notch_fz(c)[1:] == fz0[1:]  # ros2 param get shows the tuned notch
        assert final[3] < fz0[0]
        if notch_gain == "literal":  # the command line names the set too (through the /tuner/campaign action)
            code, res, out = cli_tune(
                domain_id, "--iterations", "1", "--feedback-parameters", *FILTER_SET, tmp=tmp_path
            )
            assert code == 0 and res["parameter_names"] == FILTER_SET and res["notch_gain"] == "literal", out
            code, res, out = cli_tune(domain_id, "--feedback-parameters", "kp", "notch9.fz_hz", tmp=tmp_path)
            assert code != 0 and "feedback_parameters" in out and "notch9.fz_hz" in out, out
    hist = np.vstack([list(resp.history[0].parameters), *[list(r.parameters_next) for r in resp.history]])
    offline = run_campaign(sc.rig(), dataclasses.replace(sc.campaign, iterations=iterations))
    assert offline.parameter_names == tuple(FILTER_SET) and offline.final.notch_gain == notch_gain
    decisions = ([r.accepted for r in resp.history], [s.accepted for s in offline.steps])
    same = compare(hist, offline.rho_history, decisions=decisions, rel_tolerance=RESIMULATED)
    assert same.ok, same.describe()
    assert compare([resp.final_cost_e], [offline.final_cost_e], rel_tolerance=RESIMULATED).ok
    rc = load_campaign(Path(resp.bag_path))
    assert rc.initial.notch_gain == notch_gain and rc.settings.feedback.parameters == tuple(FILTER_SET)
    assert retune(Path(resp.bag_path)).reproduces
    rec = campaign_record(Path(resp.bag_path))  # what `ift-ros report BAG` shows: the controller figure too
    assert rec.parameter_names == tuple(FILTER_SET) and "controller" in available_figures(rec)
    assert rec.initial.notch_gain == notch_gain

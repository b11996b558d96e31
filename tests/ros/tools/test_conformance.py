"""``ift-ros conformance`` against the emulator's stage, the example stage written from the contract, and broken
copies of the example, each breaking one rule: the battery passes the first two and names the broken rule of
each of the others (every other required check passing)."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytestmark = pytest.mark.ros

from ift_ros.core.model.controllers import realise  # noqa: E402
from ift_ros.core.model.trajectories import scan_and_return  # noqa: E402
from ift_ros.core.scenario import load_scenario  # noqa: E402
from ift_ros.core.tune.feedforward import feedforward_force  # noqa: E402
from ift_ros.ros import convert  # noqa: E402
from ift_ros.ros.contract import CONTRACT_VERSION  # noqa: E402
from ift_ros.ros.nodes.controller import ControllerNode  # noqa: E402
from ift_ros.ros.nodes.stage import StageNode  # noqa: E402
from ift_ros.ros.tools.client import GraphClient  # noqa: E402
from ift_ros.ros.tools.conformance import CHECKS, passed, run_battery  # noqa: E402
from ift_ros.testing.graphs import InProcessGraph, cli_tune, graph_env, launched  # noqa: E402
from tests.ros.stages import BROKEN, example, realisation, stage_1_0_process, stage_process  # noqa: E402

REPO = Path(__file__).resolve().parents[3]


def battery(domain_id: int, namespace: str = "", checks: tuple[Any, ...] = CHECKS) -> dict[str, Any]:
    with GraphClient(domain_id=domain_id, namespace=namespace) as client:
        results = run_battery(client, checks)
    return {r.name: r for r in results}


def summary(results: dict[str, Any]) -> str:
    return "\n".join(f"{r.name}: {r.outcome}: {r.reason}" for r in results.values())


def test_the_emulator_stage_passes_every_check(domain_id: int) -> None:
    with InProcessGraph(domain_id, [StageNode, ControllerNode]) as g:
        results = battery(domain_id)
        assert g.node(StageNode).get_parameter("real_time_factor").value == 0.0  # set back after the paced check
        assert g.node(StageNode).fault == ""  # the trip it caused is reset
    assert all(r.outcome == "pass" for r in results.values()), summary(results)
    assert list(results) == [c.name for c in CHECKS]
    assert "point_to_point (snap-limited)" in results["reference"].reason


def test_the_example_stage_passes_every_check(domain_id: int) -> None:
    with realisation(domain_id, "mass_damper_quick", [""]), stage_process(domain_id, "ok"):
        results = battery(domain_id)
    assert all(r.outcome == "pass" for r in results.values()), summary(results)
    assert "point_to_point (snap-limited)" in results["reference"].reason  # the fourth-order reference run whole


def test_the_example_stage_applies_the_feedforward_as_the_emulator_does(ros_context: Any) -> None:
    """``u_ff_n`` of an experiment on the example stage is the emulator's feedforward (``feedforward_force``: the
    core's closed-form reference read at ``t_k + ts_s/2``) with every gain set, ``ff_jerk`` included; its jerk term
    is ``ff_jerk J = 2e-3 * 100 = 0.2`` N on the jerk segments and 0 elsewhere."""
    from ift_ros_msgs.srv import RunExperiment
    from rclpy.parameter import Parameter

    ms = example()
    base = load_scenario("mass_damper_quick").controller
    spec = load_scenario("mass_damper_quick").reference  # the request carries it; the oracle is written out below
    params = dataclasses.replace(base, ff_acc=0.5, ff_vel=0.75, ff_jerk=2e-3, ff_snap=-1e-7)
    overrides = [("autostart", True), ("real_time_factor", 0.0), ("sensor_noise_rms_m", 0.0)]
    stage = ms.MinimalStage(context=ros_context, parameter_overrides=[Parameter(k, value=v) for k, v in overrides])
    try:
        stage.on_realisation(convert.realisation_to_msg(realise(params), version=1))
        req = RunExperiment.Request(experiment_id=1, kind="feedforward", trajectory=convert.reference_to_msg(spec))
        trace, _ = stage.experiment(req)
    finally:
        stage.destroy_node()
    assert trace.status == "ok", trace.message
    t, u_ff = np.asarray(trace.t_s), np.asarray(trace.u_ff_n)
    traj = scan_and_return(
        scan_velocity_m_s=0.1, a_max_m_s2=1.0, j_max_m_s3=100.0, scan_time_s=0.2, dwell_time_s=0.05, lead_time_s=0.02
    )
    np.testing.assert_allclose(u_ff, feedforward_force(params, traj, t), rtol=0.0, atol=1e-12)
    jerk_n = u_ff - feedforward_force(dataclasses.replace(params, ff_jerk=0.0), traj, t)
    np.testing.assert_allclose(np.abs(jerk_n[np.abs(jerk_n) > 0.1]), 0.2, rtol=1e-9)
    assert np.all(np.abs(jerk_n[np.abs(jerk_n) <= 0.1]) < 1e-12)
    assert np.count_nonzero(np.abs(jerk_n) > 0.1) == 8 * 100  # 8 jerk segments of tj = A/J = 10 ms, 100 samples each


def test_every_check_has_a_broken_stage_it_must_catch() -> None:
    assert sorted(c.name for c in CHECKS) == sorted(BROKEN)


@pytest.mark.parametrize("kind", BROKEN)
def test_each_broken_stage_is_caught_by_the_rule_it_breaks(domain_id: int, kind: str) -> None:
    """One broken copy per test (its own domain, under a namespace): the battery of each takes seconds, so the
    copies spread over pytest-xdist's workers; two stages sharing a domain are covered by the command's test."""
    ns = f"/broken_{kind}"
    slow = ("version_wait",)  # waits out the stage's 5 s: run on the copy that breaks it only
    checks = tuple(c for c in CHECKS if c.name not in slow or c.name == kind)
    with realisation(domain_id, "mass_damper_quick", [ns]), stage_process(domain_id, kind, ns):
        results = battery(domain_id, ns, checks)
    caught = results[kind].outcome == "fail"
    if kind == "interfaces":
        others_pass = "run_experiments" in results[kind].reason
    elif kind == "version":  # a stage of 1.0 is not driven: nothing after the check runs
        others_pass = "'1.0'" in results[kind].reason and all(not r.ran for r in list(results.values())[2:])
    else:
        others_pass = all(r.outcome == "pass" for name, r in results.items() if name != kind and r.required)
    assert caught and others_pass and not passed(list(results.values())), f"{kind}:\n{summary(results)}"
    print(f"{kind}: caught: {results[kind].reason}")


def test_the_example_stage_is_tuned_by_the_unchanged_orchestrator_and_tuner(domain_id: int, tmp_path: Path) -> None:
    m, b, k = 2.0, 3.0, 4.0  # the example's plant: feedforward F = (m/k) s^2 + (b/k) s is exact for it
    with (
        stage_process(domain_id, "ok", "", "real_time_factor:=0.0"),
        launched(
            domain_id, "--scenario", "mass_damper_quick", "--nodes", "controller,orchestrator,tuner", "--no-record"
        ),
    ):
        code, result, out = cli_tune(domain_id, "--mode", "feedforward", "--iterations", "5", tmp=tmp_path)
    assert code == 0, out
    assert result["parameter_names"] == ["ff_acc", "ff_vel"]
    print(f"feedforward after 5 iterations: {result['final_parameters']} (m/k, b/k = {m / k}, {b / k})")
    np.testing.assert_allclose(result["final_parameters"], [m / k, b / k], rtol=1e-3)
    costs = [r["cost_e"] for r in result["history"]]
    assert costs[-1] < 1e-3 * costs[0]


def conformance_cli(domain_id: int, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "ift_ros.cli", "conformance", "--domain-id", str(domain_id), *args],
        cwd=REPO,
        env=graph_env(domain_id),
        capture_output=True,
        text=True,
        timeout=300.0,
    )


def test_the_command_exits_0_for_a_conformant_stage_and_1_naming_the_broken_rule(domain_id: int) -> None:
    ns = "/broken_call_id"
    with (
        realisation(domain_id, "mass_damper_quick", ["", ns]),
        stage_process(domain_id, "ok"),
        stage_process(domain_id, "call_id", ns),
    ):
        good = conformance_cli(domain_id)
        bad = conformance_cli(domain_id, "--namespace", ns)
    assert good.returncode == 0, good.stdout + good.stderr
    assert "conformant: every required check passed" in good.stdout
    assert sum(" pass " in line for line in good.stdout.splitlines()) == len(CHECKS)
    assert bad.returncode == 1, bad.stdout + bad.stderr
    row = next(line for line in bad.stdout.splitlines() if line.strip().startswith("call_id"))
    assert " fail " in row and "ran again" in row
    assert "not conformant: call_id failed" in bad.stdout, bad.stdout  # call_id_refusal passes: refusals are kept


def test_a_stage_of_1_0_gets_one_verdict_naming_both_versions(domain_id: int) -> None:
    """The example stage of contract 1.0, built against the 1.0 interface files (``tests/ros/contract_1_0``): the
    ``version`` check fails naming 1.0 and 1.1, and no check after it runs (a 1.0 stage misreads a 1.1 request);
    the command says so in its last line."""
    with realisation(domain_id, "mass_damper_quick", [""]), stage_1_0_process(domain_id):
        results = battery(domain_id)
        cli = conformance_cli(domain_id)
    assert results["interfaces"].outcome == "pass", summary(results)
    version = results["version"]
    assert version.outcome == "fail" and "'1.0' (it declares no contract_version)" in version.reason, summary(results)
    assert f"this caller speaks {CONTRACT_VERSION}" in version.reason, version.reason
    rest = list(results.values())[2:]
    assert rest and all(not r.ran and r.outcome == ("fail" if r.required else "skip") for r in rest), summary(results)
    assert not passed(list(results.values()))
    assert cli.returncode == 1, cli.stdout + cli.stderr
    last = cli.stdout.strip().splitlines()[-1]
    assert last == f"not conformant: version failed ({len(rest)} checks not run)", cli.stdout
    print(f"version: {version.reason}\n{last}")


def test_a_second_stage_written_from_the_page_passes_conformance(domain_id: int) -> None:
    """The delayed stage (``tests/ros/delayed_stage.py``: another plant, a one-sample actuator delay, a disturbance
    force, NaN ``v_m``): every required check passes; of the optional ones only the paced deactivate is skipped
    (it runs unpaced)."""
    with realisation(domain_id, "mass_damper_quick", [""]), stage_process(domain_id, "delayed"):
        results = battery(domain_id)
    assert passed(list(results.values())), summary(results)
    skipped = [r.name for r in results.values() if r.outcome == "skip"]
    assert skipped == ["deactivate"], summary(results)
    assert "the snap-limited one refused" in results["reference"].reason  # third order only, as the page allows


def test_the_second_stage_is_tuned_by_feedforward_and_feedback(domain_id: int, tmp_path: Path) -> None:
    """The delayed stage tuned by the unchanged orchestrator and tuner, nothing copied from the scenario: the
    feedforward comes near its plant's (m, b) = (3, 25) (the delay and the unknown load move the optimum a
    little), and a feedback campaign identifies its FRF and runs to its end."""
    with (
        stage_process(domain_id, "delayed"),
        launched(
            domain_id, "--scenario", "mass_damper_quick", "--nodes", "controller,orchestrator,tuner", "--no-record"
        ),
    ):
        code, ff, out = cli_tune(domain_id, "--mode", "feedforward", "--iterations", "6", tmp=tmp_path)
        assert code == 0, out
        code_fb, fb, out_fb = cli_tune(domain_id, "--mode", "feedback", "--iterations", "2", tmp=tmp_path)
    print(f"feedforward after 6 iterations: {ff['final_parameters']}; feedback: {fb.get('final_parameters')}")
    np.testing.assert_allclose(ff["final_parameters"], [3.0, 25.0], rtol=0.02)
    costs = [r["cost_e"] for r in ff["history"]]
    assert costs[-1] < 1e-2 * costs[0]
    assert code_fb == 0, out_fb
    assert len(fb["history"]) >= 1

"""Autotune through the graph: ``ift-ros tune --mode autotune`` on a modal stage repeats the offline campaign (same
seed, same ids; the crosscheck rule for re-simulated campaigns), places the same notches, applies only controllers
the true plant calls safe (python-control's judge), and its bag re-tunes every decision, the placement's sets
included; a cancel ends it after the call in flight; what autotune cannot take is refused before anything runs."""

from __future__ import annotations

import dataclasses
import json
import signal
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from ift_ros_msgs.msg import TuningProgress
from ift_ros_msgs.srv import Tune
from rcl_interfaces.srv import GetParameters
from rclpy.parameter import parameter_value_to_python
from std_srvs.srv import Trigger

from ift_ros.core.model.modal import parse_modal_stage
from ift_ros.core.scenario import load_scenario, safe_load
from ift_ros.core.study.crosscheck import RESIMULATED_REL_TOLERANCE as RESIMULATED
from ift_ros.core.study.crosscheck import compare
from ift_ros.core.tune.autotune import AUTOTUNE_MODE, feedforward_gains, rho_named, run_autotune
from ift_ros.ros import params
from ift_ros.ros.runtime import STREAM
from ift_ros.ros.tools.bag_campaign import (
    RecordedCampaign,
    RetuneReport,
    controller_rows,
    load_campaign,
    retune,
    retune_campaign,
)
from ift_ros.ros.tools.client import GraphClient, tune_request
from ift_ros.testing.domains import fresh_domain_id
from ift_ros.testing.graphs import LaunchedGraph, cli_tune, launched, start_cli_tune
from ift_ros.testing.judge import judge

pytestmark = pytest.mark.ros

SCENARIO = "modal_stage_noncollocated"
ITERATIONS = 4


@pytest.fixture(scope="module")
def graph(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LaunchedGraph]:
    bags = tmp_path_factory.mktemp("bags")
    with launched(fresh_domain_id(), "--scenario", SCENARIO, "--bags-dir", str(bags)) as g:
        yield g


def _restore_start(domain_id: int) -> None:
    """Put the scenario's safe start back on /controller (an earlier campaign left its tuned set)."""
    from rcl_interfaces.srv import SetParametersAtomically

    start = load_scenario(SCENARIO).controller
    req = SetParametersAtomically.Request(parameters=params.to_parameter_msgs(params.values_of(start)))
    with GraphClient(domain_id=domain_id) as client:
        ans = client.call(SetParametersAtomically, "controller/set_parameters_atomically", req, 10.0)
    assert ans.result.successful, ans.result.reason


@dataclasses.dataclass(frozen=True)
class GraphCampaign:
    """The module's autotune campaign through the graph, from the scenario's start: the CLI's answer, the campaign
    read back from its bag and the bag's retune."""

    res: dict[str, Any]
    recorded: RecordedCampaign
    retuned: RetuneReport


@pytest.fixture(scope="module")
def campaign(graph: LaunchedGraph, tmp_path_factory: pytest.TempPathFactory) -> GraphCampaign:
    """One campaign of ``ITERATIONS`` refinement iterations, which the tests below read (a campaign and its retune
    take most of a minute on a loaded machine)."""
    _restore_start(graph.domain_id)
    args = ("--mode", AUTOTUNE_MODE, "--iterations", str(ITERATIONS))
    code, res, out = cli_tune(graph.domain_id, *args, tmp=tmp_path_factory.mktemp("campaign"), timeout_s=600.0)
    assert code == 0 and res["success"], out
    rc = load_campaign(Path(res["bag_path"]))
    return GraphCampaign(res, rc, retune_campaign(rc))


def test_autotune_through_the_graph_is_the_offline_campaign(campaign: GraphCampaign) -> None:
    sc = load_scenario(SCENARIO)
    stage = parse_modal_stage(safe_load(Path(sc.source).read_text())["plant"])
    res = campaign.res
    assert "FRF: rigid body" in res["message"] and "J_e start" in res["message"], res["message"]
    offline = run_autotune(sc.rig(), dataclasses.replace(sc.campaign, iterations=ITERATIONS))
    names = [  # the feedforward part's gains first: its steps come first
        *feedforward_gains(sc.trajectory),
        "kp",
        "fd_hz",
        "fi_hz",
        "lp_f_hz",
        "lp_zeta",
        *(
            f"notch{i + 1}.{k}"
            for i in range(len(offline.placed.notches))
            for k in ("fz_hz", "fp_hz", "zeta_z", "zeta_p")
        ),
    ]
    assert res["parameter_names"] == names and offline.placed.notches
    hist = res["history"]
    assert len(hist) == len(offline.steps)
    for rec, step in zip(hist, offline.steps, strict=True):
        same = compare(
            [rec["parameters"], rec["parameters_next"]],
            [step.rho, step.rho_next],
            decisions=([rec["accepted"]], [step.accepted]),
            rel_tolerance=RESIMULATED,
        )
        assert same.ok, same.describe()
    assert compare(res["final_parameters"], rho_named(offline.final, tuple(names)), rel_tolerance=RESIMULATED).ok
    assert compare([res["final_cost_e"]], [offline.cost_e_final], rel_tolerance=RESIMULATED).ok
    # every controller the graph applied: the offline campaign's, in order, and safe on the true plant
    rc = campaign.recorded
    assert rc.applied is not None and len(rc.applied) == len(offline.applied)
    (s_graph, v_graph), (s_off, v_off) = controller_rows(rc.applied), controller_rows(list(offline.applied))
    assert compare(v_graph, v_off, decisions=(s_graph, s_off), rel_tolerance=RESIMULATED).ok
    fb = sc.campaign.feedback
    for p in rc.applied:
        verdict = judge(stage, p)
        assert verdict.stable and verdict.max_s_db <= fb.bound.constant_db + fb.epsilon_db, verdict
    again = campaign.retuned
    assert again.reproduces, again.summary()  # within OPTIMISED_REL_TOLERANCE: SLSQP's argument, see crosscheck


def test_the_bag_audit_catches_a_placement_it_did_not_make(campaign: GraphCampaign, tmp_path: Path) -> None:
    """The retune compares the controllers applied, not only the refined vector: a placed low-pass moved by 1e-4
    (not a refined parameter; 100 times the retune's tolerance) is a divergence."""
    res, rc = campaign.res, campaign.recorded
    assert campaign.retuned.reproduces, campaign.retuned.summary()
    assert rc.applied and rc.applied[0].lowpass is not None
    lp = rc.applied[0].lowpass
    moved = dataclasses.replace(rc.applied[0], lowpass=dataclasses.replace(lp, f_hz=lp.f_hz * (1 + 1e-4)))
    tampered = dataclasses.replace(rc, applied=[moved, *rc.applied[1:]])
    report = retune_campaign(tampered)
    assert not report.reproduces and "the controllers applied" in report.agreement.reason, report.summary()
    # `ift-ros report` of the bag: autotune's own account, recomputed from the bag
    from ift_ros.cli import main

    assert main(["report", res["bag_path"], "--out", str(tmp_path / "report")]) == 0
    page = (tmp_path / "report" / "report.html").read_text()
    assert "resonances on the measured FRF" in page and "data:image/png;base64," in page
    data = json.loads((tmp_path / "report" / "autotune.json").read_text())
    assert [n["fz_hz"] for n in data["controllers"]["placed"]["notches"]] == [n.fz_hz for n in rc.applied[0].notches]


def test_an_autotune_campaign_cancels_after_the_call_in_flight(graph: LaunchedGraph, tmp_path: Path) -> None:
    _restore_start(graph.domain_id)
    progress: list[TuningProgress] = []
    with GraphClient(domain_id=graph.domain_id) as client:
        client.node.create_subscription(TuningProgress, "/tuner/progress", progress.append, STREAM)
        proc, out = start_cli_tune(graph.domain_id, "--mode", AUTOTUNE_MODE, "--iterations", "12", tmp=tmp_path)
        try:
            running = lambda: any(p.state == "running" for p in progress)  # noqa: E731
            assert client.spin_until(running, 300.0), "no iteration"
            ans = client.call(Trigger, "tuner/cancel", Trigger.Request(), 10.0)
            assert ans.success, ans.message
            proc.wait(120.0)
        finally:
            if proc.poll() is None:
                proc.send_signal(signal.SIGKILL)
                proc.wait(10.0)
        res = json.loads(out.read_text())
        name = res["parameter_names"][0]  # ff_acc when cancelled in the feedforward part, else kp: both /controller's
        resp = client.call(GetParameters, "controller/get_parameters", GetParameters.Request(names=[name]), 10.0)
        held = parameter_value_to_python(resp.values[0])
    assert not res["success"] and "cancelled after" in res["message"], res["message"]
    assert 1 <= len(res["history"]) < 12 and np.isnan(res["final_cost_e"])
    assert held == res["final_parameters"][0]  # the controller keeps the last set applied: the answer's
    rc = load_campaign(Path(res["bag_path"]))
    assert rc.final_state == "cancelled" and "final" not in {t.kind for t in rc.campaign_traces}
    rt = retune(Path(res["bag_path"]))
    assert rt.reproduces and rt.iterations == len(res["history"]), rt.summary()


@pytest.mark.parametrize(
    ("fields", "name"),
    [
        ({"initial_parameters": [1e6, 20.0, 6.0]}, "initial_parameters"),
        ({"constrained": False}, "constrained"),
    ],
)
def test_what_autotune_cannot_take_is_refused_before_anything_runs(
    graph: LaunchedGraph, fields: dict[str, object], name: str
) -> None:
    with GraphClient(domain_id=graph.domain_id) as client:
        before = client.call(
            GetParameters, "controller/get_parameters", GetParameters.Request(names=list(params.NAMES)), 10.0
        ).values
        ans = client.call(Tune, "tuner/tune", tune_request(mode=AUTOTUNE_MODE, **fields), 30.0)
        after = client.call(
            GetParameters, "controller/get_parameters", GetParameters.Request(names=list(params.NAMES)), 10.0
        ).values
    assert not ans.success and name in ans.message and not ans.history, ans.message
    assert not ans.bag_path  # nothing recorded
    assert [parameter_value_to_python(v) for v in after] == [parameter_value_to_python(v) for v in before]

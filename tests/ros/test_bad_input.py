"""Bad input to every service and every parameter of the graph, as a table (ift_ros/testing/bad_input.py).

Each row is answered ``success: false`` (or a refused parameter) with a message naming the field and its allowed
range; afterwards the graph's state is what it was (parameters, controller version and FRF, stage fault state
and experiment count, tuner experiment ids, recorder idle, no bag written) and every node still answers. Also:
concurrent tune requests (one runs, the others are told busy), and unknown or malformed scenario files (the node
refuses to start, saying why; no code runs from YAML).
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from ift_ros_msgs.srv import IdentifyFrf
from rcl_interfaces.srv import GetParameters, SetParametersAtomically

from ift_ros.errors import ScenarioError
from ift_ros.ros import params
from ift_ros.ros.nodes.controller import ControllerNode
from ift_ros.ros.nodes.orchestrator import OrchestratorNode
from ift_ros.ros.nodes.recorder import RecorderNode
from ift_ros.ros.nodes.stage import StageNode
from ift_ros.ros.nodes.tuner import TunerNode
from ift_ros.ros.settings import tuning_parameters
from ift_ros.testing.bad_input import PARAM_CASES, SERVICE_CASES, parameter, request
from ift_ros.testing.domains import fresh_domain_id
from ift_ros.testing.graphs import LAUNCH, InProcessGraph, concurrent_tunes, full_graph, graph_env, set_params

pytestmark = pytest.mark.ros

NODES = ("stage", "controller", "orchestrator", "tuner", "recorder")
BUSY_BOUND_S = 2.0  # a busy answer (measured 24-29 ms): generous for a loaded machine, far below a campaign


@pytest.fixture(scope="module")
def graph(tmp_path_factory: pytest.TempPathFactory) -> Iterator[InProcessGraph]:
    bags = tmp_path_factory.mktemp("bags")
    (bags / "taken").mkdir()
    (bags / "taken" / "x").write_text("occupied")
    g = full_graph(fresh_domain_id(), bags, {"controller_timeout_s": 0.5})
    try:
        resp = g.call(IdentifyFrf, "orchestrator/identify_frf", IdentifyFrf.Request(experiment_id=1), 60.0)
        assert resp.success, resp.message  # the controller's safety gate is active from here on
        yield g
    finally:
        g.close()


def snapshot(g: InProcessGraph) -> dict[str, Any]:
    """Everything a refused request must leave as it was."""
    out: dict[str, Any] = {}
    for node in g.nodes:
        names = node.list_parameters([], 0).names
        out[node.get_name()] = {n: node.get_parameter(n).value for n in names}
    c, s, t, r = (g.node(k) for k in (ControllerNode, StageNode, TunerNode, RecorderNode))
    out["controller_state"] = (c.version, c.controller, c.frf.experiment_id if c.frf is not None else None)
    out["stage_state"] = (s.version, s.fault, s.testbed.experiments_run)
    out["tuner_state"] = (t.next_experiment_id, len(t.rig.experiment_ids))
    bags = Path(r.get_parameter("bags_dir").value)
    out["recorder_state"] = (r._writer is None, sorted(p.name for p in bags.iterdir()))
    return out


def assert_all_alive(g: InProcessGraph) -> None:
    """Every node of the graph answers a service call; the executor still runs."""
    assert g._thread.is_alive(), "the executor thread died"
    for name in NODES:
        resp = g.call(GetParameters, f"{name}/get_parameters", GetParameters.Request(names=["use_sim_time"]), 5.0)
        assert len(resp.values) == 1, name


# -- services -----------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("srv", "name", "fields", "expect"), [c[1:] for c in SERVICE_CASES], ids=[c[0] for c in SERVICE_CASES]
)
def test_bad_request_is_refused_and_changes_nothing(
    graph: InProcessGraph, srv: Any, name: str, fields: dict[str, Any], expect: tuple[str, ...]
) -> None:
    before = snapshot(graph)
    resp = graph.call(srv, name, request(srv, fields), 30.0)
    assert not resp.success
    for text in expect:
        assert text in resp.message, resp.message
    assert snapshot(graph) == before
    assert_all_alive(graph)


# -- parameters ---------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(("node", "values", "expect"), [c[1:] for c in PARAM_CASES], ids=[c[0] for c in PARAM_CASES])
def test_bad_parameter_is_refused_and_changes_nothing(
    graph: InProcessGraph, node: str, values: dict[str, Any], expect: tuple[str, ...]
) -> None:
    before = snapshot(graph)
    if len(values) == 1:
        results = set_params(graph, node, **values)
    else:  # several at once: atomically, all or nothing
        req = SetParametersAtomically.Request(
            parameters=[parameter(k, v).to_parameter_msg() for k, v in values.items()]
        )
        results = [graph.call(SetParametersAtomically, f"{node}/set_parameters_atomically", req).result]
    assert not any(r.successful for r in results)
    reason = " ".join(r.reason for r in results)
    for text in expect:
        assert text in reason, reason
    assert snapshot(graph) == before
    assert_all_alive(graph)


def test_every_parameter_of_every_node_is_in_the_table(graph: InProcessGraph) -> None:
    """The table covers every settable parameter the graph declares (rclpy's own ones aside)."""
    covered = {name for _, _, values, _ in PARAM_CASES for name in values}
    covered |= {"notch_fz_hz", "notch_zeta_z", "notch_fp_hz", "notch_zeta_p"}  # refused as a group (lengths)
    covered |= {"ripple_kc", "ripple_w0_rad_per_m", "ripple_gamma0", "ripple_gamma1"}  # ignored unless enabled
    covered |= {"safety.enforce", "safety.check_bound", "record", "autostart"}  # bools: any value is valid
    covered |= {"exclude", "quiet_s", "quiet_timeout_s", "discovery_period_s"}  # recorder tuning
    # every tuning.* set is checked by resolving the campaign settings it makes (the tuner cases above), every
    # campaign.* one by the claim rule (campaign-bound-without-a-claim)
    covered |= {p.name for p in tuning_parameters()} | set(params.CAMPAIGN_BOUND_NAMES)
    rclpy_own = {"use_sim_time", "start_type_description_service"}
    declared = {n for node in graph.nodes for n in node.list_parameters([], 0).names} - rclpy_own
    assert declared - covered == set()
    assert set(params.NAMES) <= covered


# -- concurrency --------------------------------------------------------------------------------------------------
def test_concurrent_tune_requests_exactly_one_runs(graph: InProcessGraph) -> None:
    """Five clients ask at once: one campaign runs, four are answered busy at once (docs/faults.md: within tens of
    ms), before the campaign ends; the graph stays responsive."""
    answers = concurrent_tunes(graph, 5)
    assert len(answers) == 5
    ok = [(t, r) for t, r in answers if r.success]
    busy = [(t, r) for t, r in answers if not r.success]
    assert len(ok) == 1, [r.message for _, r in answers]
    assert all(r.message.startswith("busy: campaign") for _, r in busy), [r.message for _, r in busy]
    (campaign_s, _) = ok[0]
    busy_s = sorted(t for t, _ in busy)
    busy_ms = ", ".join(f"{1e3 * t:.1f}" for t in busy_s)
    print(f"busy answers after {busy_ms} ms; the campaign's after {campaign_s:.2f} s")
    assert max(busy_s) < min(BUSY_BOUND_S, campaign_s), (busy_s, campaign_s)  # at once, not queued behind it
    assert_all_alive(graph)


# -- scenario files -----------------------------------------------------------------------------------------------
MALFORMED = {
    "unknown-file": None,
    "not-yaml": "plant: [unclosed\n",
    "not-a-mapping": "- just\n- a list\n",
    "python-tag": "!!python/object/apply:os.system ['touch {marker}']\n",
    "unknown-key": "name: x\nplant: {type: mass_damper, k: 1, m: 1, b: 1}\ncontroller: {}\ntrajectory: {}\nbogus: 1\n",
}


@pytest.mark.parametrize("kind", list(MALFORMED))
@pytest.mark.parametrize("cls", [StageNode, ControllerNode, OrchestratorNode, TunerNode])
def test_a_bad_scenario_file_is_refused_at_start(ros_context: Any, tmp_path: Path, kind: str, cls: type) -> None:
    marker = tmp_path / "pwned"
    path = tmp_path / "missing.yaml"
    text = MALFORMED[kind]
    if text is not None:
        path = tmp_path / f"{kind}.yaml"
        path.write_text(text.replace("{marker}", str(marker)))
    from rclpy.parameter import Parameter

    with pytest.raises(ScenarioError, match=str(path).replace(".", r"\.")):
        cls(context=ros_context, parameter_overrides=[Parameter("scenario", value=str(path))])
    assert not marker.exists()  # no code ran from the YAML


def test_a_node_process_with_a_bad_scenario_exits_2_saying_why(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "ift_ros.ros.nodes.stage", "--ros-args", "-p", f"scenario:={tmp_path}/nope.yaml"],
        env=graph_env(fresh_domain_id()),
        capture_output=True,
        text=True,
        timeout=60.0,
    )
    assert proc.returncode == 2
    out = proc.stdout + proc.stderr
    assert "cannot start" in out and "no such scenario file" in out and "Traceback" not in out


def test_the_launcher_reports_a_bad_scenario_and_exits_1(tmp_path: Path) -> None:
    dom = fresh_domain_id()
    proc = subprocess.run(
        [
            sys.executable,
            str(LAUNCH),
            "--domain-id",
            str(dom),
            "--scenario",
            str(tmp_path / "nope.yaml"),
            "--no-record",
        ],
        env=graph_env(dom),
        capture_output=True,
        text=True,
        timeout=60.0,
    )
    out = proc.stdout + proc.stderr
    assert proc.returncode == 1 and "start failed" in out and "no such scenario file" in out, out
    assert "stopped cleanly" in out

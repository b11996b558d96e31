"""The orchestrator reads the contract version a stage states (``contract_version``) before the experiments of every
request: it refuses a stage of another major version and a stage of 1.0 (one that states none), naming both
versions. The 1.0 stage here is the real thing: the example stage of contract 1.0 built against the 1.0 interface
files (:mod:`tests.ros.contract_1_0`), whose misreading of a 1.1 request is shown first."""

from __future__ import annotations

from pathlib import Path

import pytest
from ift_ros_msgs.msg import Trace
from ift_ros_msgs.srv import RunExperiment
from std_msgs.msg import String

from ift_ros.core.model.reference import ReferenceSpec
from ift_ros.ros import convert
from ift_ros.ros.contract import CONTRACT_VERSION
from ift_ros.ros.runtime import ALIVE, TRACES
from ift_ros.ros.tools.client import GraphClient
from ift_ros.testing.graphs import cli_tune, launched
from tests.ros.stages import realisation, stage_1_0_process, stage_process

pytestmark = pytest.mark.ros

SCAN = ReferenceSpec("scan_and_return", 0.1, 1.0, 100.0, 0.2, lead_time_s=0.02, dwell_time_s=0.05)
"""``mass_damper_quick``'s reference, which the 1.0 stage runs as its own."""


def _beating(client: GraphClient) -> None:
    beats: list[String] = []
    client.node.create_subscription(String, "stage/alive", beats.append, ALIVE)
    assert client.spin_until(lambda: bool(beats), 60.0), "the stage process does not beat"


def _experiment(domain_id: int, experiment_id: int) -> RunExperiment.Response:
    """A nominal experiment through ``/orchestrator``, once the stage process beats."""
    with GraphClient(domain_id=domain_id) as client:
        _beating(client)
        req = RunExperiment.Request(experiment_id=experiment_id, kind="nominal", duration_s=0.05)
        return client.call(RunExperiment, "orchestrator/run_experiment", req, 60.0, discovery_timeout_s=20.0)


def test_a_stage_of_another_major_version_or_stating_none_is_refused(domain_id: int) -> None:
    with launched(domain_id, "--scenario", "mass_damper_quick", "--nodes", "controller,orchestrator", "--no-record"):
        with stage_process(domain_id, "ok", "", "contract_version:='2.0'"):
            other_major = _experiment(domain_id, 1)
        with stage_process(domain_id, "version"):  # the 1.1 example declaring no contract_version: a 1.0 stage
            unstated = _experiment(domain_id, 2)
        with stage_process(domain_id, "ok"):
            driven = _experiment(domain_id, 3)
    for refused, theirs in ((other_major, "'2.0'"), (unstated, "'1.0'")):
        assert not refused.success, refused.message
        assert theirs in refused.message and f"speaks {CONTRACT_VERSION}" in refused.message, refused.message
        assert len(refused.trace.t_s) == 0
        print(f"refused: {refused.message}")
    assert "declares no contract_version" in unstated.message, unstated.message
    assert "1.0 interface files" in unstated.message, unstated.message
    assert driven.success, driven.message
    assert len(driven.trace.t_s) == 501


def test_a_stage_of_1_0_misreads_a_1_1_request(domain_id: int) -> None:
    """Why a 1.0 stage is not driven: it reads the request's ``trajectory.type`` as its ``call_id``, so a second
    request with another ``call_id`` and another experiment id gets the first one's answer again."""
    with (
        realisation(domain_id, "mass_damper_quick", [""]),
        stage_1_0_process(domain_id, "real_time_factor:=0.0"),
        GraphClient(domain_id=domain_id) as client,
    ):
        _beating(client)
        answers = []
        for experiment_id, call_id in ((11, "first"), (12, "second")):
            req = RunExperiment.Request(
                experiment_id=experiment_id,
                kind="nominal",
                duration_s=0.01,
                trajectory=convert.reference_to_msg(SCAN),
                call_id=call_id,
            )
            answers.append(client.call(RunExperiment, "stage/run_experiment", req, 60.0, discovery_timeout_s=20.0))
    assert answers[0].success, answers[0].message
    assert answers[0].trace.experiment_id == 11
    assert answers[1].trace.experiment_id == 11, "the 1.0 stage ran the second request: it read its call_id"
    print(f"second request (experiment 12, call_id 'second') answered with experiment {answers[1].trace.experiment_id}")


def test_a_stage_of_1_0_is_refused_by_the_orchestrator_and_the_tuner_naming_both_versions(
    domain_id: int, tmp_path: Path
) -> None:
    with (
        launched(
            domain_id, "--scenario", "mass_damper_quick", "--nodes", "controller,orchestrator,tuner", "--no-record"
        ),
        stage_1_0_process(domain_id, "real_time_factor:=0.0"),
        GraphClient(domain_id=domain_id) as client,
    ):
        traces: list[Trace] = []
        client.node.create_subscription(Trace, "stage/trace", traces.append, TRACES)
        _beating(client)
        req = RunExperiment.Request(experiment_id=1, kind="nominal")
        refused = client.call(RunExperiment, "orchestrator/run_experiment", req, 60.0, discovery_timeout_s=20.0)
        code, _, out = cli_tune(domain_id, "--mode", "feedforward", "--iterations", "2", tmp=tmp_path)
        client.spin_until(lambda: bool(traces), 1.0)  # any trace the stage published meanwhile
    print(f"orchestrator: {refused.message}\ntuner: {out.strip().splitlines()[-1]}")
    for message in (refused.message, out):
        assert "stage contract '1.0' (it declares no contract_version)" in message, message
        assert f"this caller speaks {CONTRACT_VERSION}" in message, message
    assert not refused.success and len(refused.trace.t_s) == 0
    assert code != 0, out
    assert traces == [], "the 1.0 stage ran an experiment"

"""The orchestrator reads the contract version a stage states (``contract_version``) before its first experiment
on that stage instance: it refuses a stage of another major version, naming both versions, and drives a stage that
states none (contract 1.0)."""

from __future__ import annotations

import pytest
from ift_ros_msgs.srv import RunExperiment
from std_msgs.msg import String

from ift_ros.ros.contract import CONTRACT_VERSION
from ift_ros.ros.runtime import ALIVE
from ift_ros.ros.tools.client import GraphClient
from ift_ros.testing.graphs import launched
from tests.ros.stages import stage_process

pytestmark = pytest.mark.ros


def _experiment(domain_id: int, experiment_id: int) -> RunExperiment.Response:
    """A nominal experiment through ``/orchestrator``, once the stage process beats."""
    with GraphClient(domain_id=domain_id) as client:
        beats: list[String] = []
        client.node.create_subscription(String, "stage/alive", beats.append, ALIVE)
        assert client.spin_until(lambda: bool(beats), 60.0), "the stage process does not beat"
        req = RunExperiment.Request(experiment_id=experiment_id, kind="nominal", duration_s=0.05)
        return client.call(RunExperiment, "orchestrator/run_experiment", req, 60.0, discovery_timeout_s=20.0)


def test_a_stage_of_another_major_version_is_refused_and_a_1_0_stage_is_driven(domain_id: int) -> None:
    with launched(domain_id, "--scenario", "mass_damper_quick", "--nodes", "controller,orchestrator", "--no-record"):
        with stage_process(domain_id, "ok", "", "contract_version:='2.0'"):
            refused = _experiment(domain_id, 1)
        with stage_process(domain_id, "version"):  # declares no contract_version: a 1.0 stage
            driven = _experiment(domain_id, 2)
    assert not refused.success, refused.message
    assert "'2.0'" in refused.message and CONTRACT_VERSION in refused.message, refused.message
    assert len(refused.trace.t_s) == 0
    print(f"refused: {refused.message}")
    assert driven.success, driven.message
    assert len(driven.trace.t_s) == 501

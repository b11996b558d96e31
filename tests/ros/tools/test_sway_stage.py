"""The second stage under a 3 Hz load sway (``tests/ros/delayed_stage.py``'s ``SwayStage``) through the graph: the
scenario's controller, which on this plant peaks at max|S| 17 dB (over S_b + epsilon = 10 dB), is refused on the
FRF's first points with what a user does; the loop a user sets instead (the scenario's shape at this plant's mass)
passes the gate on the FRF with the sway's line taken out, and a feedback campaign runs on it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from ift_ros_msgs.msg import Frf
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters

from ift_ros.ros.runtime import LATCHED
from ift_ros.ros.tools.client import GraphClient
from ift_ros.testing.graphs import cli_tune, launched
from tests.ros.delayed_stage import SOUND_KP
from tests.ros.stages import stage_process

pytestmark = pytest.mark.ros


def test_the_sway_stage_is_refused_from_the_scenario_s_loop_and_tuned_from_a_sound_one(
    domain_id: int, tmp_path: Path
) -> None:
    with (
        stage_process(domain_id, "sway"),
        launched(
            domain_id, "--scenario", "mass_damper_quick", "--nodes", "controller,orchestrator,tuner", "--no-record"
        ),
    ):
        code_bad, _, out_bad = cli_tune(domain_id, "--mode", "feedback", "--iterations", "2", tmp=tmp_path)
        with GraphClient(domain_id=domain_id) as client:
            frfs: list[Frf] = []
            client.node.create_subscription(Frf, "orchestrator/frf", frfs.append, LATCHED)
            assert client.spin_until(lambda: bool(frfs), 20.0), "no FRF latched"
            value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=SOUND_KP)
            req = SetParameters.Request(parameters=[Parameter(name="kp", value=value)])
            set_kp = client.call(SetParameters, "controller/set_parameters", req, 30.0)
        code, fb, out = cli_tune(domain_id, "--mode", "feedback", "--iterations", "2", tmp=tmp_path)
    print(f"scenario's loop: {out_bad.strip().splitlines()[-1]}")
    assert code_bad != 0
    assert "the FRF's first points cannot certify the loop" in out_bad and "frf.resolution_hz" in out_bad, out_bad
    assert "disturbance lines removed at 3 Hz" in frfs[-1].method, frfs[-1].method
    assert set_kp.results[0].successful, set_kp.results[0].reason
    assert code == 0, out
    print(f"sound loop: {len(fb['history'])} iterations, {fb['final_parameters']}")
    assert len(fb["history"]) >= 1
    assert np.all(np.isfinite(fb["final_parameters"]))

"""A campaign asked for while the graph comes up: the client waits for the stage to be active (within ``--wait``),
and the tuner refuses a campaign on a stage that is not, before it claims the controller or opens a bag."""

from __future__ import annotations

import threading
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros

from ift_ros_msgs.srv import Tune  # noqa: E402
from lifecycle_msgs.srv import GetState  # noqa: E402
from rcl_interfaces.srv import GetParameters  # noqa: E402

from ift_ros.ros import params  # noqa: E402
from ift_ros.ros.errors import GraphError  # noqa: E402
from ift_ros.ros.tools.client import GraphClient, tune_request  # noqa: E402
from ift_ros.testing.graphs import cli_tune, full_graph, launched  # noqa: E402
from tests.ros.nodes.test_stage_lifecycle import lifecycle_get, lifecycle_set  # noqa: E402


def test_tune_at_once_after_launch_waits_for_the_stage(domain_id: int, tmp_path: Path) -> None:
    """``launch.py --scenario mass_damper &`` then at once ``ift-ros tune --mode feedforward --iterations 2``."""
    with launched(domain_id, "--scenario", "mass_damper", wait_ready=False) as g:
        code, result, out = cli_tune(
            domain_id, "--mode", "feedforward", "--iterations", "2", "--wait", "60", tmp=tmp_path
        )
        g.wait_ready()
        assert code == 0, f"{out}\n{g.text}"
        assert result["state"] == "done" and len(result["history"]) == 2, result
        assert "not active" not in out


def test_a_campaign_on_an_inactive_stage_is_refused_before_anything_is_claimed(domain_id: int, tmp_path: Path) -> None:
    with full_graph(domain_id, tmp_path, {"scenario": "mass_damper"}) as g:
        assert lifecycle_set(g, "deactivate") and lifecycle_get(g) == "inactive"
        resp = g.call(Tune, "tuner/tune", tune_request(mode="feedforward", iterations=1), 60.0)
        assert not resp.success
        assert "/stage is inactive, not active" in resp.message and "nothing was claimed" in resp.message, resp.message
        assert resp.bag_path == "" and not len(resp.history)
        ans = g.call(GetParameters, "controller/get_parameters", GetParameters.Request(names=[params.CAMPAIGN_ID]))
        assert ans.values[0].string_value == ""  # the controller was never claimed
        with GraphClient(domain_id=domain_id) as client:
            assert client.call(GetState, "stage/get_state", GetState.Request(), 10.0).current_state.label == "inactive"
            with pytest.raises(GraphError, match=r"inactive, not active, after 0\.3 s"):
                client.wait_for_stage(0.3)
            waited: list[float] = []
            waiter = threading.Thread(target=lambda: waited.append(client.wait_for_stage(30.0)))
            waiter.start()
            assert lifecycle_set(g, "activate")
            waiter.join(35.0)
            assert waited and waited[0] < 30.0
        resp = g.call(Tune, "tuner/tune", tune_request(mode="feedforward", iterations=1), 120.0)
        assert resp.success, resp.message

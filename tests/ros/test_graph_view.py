"""The live view through a real Foxglove protocol client (``@foxglove/ws-protocol``, driven by node): connected to
``scripts/launch.py --view`` during a campaign, it is advertised every viewed topic with its ROS 2 schema, decodes
every message it gets with that schema, and receives the campaign's J_e series; a second client that never reads
and a third that leaves after the first iteration change nothing in the campaign."""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

import pytest

from ift_ros.core.scenario import load_scenario
from ift_ros.core.study.crosscheck import RESIMULATED_REL_TOLERANCE as RESIMULATED
from ift_ros.core.study.crosscheck import compare
from ift_ros.core.tune.campaign import run_campaign
from ift_ros.ros.view import channel_topics
from tests.ros.graphs import launched, start_cli_tune
from tests.ros.view_client import ViewClient, client_missing

pytestmark = [
    pytest.mark.ros,
    pytest.mark.slow,
    pytest.mark.skipif(bool(client_missing()), reason=client_missing() or "client present"),
]

NOT_IN_A_FEEDFORWARD_CAMPAIGN = {"/orchestrator/frf"}
"""Topics a feedforward campaign publishes nothing on (it identifies no FRF)."""


def test_a_foxglove_client_decodes_every_channel_and_gets_the_campaigns_costs(domain_id: int, tmp_path: Path) -> None:
    with launched(domain_id, "--scenario", "mass_damper_quick", "--single-process", "--view", "0") as g:
        line = g.wait_for_line("viewer: serving", 30.0)
        m = re.search(r"ws://127\.0\.0\.1:\d+", line)
        assert m, "the viewer did not say where it serves:\n" + "\n".join(g.lines[-20:])
        stalled = ViewClient(m.group(0), tmp_path / "stalled.json", stall=True)
        client = ViewClient(m.group(0), tmp_path / "client.json")
        leaver = ViewClient(m.group(0), tmp_path / "leaver.json")
        cli, result = start_cli_tune(domain_id, "--mode", "feedforward", "--iterations", "2", tmp=tmp_path)
        assert leaver.wait_for_line("progress running", 60.0), "\n".join(leaver.lines)
        leaver.stop()
        out, _ = cli.communicate(timeout=120)
        assert cli.returncode == 0, out
        res = json.loads(result.read_text())
        assert client.wait_for_line("progress done", 30.0), "\n".join(client.lines[-10:])
        seen = client.stop()
        stalled.stop()
        assert "died" not in g.text.split("viewer: serving", 1)[1]
    topics = seen["topics"]
    assert sorted(topics) == sorted(channel_topics("/"))
    for name, t in topics.items():
        assert (t["schemaEncoding"], t["encoding"], t["errors"]) == ("ros2msg", "cdr", []), name
        assert t["decoded"] == t["received"], name
        assert t["received"] > 0 or name in NOT_IN_A_FEEDFORWARD_CAMPAIGN, name
    running = [p for p in seen["progress"] if p["state"] == "running"]
    assert [p["iteration"] for p in running] == [0, 1]
    assert [p["cost_e"] for p in running] == [h["cost_e"] for h in res["history"]]  # bit for bit
    assert [p["accepted"] for p in running] == [h["accepted"] for h in res["history"]]
    sc = load_scenario("mass_damper_quick")  # the stalled client changed nothing: the campaign is the offline one
    offline = run_campaign(sc.rig(), dataclasses.replace(sc.campaign, iterations=2))
    assert compare([p["cost_e"] for p in running], [r.cost_e for r in offline.steps], rel_tolerance=RESIMULATED).ok

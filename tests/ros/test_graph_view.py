"""The live view through a real Foxglove protocol client (``@foxglove/ws-protocol``, driven by node): connected to
``scripts/launch.py --view`` during a campaign, it is advertised every viewed topic with its ROS 2 schema, decodes
every message it gets with that schema, and receives the campaign's J_e series; a second client that never reads
and a third that leaves after the first iteration change nothing in the campaign; the campaign's bag decodes the
same way on every topic the layout reads."""

from __future__ import annotations

import base64
import dataclasses
import json
import re
import subprocess
from pathlib import Path
from typing import Any

import pytest

from ift_ros.bag.reader import scan_bag
from ift_ros.core.scenario import load_scenario
from ift_ros.core.study.crosscheck import RESIMULATED_REL_TOLERANCE as RESIMULATED
from ift_ros.core.study.crosscheck import compare
from ift_ros.core.tune.campaign import run_campaign
from ift_ros.ros.view import channel_topics
from ift_ros.ros.view_layout import layout_json
from ift_ros.testing.graphs import launched, start_cli_tune
from ift_ros.testing.view_client import CLIENT_DIR, ViewClient, client_missing

pytestmark = [
    pytest.mark.ros,
    pytest.mark.slow,
    pytest.mark.skipif(bool(client_missing()), reason=client_missing() or "client present"),
]

NOT_IN_A_FEEDFORWARD_CAMPAIGN = {"/orchestrator/frf", "/tuner/sensitivity"}
"""Topics a feedforward campaign publishes nothing on (it identifies no FRF and gates no loop)."""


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
    check_the_bag_opens_in_the_layout(Path(res["bag_path"]), running, tmp_path)


def check_the_bag_opens_in_the_layout(bag: Path, live: list[dict[str, Any]], tmp: Path) -> None:
    """The campaign's bag, decoded as Foxglove decodes a bag (its own schema texts): every topic of the layout that
    the bag records decodes, and its J_e series is the one the live client received."""
    scan = scan_bag(bag)
    layout = layout_json()
    read = {t for t in scan.topics if f'"{t}' in layout}
    assert {"/stage/trace", "/tuner/progress", "/controller/params", "/tuner/campaign"} <= read
    messages = [
        {"topic": m.topic, "schema": scan.schemas[m.msgtype], "data_b64": base64.b64encode(m.data).decode()}
        for m in scan.messages
        if m.topic in read
    ]
    (tmp / "bag.json").write_text(json.dumps(messages))
    proc = subprocess.run(
        ["node", str(CLIENT_DIR / "decode.mjs"), str(tmp / "bag.json")],
        cwd=CLIENT_DIR,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout)
    for topic in read:
        assert got["topics"][topic]["errors"] == [] and got["topics"][topic]["decoded"] == scan.count(topic), topic
    assert [p for p in got["progress"] if p["state"] == "running"] == [
        {k: p[k] for k in ("iteration", "cost_e", "accepted", "state")} for p in live
    ]

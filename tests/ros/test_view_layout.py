"""The shipped Foxglove layout: what ``scripts/view_layout.py`` writes, and every panel reads a topic the view
serves."""

from __future__ import annotations

import json
import re
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.model.controllers import realise
from ift_ros.core.records import campaign_to_dict, to_yaml
from ift_ros.core.scenario import load_scenario
from ift_ros.core.tune.ift import sensitivity_db
from ift_ros.ros.view import channel_topics
from ift_ros.ros.view_layout import LAYOUT_PATH, SENSITIVITY_TOPIC, layout_json, sensitivity_script
from ift_ros.testing.view_client import CLIENT_DIR, client_missing

PATH_KEYS = ("value", "topicToRender", "topicPath")
"""The layout keys that hold a topic or a message path (``/topic{filter}.field[:]``)."""


def panel_topics(node: Any, key: str = "") -> set[str]:
    """The topic part of every message path and topic in a layout (before ``{`` or ``.``)."""
    if isinstance(node, dict):
        return set().union(*(panel_topics(v, k) for k, v in node.items()))
    if isinstance(node, list):
        return set().union(*(panel_topics(v, key) for v in node))
    if isinstance(node, str) and key in PATH_KEYS and node.startswith("/"):
        return {node.split("{", 1)[0].split(".", 1)[0]}
    return set()


def panels(node: Any) -> list[dict[str, Any]]:
    if isinstance(node, dict):
        here = [node] if node.get("type") == "panel" else []
        return here + [p for v in node.values() for p in panels(v)]
    if isinstance(node, list):
        return [p for v in node for p in panels(v)]
    return []


def test_the_shipped_layout_is_the_one_the_script_writes() -> None:
    assert LAYOUT_PATH.read_text() == layout_json(), "run scripts/view_layout.py"


@pytest.mark.parametrize("namespace", ["/", "/lab/x"])
def test_every_panel_reads_a_channel_the_view_advertises(namespace: str) -> None:
    layout = json.loads(layout_json(namespace))
    for panel in panels(layout):
        read = panel_topics(panel)
        assert read, f"panel {panel.get('title', panel['panelType'])} names no topic"
        assert read <= {*channel_topics(namespace), *script_outputs(layout)}, panel.get("title", panel["panelType"])


def test_the_layout_has_the_campaign_panels() -> None:
    layout = json.loads(LAYOUT_PATH.read_text())
    kinds = [p["panelType"] for p in panels(layout)]
    assert kinds.count("Plot") >= 8 and "DiagnosticsSummary" in kinds
    read = panel_topics(layout)
    assert {"/stage/trace", "/tuner/progress", "/orchestrator/frf", "/controller/params", "/diagnostics"} <= read


def script_outputs(layout: dict[str, Any]) -> dict[str, list[str]]:
    """Each user script's output topic -> its inputs, read from its source as Foxglove reads it."""
    out = {}
    for script in (layout.get("userScripts") or {}).values():
        src = script["sourceCode"]
        output = re.search(r'^export const output = "([^"]+)";$', src, re.MULTILINE)
        inputs = re.search(r"^export const inputs = \[(.*)\];$", src, re.MULTILINE)
        assert output and inputs, script["name"]
        out[output.group(1)] = json.loads(f"[{inputs.group(1)}]")
    return out


@pytest.mark.parametrize("namespace", ["/", "/lab/x"])
def test_a_user_script_reads_channels_the_view_advertises(namespace: str) -> None:
    scripts = script_outputs(json.loads(layout_json(namespace)))
    assert scripts
    for inputs in scripts.values():
        assert set(inputs) <= set(channel_topics(namespace))


def _run_script(events: list[dict[str, Any]], tmp_path: Path) -> dict[str, Any]:
    (tmp_path / "events.json").write_text(json.dumps(events))
    (tmp_path / "script.ts").write_text(sensitivity_script())
    proc = subprocess.run(
        ["node", str(CLIENT_DIR / "run_script.mjs"), str(tmp_path / "script.ts"), str(tmp_path / "events.json")],
        cwd=CLIENT_DIR,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    result: dict[str, Any] = json.loads(proc.stdout)
    return result


@pytest.mark.skipif(bool(client_missing()), reason=client_missing() or "client present")
def test_the_script_computes_the_cores_sensitivity_and_the_bound(tmp_path: Path) -> None:
    """Its |S| against ``core.tune.ift.sensitivity_db`` of the wafer stage's controller on an FRF of a mass with a
    resonance, its |P| against NumPy, its S_b against the scenario's bound."""
    sc = load_scenario("wafer_stage")
    f_hz = np.geomspace(1.0, 4000.0, 300)
    s = 2j * np.pi * f_hz
    plant = 1.0 / (20.0 * s**2) * (1.0 + 0.5 * (2 * np.pi * 700.0) ** 2 / (s**2 + 80.0 * s + (2 * np.pi * 700.0) ** 2))
    frf = FrequencyResponse(f_hz, plant, np.ones_like(f_hz))
    real = realise(sc.controller)
    settings = to_yaml({**campaign_to_dict(sc.campaign), "controller": {}, "sources": {}})
    events = [
        {"topic": "/tuner/campaign", "message": {"settings_yaml": settings}},
        {"topic": "/orchestrator/frf", "message": {"f_hz": list(f_hz), "re": list(plant.real), "im": list(plant.imag)}},
        {
            "topic": "/controller/realisation",
            "message": {"ts_s": real.ts_s, "sos": list(real.sos.ravel()), "version": 3},
        },
    ]
    got = _run_script(events, tmp_path)
    assert got["output"] == SENSITIVITY_TOPIC
    last = got["last"]
    np.testing.assert_allclose(last["f_hz"], f_hz, rtol=0, atol=0)
    np.testing.assert_allclose(last["s_db"], sensitivity_db(sc.controller, frf), rtol=0, atol=1e-9)
    np.testing.assert_allclose(last["plant_db"], 20 * np.log10(np.abs(plant)), rtol=0, atol=1e-9)
    assert last["sb_db"] == [sc.campaign.feedback.bound.sb_db] * len(f_hz) and last["controller_version"] == 3

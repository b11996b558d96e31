"""The shipped Foxglove layout: what ``scripts/view_layout.py`` writes, and every panel reads a topic the view
serves."""

from __future__ import annotations

import json
from typing import Any

import pytest

from ift_ros.ros.view import channel_topics
from ift_ros.ros.view_layout import LAYOUT_PATH, layout_json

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
        assert read <= set(channel_topics(namespace)), panel.get("title", panel["panelType"])


def test_the_layout_has_the_campaign_panels() -> None:
    layout = json.loads(LAYOUT_PATH.read_text())
    kinds = [p["panelType"] for p in panels(layout)]
    assert kinds.count("Plot") >= 8 and "DiagnosticsSummary" in kinds
    read = panel_topics(layout)
    assert {"/stage/trace", "/tuner/progress", "/orchestrator/frf", "/controller/params", "/diagnostics"} <= read

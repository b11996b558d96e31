"""``ift-ros bag info``: a human summary like ``ros2 bag info`` (and ``--json`` for scripts), from the shipped
example bag and from a bag whose writer died."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from ift_ros.bag.reader import scan_bag

pytestmark = pytest.mark.ros

EXAMPLE = Path(__file__).resolve().parents[3] / "bags" / "example_feedforward"


def _info(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "ift_ros.cli", "bag", "info", *args], capture_output=True, text=True, timeout=60
    )


def test_the_summary_names_the_bag_and_every_topic() -> None:
    out = _info(str(EXAMPLE))
    assert out.returncode == 0, out.stderr
    scan = scan_bag(EXAMPLE)
    text = out.stdout
    for label in ("Files:", "Bag size:", "Storage id:     mcap", "Duration:", "Start:", "End:", "Complete:       yes"):
        assert label in text, text
    assert f"Messages:       {len(scan.messages)}" in text
    for topic, (msgtype, _, _) in scan.topics.items():
        (line,) = [ln for ln in text.splitlines() if ln.split() and ln.split()[0] == topic]
        assert msgtype in line and f" {scan.count(topic)} " in f"{line} " and "cdr" in line, line


def test_json_for_scripts_matches_the_scan() -> None:
    out = _info("--json", str(EXAMPLE))
    info = json.loads(out.stdout)
    scan = scan_bag(EXAMPLE)
    assert info["complete"] and info["messages"] == len(scan.messages) and info["storage"] == "mcap"
    assert {t: v["count"] for t, v in info["topics"].items()} == {t: scan.count(t) for t in scan.topics}
    assert info["duration_s"] == pytest.approx((info["end_ns"] - info["start_ns"]) / 1e9)


def test_an_incomplete_bag_says_what_is_missing(tmp_path: Path) -> None:
    bag = tmp_path / "cut"
    shutil.copytree(EXAMPLE, bag)
    mcap = next(bag.glob("*.mcap"))
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])  # a writer that died mid-file
    out = _info(str(bag))
    assert out.returncode == 1
    assert "Complete:       no:" in out.stdout and "ift-ros bag repair" in out.stdout, out.stdout

"""Soak: consecutive short campaigns through the launched graph (benchmarks/soak.py), no failure, bounded memory.

The short run (5 campaigns, ~10 s) is part of the default test run; the full one (50 campaigns, ~30 s plus start-up)
is marked ``soak`` and runs with ``pytest -m soak``.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from ift_ros.testing.graphs import ROOT, graph_env

pytestmark = pytest.mark.ros

SOAK = ROOT / "benchmarks" / "soak.py"


def _soak(domain_id: int, campaigns: int, out: Path, timeout_s: float) -> dict[str, object]:
    cmd = [
        sys.executable,
        "-u",
        str(SOAK),
        "--campaigns",
        str(campaigns),
        "--domain-id",
        str(domain_id),
        "--out",
        str(out),
    ]
    try:  # --verbose: the launcher's and the nodes' lines, to show where a run that overstays its bound hung
        proc = subprocess.run(
            [*cmd, "--verbose"], env=graph_env(domain_id), capture_output=True, text=True, timeout=timeout_s
        )
    except subprocess.TimeoutExpired as exc:
        text = exc.stdout.decode(errors="replace") if isinstance(exc.stdout, bytes) else str(exc.stdout or "")
        pytest.fail(f"the soak overstayed {timeout_s:g} s; its last lines:\n{text[-4000:]}")
    print(proc.stdout)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    result: dict[str, object] = json.loads(out.read_text())
    return result


@pytest.mark.slow
def test_short_soak(domain_id: int, tmp_path: Path) -> None:
    r = _soak(domain_id, 5, tmp_path / "soak.json", 120.0)
    assert r["campaigns_run"] == 5 and r["failures"] == [] and r["dead_nodes"] == []
    growth = r["rss_growth"]
    assert isinstance(growth, dict) and set(growth) == {"stage", "controller", "orchestrator", "tuner", "recorder"}
    assert all(g <= 0.20 for g in growth.values()), growth


@pytest.mark.soak
def test_soak_50_campaigns(domain_id: int, tmp_path: Path) -> None:
    r = _soak(domain_id, 50, tmp_path / "soak.json", 600.0)
    assert r["campaigns_run"] == 50 and r["failures"] == []

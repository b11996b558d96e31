"""Bad input on the command line is answered with the reason and exit code 2, never a traceback."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[3]
EXAMPLE = ROOT / "bags" / "example_feedforward"


@pytest.mark.parametrize(
    ("argv", "reason"),
    [
        ([sys.executable, "-m", "ift_ros.cli", "replay", str(EXAMPLE), "--rate", "-1"], "rate=-1.0: must be >= 0"),
        ([sys.executable, str(ROOT / "scripts" / "replay.py"), str(EXAMPLE), "--ack-timeout", "nan"], "ack_timeout_s"),
        ([sys.executable, str(ROOT / "scripts" / "replay.py"), "/nonexistent/bag"], "no such bag"),
        ([sys.executable, "-m", "ift_ros.cli", "retune", "/nonexistent/bag"], "no such bag"),
        ([sys.executable, "-m", "ift_ros.cli", "report", "/nonexistent/bag"], "no such bag"),
    ],
)
def test_bad_command_line_input_says_why(argv: list[str], reason: str) -> None:
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    assert reason in proc.stderr and "Traceback" not in proc.stderr, proc.stderr

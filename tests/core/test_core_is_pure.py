"""The numerical core must not import ROS: usable in a notebook, testable offline, reusable by replay tools."""

from __future__ import annotations

import ast
import pkgutil
import subprocess
import sys
from pathlib import Path

import ift_ros.core

CORE = Path(ift_ros.core.__file__).parent
FORBIDDEN = ("rclpy", "ift_ros_msgs", "rosidl", "rcl_interfaces", "std_msgs", "ift_ros.ros")


def test_no_core_module_imports_ros_statically() -> None:
    paths = sorted(CORE.rglob("*.py"))
    assert len(paths) > 30 and (CORE / "tune" / "ift.py") in paths  # the rooms are read too
    for path in paths:
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            for name in names:
                assert not name.startswith(FORBIDDEN), f"{path.name} imports {name}"


def test_importing_every_core_module_loads_no_ros() -> None:
    mods = [m.name for m in pkgutil.walk_packages([str(CORE)], prefix="ift_ros.core.")]
    assert "ift_ros.core.tune.ift" in mods
    code = (
        "import sys\n"
        + "".join(f"import {m}\n" for m in mods)
        + (
            "bad = [m for m in sys.modules if m.split('.')[0] in ('rclpy', 'ift_ros_msgs', 'rcl_interfaces')"
            " or m.startswith('ift_ros.ros')]\nprint(len(sys.modules)); assert not bad, bad\n"
        )
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr

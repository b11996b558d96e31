"""The controller process loads what its gate's first verdict needs once it is up, before any request: read from
the shared objects the process has mapped (``/proc/PID/maps``), not from the process's own account."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros

from ift_ros.ros.runtime.preload import start_preload  # noqa: E402
from ift_ros.testing.domains import fresh_domain_id  # noqa: E402
from ift_ros.testing.graphs import graph_env  # noqa: E402

SIGNAL_LIBRARY = "/scipy/signal/"
"""A path part of scipy.signal's compiled extensions, mapped once it is imported."""


def _mapped(pid: int, part: str) -> bool:
    try:
        return part in Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return False


def test_the_controller_process_loads_scipy_signal_before_any_request() -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "ift_ros.ros.nodes.controller", "--ros-args", "-p", "scenario:=wafer_stage"],
        env=graph_env(fresh_domain_id()),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 60.0
        while not _mapped(proc.pid, SIGNAL_LIBRARY) and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.1)
        assert _mapped(proc.pid, SIGNAL_LIBRARY), "scipy.signal not loaded 60 s after the start, with no request"
    finally:
        proc.terminate()
        proc.wait(15.0)


def test_a_library_that_cannot_be_imported_is_skipped_and_the_rest_loaded() -> None:
    code = (
        "import sys\n"
        "from ift_ros.ros.runtime.preload import start_preload\n"
        "start_preload(('no_such_module_here', 'json.tool')).join(30.0)\n"
        "print('json.tool' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60.0)
    assert out.returncode == 0 and out.stdout.strip() == "True", out.stdout + out.stderr
    assert start_preload(()).name == "preload"

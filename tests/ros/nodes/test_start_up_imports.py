"""A node process starts without importing scipy's signal, optimize, stats or linalg packages or numba: they cost
about 2 s of CPU per process (a graph starts six; scipy.linalg alone 0.1 s), and the core imports each one where it
is used; the controller's safety gate and a scenario's loading need none of them."""

from __future__ import annotations

import json
import subprocess
import sys

from ift_ros.ros_env import child_env

HEAVY = ("scipy.signal", "scipy.optimize", "scipy.stats", "scipy.linalg", "numba")
STARTED = (
    "ift_ros.ros.nodes.stage",
    "ift_ros.ros.nodes.controller",
    "ift_ros.ros.nodes.orchestrator",
    "ift_ros.ros.nodes.tuner",
    "ift_ros.ros.nodes.recorder",
    "ift_ros.ros.nodes.viewer",
    "ift_ros.ros.nodes.graph",
    "ift_ros.ros.tools.launcher",
    "ift_ros.cli",
)

# Imports each module in turn and names, for each, the heavy packages loaded once it is imported.
PROBE = f"""
import importlib, json, sys
seen = {{}}
for name in {STARTED!r}:
    importlib.import_module(name)
    seen[name] = [m for m in {HEAVY!r} if m in sys.modules]
print(json.dumps(seen))
"""


def _run(code: str, timeout_s: float = 120.0) -> str:
    """``code`` run in a fresh interpreter with a node's environment: its standard output (it must exit 0)."""
    done = subprocess.run(
        [sys.executable, "-c", code], env=child_env(), capture_output=True, text=True, timeout=timeout_s
    )
    assert done.returncode == 0, done.stderr
    return done.stdout


def _heavy_after(code: str) -> list[str]:
    """The packages of :data:`HEAVY` loaded once ``code`` has run in a fresh interpreter."""
    out = _run(code + f"\nimport sys, json\nprint(json.dumps([m for m in {HEAVY!r} if m in sys.modules]))\n")
    return [str(m) for m in json.loads(out)]


def test_no_node_module_imports_scipy_signal_optimize_stats_linalg_or_numba() -> None:
    loaded = {name: heavy for name, heavy in json.loads(_run(PROBE, timeout_s=60.0)).items() if heavy}
    assert loaded == {}, f"the first module that loads them: {next(iter(loaded.items()))}"


def test_the_heavy_packages_load_when_a_simulation_needs_them() -> None:
    """The probe can see them: a simulated experiment (scenario, disturbance, compiled loop) loads them."""
    loaded = _heavy_after(
        "from ift_ros.core.scenario import load_scenario\n"
        "from ift_ros.core.emulate.testbed import SimulatedTestbed\n"
        "sc = load_scenario('mass_damper')\n"
        "SimulatedTestbed(sc.stage, sc.trajectory, sc.controller).run(experiment_id=1, duration_s=0.01)\n"
    )
    assert "scipy.signal" in loaded and "numba" in loaded, loaded


def test_the_safety_gate_judges_without_them() -> None:
    """The controller's gate (``core.tune.safety.judge`` on an FRF) loads none of them: a campaign's first apply
    waits on that verdict within the tuner's ``apply_timeout_s``, and the controller process never pays the import."""
    loaded = _heavy_after(
        "import dataclasses\n"
        "import numpy as np\n"
        "from ift_ros.core.identify.frf import FrequencyResponse\n"
        "from ift_ros.core.scenario import load_scenario\n"
        "from ift_ros.core.tune.safety import GateSettings, judge\n"
        "c = load_scenario('wafer_stage').controller\n"
        "f = np.geomspace(1.0, 4000.0, 400)\n"
        "frf = FrequencyResponse(f, 1.0 / (20.0 * (2j * np.pi * f) ** 2), np.ones_like(f))\n"
        "verdict = judge(c, dataclasses.replace(c, kp=1.1 * c.kp), frf, GateSettings())\n"
        "assert verdict is not None and verdict.safe, verdict\n"
    )
    assert loaded == [], loaded


def test_loading_any_shipped_scenario_loads_none_of_them() -> None:
    """The controller, the orchestrator and the tuner load the scenario to read their part of it: its plant's
    discretisation (``lti.zoh_from_s``, ``lti.zoh``) needs none of them but ``scipy.linalg`` (its ``expm``)."""
    loaded = _heavy_after(
        "from ift_ros.core.scenario import load_scenario, shipped_scenarios\n"
        "for name in shipped_scenarios():\n"
        "    load_scenario(name)\n"
    )
    assert [m for m in loaded if m != "scipy.linalg"] == [], loaded

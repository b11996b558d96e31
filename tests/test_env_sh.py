"""``source scripts/env.sh``: a shell set up for the stock ROS 2 tools finds the interfaces through the ament index,
keeps a sourced ROS install's prefix, and sourcing twice changes nothing more."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest

from ift_ros.ros_env import FASTDDS_PROFILE

ROOT = Path(__file__).resolve().parents[1]
VENV = ROOT / ".venv"
PROBE = """
import json, os
from ament_index_python.packages import get_package_share_directory
share = get_package_share_directory("ift_ros_msgs")
print(json.dumps({k: os.environ.get(k, "") for k in (
    "AMENT_PREFIX_PATH", "PATH", "ROS_AUTOMATIC_DISCOVERY_RANGE", "FASTRTPS_DEFAULT_PROFILES_FILE")} | {
    "share": share, "tune_srv": os.path.isfile(os.path.join(share, "srv", "Tune.srv"))}))
"""


def _sourced(env: dict[str, str], times: int = 1) -> dict[str, str]:
    """Run the probe with ``python`` from PATH in a bash that sourced scripts/env.sh ``times`` times."""
    script = "source scripts/env.sh\n" * times + 'exec python -c "$PROBE"'
    out = subprocess.run(
        ["bash", "-c", script], cwd=ROOT, env={**env, "PROBE": PROBE}, capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stderr
    return dict(json.loads(out.stdout.strip().splitlines()[-1]))


def _bare_env() -> dict[str, str]:
    """A shell environment as a user has it: no ament prefix, no ROS settings, the system PATH."""
    keep = ("HOME", "LANG", "TMPDIR")
    return {k: os.environ[k] for k in keep if k in os.environ} | {"PATH": "/usr/local/bin:/usr/bin:/bin"}


@pytest.fixture(scope="module", autouse=True)
def _venv() -> None:
    if not (VENV / "bin" / "python").is_file():
        pytest.fail(f"{VENV} is missing: run scripts/setup")


def test_a_sourced_shell_finds_the_interfaces_through_the_ament_index() -> None:
    got = _sourced(_bare_env())
    assert got["tune_srv"] and Path(got["share"]).resolve() == (VENV / "share" / "ift_ros_msgs").resolve()
    assert got["AMENT_PREFIX_PATH"] == str(VENV)
    assert got["PATH"].split(":")[0] == str(VENV / "bin")
    assert got["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert got["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(FASTDDS_PROFILE)


def test_a_sourced_ros_install_is_kept_and_sourcing_twice_adds_nothing() -> None:
    env = _bare_env() | {
        "AMENT_PREFIX_PATH": "/opt/ros/jazzy",
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET",
        "FASTDDS_DEFAULT_PROFILES_FILE": "/etc/my_profile.xml",
    }
    once, twice = _sourced(env), _sourced(env, times=2)
    assert once == twice
    assert once["AMENT_PREFIX_PATH"] == f"{VENV}:/opt/ros/jazzy"
    assert once["PATH"].split(":").count(str(VENV / "bin")) == 1
    assert once["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"  # the user's choice stays
    assert once["FASTRTPS_DEFAULT_PROFILES_FILE"] == ""  # a profile was configured: none is imposed
    assert once["tune_srv"]

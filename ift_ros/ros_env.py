"""What the Python side does before it uses ROS 2 from the venv's PyPI wheels.

The wheels need no sourcing: ``ros_wheels_bootstrapper.pth`` re-executes the interpreter once at start-up
with ``LD_LIBRARY_PATH`` = ``<sys.prefix>/lib`` (where ``scripts/build_msgs`` installs the ``ift_ros_msgs``
libraries) plus ``site-packages/ros_*.libs``, and sets ``_ROS_WHEELS_BOOTSTRAP_COMPLETE=1``. So
``import rclpy`` and ``from ift_ros_msgs.msg import Trace`` work as they are.

What the wheels do not set is ``AMENT_PREFIX_PATH``, which the ament index (``ament_index_python``, and
the stock ROS 2 tools built on it) needs to find any package: :func:`ensure_ament_prefix_path` adds the
venv prefix.

A node started as a subprocess needs nothing special as long as it inherits this process's environment
(``LD_LIBRARY_PATH`` comes along with the guard variable). Do not pass a child an environment that keeps
``_ROS_WHEELS_BOOTSTRAP_COMPLETE`` but drops ``LD_LIBRARY_PATH``: its bootstrap would then do nothing and the
ROS libraries would not load. :func:`child_env` builds a safe environment for such a child.

Every ift-ros process also uses the project's Fast DDS profile (:func:`ensure_fastdds_profile`, applied when
:mod:`ift_ros.ros` is imported and in :func:`child_env`) unless the user configured one.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping, MutableMapping
from pathlib import Path

_GUARD = "_ROS_WHEELS_BOOTSTRAP_COMPLETE"


def _prepend(value: str, entry: str) -> str:
    parts = [p for p in value.split(os.pathsep) if p]
    if entry in parts:
        return os.pathsep.join(parts)
    return os.pathsep.join([entry, *parts])


def ensure_ament_prefix_path(prefix: str | None = None) -> str:
    """Put ``prefix`` (default ``sys.prefix``: the wheels and ift_ros_msgs) on ``AMENT_PREFIX_PATH``.

    Idempotent; returns the new value. Call it before using ``ament_index_python``.
    """
    value = _prepend(os.environ.get("AMENT_PREFIX_PATH", ""), prefix or sys.prefix)
    os.environ["AMENT_PREFIX_PATH"] = value
    return value


FASTDDS_PROFILE = Path(__file__).resolve().parent / "ros" / "fastdds_profile.xml"
"""The project's Fast DDS default profile (reliable writers' heartbeat period 50 ms; see the file)."""
PROFILE_VARS = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


def ensure_fastdds_profile(env: MutableMapping[str, str] | None = None) -> str:
    """Point ``env`` (default: this process's environment) at :data:`FASTDDS_PROFILE` unless a Fast DDS profile
    file is configured already; returns the profile file in force. Must run before ``rclpy.init``."""
    env = os.environ if env is None else env
    for var in PROFILE_VARS:
        if env.get(var):
            return env[var]
    env[PROFILE_VARS[0]] = str(FASTDDS_PROFILE)
    return env[PROFILE_VARS[0]]


def child_env(extra: Mapping[str, str] | None = None) -> dict[str, str]:
    """An environment for a subprocess running ``sys.executable`` that uses rclpy.

    It is a copy of ``os.environ`` with ``AMENT_PREFIX_PATH`` set and ``extra`` applied. If the result's
    ``LD_LIBRARY_PATH`` lacks ``<sys.prefix>/lib``, the bootstrap guard is dropped so that the child's
    bootstrap sets it again.
    """
    env = dict(os.environ)
    env["AMENT_PREFIX_PATH"] = _prepend(env.get("AMENT_PREFIX_PATH", ""), sys.prefix)
    ensure_fastdds_profile(env)
    if extra:
        env.update(extra)
    if os.path.join(sys.prefix, "lib") not in env.get("LD_LIBRARY_PATH", "").split(os.pathsep):
        env.pop(_GUARD, None)
    return env

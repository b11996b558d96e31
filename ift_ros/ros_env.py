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
:mod:`ift_ros.ros` is imported, by ``set_discovery`` and in :func:`child_env`) unless the user configured one; asked
for ``LOCALHOST`` discovery, it runs on a loopback-only profile without shared memory instead.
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
FASTDDS_LOOPBACK_PROFILE = Path(__file__).resolve().parent / "ros" / "fastdds_loopback_profile.xml"
"""The profile that keeps a process on this host by itself (UDPv4 on 127.0.0.1, no shared memory; see the file)."""
PROFILE_VARS = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")
RANGE_VAR = "ROS_AUTOMATIC_DISCOVERY_RANGE"
LOOPBACK_RANGE = "SYSTEM_DEFAULT"
"""The range an ift-ros process asked for ``LOCALHOST`` runs with: rmw_fastrtps then leaves the transports to the
loopback profile (under its own ``LOCALHOST`` it adds a shared-memory transport no profile can remove)."""


def ensure_fastdds_profile(env: MutableMapping[str, str] | None = None) -> str:
    """Point ``env`` (default: this process's environment) at the project's Fast DDS profile for its discovery
    settings, unless the user configured a profile file; returns the profile file in force. Must run before
    ``rclpy.init``, and again after ``ROS_AUTOMATIC_DISCOVERY_RANGE`` or ``ROS_STATIC_PEERS`` change.

    ``LOCALHOST`` without static peers becomes ``SYSTEM_DEFAULT`` with :data:`FASTDDS_LOOPBACK_PROFILE`, which keeps
    the process on this host as ``LOCALHOST`` does, over UDPv4 only. Anything else (``LOCALHOST`` with static
    peers too, which must reach other hosts) keeps its range and gets :data:`FASTDDS_PROFILE`, Fast DDS's builtin
    transports. Idempotent, and undone by a later call once static peers are set. With a profile of the user's,
    nothing changes, and rmw_fastrtps's own ``LOCALHOST`` applies.
    """
    env = os.environ if env is None else env
    ours = (str(FASTDDS_PROFILE), str(FASTDDS_LOOPBACK_PROFILE))
    for var in PROFILE_VARS:
        if env.get(var) and env[var] not in ours:
            return env[var]
    requested = env.get(RANGE_VAR, "").upper()
    if requested == LOOPBACK_RANGE and env.get(PROFILE_VARS[0]) == str(FASTDDS_LOOPBACK_PROFILE):
        requested = "LOCALHOST"  # translated by an earlier call
    loopback = requested == "LOCALHOST" and not env.get("ROS_STATIC_PEERS")
    if requested == "LOCALHOST":
        env[RANGE_VAR] = LOOPBACK_RANGE if loopback else "LOCALHOST"
    env[PROFILE_VARS[0]] = str(FASTDDS_LOOPBACK_PROFILE if loopback else FASTDDS_PROFILE)
    return env[PROFILE_VARS[0]]


def child_env(extra: Mapping[str, str] | None = None) -> dict[str, str]:
    """An environment for a subprocess running ``sys.executable`` that uses rclpy.

    It is a copy of ``os.environ`` with ``AMENT_PREFIX_PATH`` set, ``extra`` applied, then the Fast DDS profile for
    its discovery range (:func:`ensure_fastdds_profile`). If the result's
    ``LD_LIBRARY_PATH`` lacks ``<sys.prefix>/lib``, the bootstrap guard is dropped so that the child's
    bootstrap sets it again.
    """
    env = dict(os.environ)
    env["AMENT_PREFIX_PATH"] = _prepend(env.get("AMENT_PREFIX_PATH", ""), sys.prefix)
    if extra:
        env.update(extra)
    ensure_fastdds_profile(env)
    if os.path.join(sys.prefix, "lib") not in env.get("LD_LIBRARY_PATH", "").split(os.pathsep):
        env.pop(_GUARD, None)
    return env

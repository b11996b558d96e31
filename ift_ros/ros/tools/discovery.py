"""How far DDS discovery reaches for this process or a child's environment: a range, static peers, or one network
interface (a tunnel's), set before ``rclpy.init``. No rclpy."""

from __future__ import annotations

import os
from collections.abc import MutableMapping

from ift_ros.ros.errors import InterfaceError
from ift_ros.ros.interface_profile import check_interface, interface_profile
from ift_ros.ros_env import LOOPBACK_RANGE, PROFILE_VARS, RANGE_VAR, ensure_fastdds_profile

DISCOVERY_RANGES = ("LOCALHOST", "SUBNET", "OFF", "SYSTEM_DEFAULT")


def set_discovery(
    discovery: str | None,
    static_peers: str = "",
    env: MutableMapping[str, str] | None = None,
    *,
    interface: str = "",
) -> None:
    """Limit DDS discovery for this process (before ``rclpy.init``), or for a child's environment ``env``:
    ``LOCALHOST`` by default.

    ``LOCALHOST`` drops ``ROS_STATIC_PEERS`` from the environment unless ``static_peers`` (``;``-separated hosts) names
    some on purpose. Without them it is carried out by the project's loopback profile (see
    :func:`ift_ros.ros_env.ensure_fastdds_profile`): the range variable reads ``SYSTEM_DEFAULT`` afterwards.

    With ``interface`` (a tunnel's, e.g. ``wg0``) DDS uses that interface only, and ``static_peers`` are the tunnel
    peers' addresses: a profile generated for them (:mod:`ift_ros.ros.interface_profile`) replaces any other,
    ``ROS_STATIC_PEERS`` is dropped (the peers are in the profile), and the range reads ``SYSTEM_DEFAULT``.

    Raises
    ------
    ValueError
        For a range other than :data:`DISCOVERY_RANGES`.
    InterfaceError
        With ``interface`` (a ``ValueError`` too): a range other than ``LOCALHOST``, an absent interface or one
        without an IPv4 address, or a peer not reached through it. Nothing in the environment is changed then.
    """
    env = os.environ if env is None else env
    value = (discovery or "LOCALHOST").upper()
    if value not in DISCOVERY_RANGES:
        raise ValueError(f"discovery {discovery!r}: must be one of {DISCOVERY_RANGES}")
    if interface:
        _bind_to_interface(value, interface, static_peers, env)
        return
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = value
    env.pop("ROS_LOCALHOST_ONLY", None)  # deprecated; it would override the range
    if value == "LOCALHOST":
        env.pop("ROS_STATIC_PEERS", None)  # a stray shell setting must not open the graph
    if static_peers:
        env["ROS_STATIC_PEERS"] = static_peers
    ensure_fastdds_profile(env)  # after the peers: they decide between the loopback and the builtin profile


def _bind_to_interface(discovery: str, interface: str, static_peers: str, env: MutableMapping[str, str]) -> None:
    if discovery != "LOCALHOST":
        raise InterfaceError(
            f"discovery {discovery}: with an interface ({interface}) the graph is found through the tunnel peers "
            "only; leave discovery at LOCALHOST"
        )
    bound = check_interface(interface, static_peers)  # raises before anything changes
    profile = interface_profile(bound)
    env[RANGE_VAR] = LOOPBACK_RANGE  # rmw_fastrtps leaves the transports to the profile
    env.pop("ROS_LOCALHOST_ONLY", None)
    env.pop("ROS_STATIC_PEERS", None)  # the peers are in the profile; rmw must not add locators of its own
    env.pop(PROFILE_VARS[1], None)
    env[PROFILE_VARS[0]] = str(profile)

"""The environment every ift-ros process gets: the ament prefix, and the project's Fast DDS profile unless the
user configured one."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import pytest

from ift_ros.ros_env import FASTDDS_LOOPBACK_PROFILE, FASTDDS_PROFILE, child_env, ensure_fastdds_profile

NS = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}


def test_the_profile_is_used_unless_one_is_configured() -> None:
    env: dict[str, str] = {}
    assert ensure_fastdds_profile(env) == str(FASTDDS_PROFILE) == env["FASTRTPS_DEFAULT_PROFILES_FILE"]
    for var in ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE"):
        for range_ in ("LOCALHOST", "SUBNET"):
            mine = {var: "/etc/my_profile.xml", "ROS_AUTOMATIC_DISCOVERY_RANGE": range_}
            before = dict(mine)
            assert ensure_fastdds_profile(mine) == "/etc/my_profile.xml" and mine == before  # rmw's LOCALHOST stays
    assert child_env()["FASTRTPS_DEFAULT_PROFILES_FILE"]  # a child gets one too


@pytest.mark.parametrize(
    ("given", "range_", "profile"),
    [
        ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}, "SYSTEM_DEFAULT", FASTDDS_LOOPBACK_PROFILE),
        ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "localhost"}, "SYSTEM_DEFAULT", FASTDDS_LOOPBACK_PROFILE),
        ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}, "SUBNET", FASTDDS_PROFILE),
        ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SYSTEM_DEFAULT"}, "SYSTEM_DEFAULT", FASTDDS_PROFILE),
        ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "OFF"}, "OFF", FASTDDS_PROFILE),
        ({}, None, FASTDDS_PROFILE),
        # static peers are other hosts: the loopback profile could not reach them, so rmw's LOCALHOST stays
        ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_STATIC_PEERS": "192.0.2.7"}, "LOCALHOST", FASTDDS_PROFILE),
    ],
)
def test_localhost_runs_on_the_loopback_profile(given: dict[str, str], range_: str | None, profile: object) -> None:
    env = dict(given)
    assert ensure_fastdds_profile(env) == str(profile) == env["FASTRTPS_DEFAULT_PROFILES_FILE"]
    assert env.get("ROS_AUTOMATIC_DISCOVERY_RANGE") == range_
    again = dict(env)
    ensure_fastdds_profile(again)
    assert again == env  # idempotent: a child of a translated process stays on the loopback profile


def test_a_later_change_of_range_or_peers_is_followed(monkeypatch: pytest.MonkeyPatch) -> None:
    for var in ("ROS_STATIC_PEERS", "FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE"):
        monkeypatch.delenv(var, raising=False)
    env = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    ensure_fastdds_profile(env)
    env["ROS_STATIC_PEERS"] = "192.0.2.7"
    ensure_fastdds_profile(env)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert env["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(FASTDDS_PROFILE)
    env = child_env({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"})
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SYSTEM_DEFAULT"
    assert env["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(FASTDDS_LOOPBACK_PROFILE)
    env = child_env({**env, "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"})
    assert env["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(FASTDDS_PROFILE)


def test_the_loopback_profile_keeps_to_127_0_0_1_over_udp_only() -> None:
    root = ET.parse(FASTDDS_LOOPBACK_PROFILE).getroot()
    (participant,) = root.findall("f:participant", NS)
    assert participant.get("is_default_profile") == "true"
    rtps = participant.find("f:rtps", NS)
    assert rtps is not None and rtps.findtext("f:useBuiltinTransports", namespaces=NS) == "false"
    (transport_id,) = [t.text for t in rtps.findall("f:userTransports/f:transport_id", NS)]
    (descriptor,) = [
        d
        for d in root.findall("f:transport_descriptors/f:transport_descriptor", NS)
        if d.findtext("f:transport_id", namespaces=NS) == transport_id
    ]
    assert descriptor.findtext("f:type", namespaces=NS) == "UDPv4"  # no shared memory
    assert [a.text for a in descriptor.findall("f:interfaceWhiteList/f:address", NS)] == ["127.0.0.1"]
    # every participant port of the domain (the RTPS port formula allows 120): many graphs on one domain find each other
    assert descriptor.findtext("f:maxInitialPeersRange", namespaces=NS) == "120"
    builtin = rtps.find("f:builtin", NS)
    assert builtin is not None
    for where in ("metatrafficUnicastLocatorList", "initialPeersList"):
        assert [a.text for a in builtin.findall(f"f:{where}/f:locator/f:udpv4/f:address", NS)] == ["127.0.0.1"], where
    assert not builtin.findall("f:metatrafficMulticastLocatorList/f:locator", NS)  # no multicast discovery


def test_both_profiles_agree_on_discovery_and_writers() -> None:
    """The loopback profile differs in its transports only."""

    def settings(path: object) -> list[str]:
        root = ET.parse(str(path)).getroot()
        config = root.find("f:participant/f:rtps/f:builtin/f:discovery_config", NS)
        writer = root.find("f:publisher", NS)
        assert config is not None and writer is not None
        return [ET.tostring(config), ET.tostring(writer)]  # type: ignore[list-item]

    assert settings(FASTDDS_LOOPBACK_PROFILE) == settings(FASTDDS_PROFILE)


def test_the_profile_sets_a_50_ms_heartbeat_on_the_default_writer() -> None:
    root = ET.parse(FASTDDS_PROFILE).getroot()
    (writer,) = root.findall("f:publisher", NS)
    assert writer.get("is_default_profile") == "true"
    period = writer.find("f:times/f:heartbeatPeriod", NS)
    assert period is not None
    sec, nanosec = (int(period.findtext(f"f:{k}", namespaces=NS) or "x") for k in ("sec", "nanosec"))
    assert sec + nanosec * 1e-9 == 0.05
    assert not root.findall(".//f:qos", NS)  # ROS keeps setting the QoS it knows


def test_the_profile_drops_a_dead_participant_after_5_s() -> None:
    """While a SIGKILLed node's participant lingers (Fast DDS's 20 s lease), answers between live nodes were lost."""
    root = ET.parse(FASTDDS_PROFILE).getroot()
    (participant,) = root.findall("f:participant", NS)
    assert participant.get("is_default_profile") == "true"
    config = participant.find("f:rtps/f:builtin/f:discovery_config", NS)
    assert config is not None
    assert config.findtext("f:leaseDuration/f:sec", namespaces=NS) == "5"
    assert config.findtext("f:leaseAnnouncement/f:sec", namespaces=NS) == "1"
    assert not participant.findall(".//f:userTransports", NS)  # the builtin transports stay

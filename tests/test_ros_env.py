"""The environment every ift-ros process gets: the ament prefix, and the project's Fast DDS profile unless the
user configured one."""

from __future__ import annotations

import xml.etree.ElementTree as ET

from ift_ros.ros_env import FASTDDS_PROFILE, child_env, ensure_fastdds_profile

NS = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}


def test_the_profile_is_used_unless_one_is_configured() -> None:
    env: dict[str, str] = {}
    assert ensure_fastdds_profile(env) == str(FASTDDS_PROFILE) == env["FASTRTPS_DEFAULT_PROFILES_FILE"]
    for var in ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE"):
        mine = {var: "/etc/my_profile.xml"}
        assert ensure_fastdds_profile(mine) == "/etc/my_profile.xml" and mine == {var: "/etc/my_profile.xml"}
    assert child_env()["FASTRTPS_DEFAULT_PROFILES_FILE"]  # a child gets one too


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

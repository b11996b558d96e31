"""DDS bound to one interface (``--interface``): the checks, the generated profile, and the launcher's and clients'
refusal to open the graph elsewhere. Offline: the loopback interface stands for a tunnel (127.0.0.2 is a peer
this host reaches through ``lo``)."""

from __future__ import annotations

import dataclasses
import ipaddress
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from ift_ros.ros.errors import InterfaceError
from ift_ros.ros.interface_profile import (
    BoundInterface,
    check_interface,
    interface_address,
    interface_profile,
    profile_xml,
)
from ift_ros.ros.tools.client import set_discovery
from ift_ros.ros.tools.launch_cli import parser
from ift_ros.ros.tools.launch_options import LaunchOptions
from ift_ros.ros.tools.launcher import Launcher
from ift_ros.ros_env import FASTDDS_LOOPBACK_PROFILE

NS = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}


def test_the_interface_address_is_the_kernels() -> None:
    assert interface_address("lo") == ipaddress.IPv4Interface("127.0.0.1/8")  # every Linux host's loopback


def test_an_absent_interface_is_refused_naming_those_there_are() -> None:
    with pytest.raises(InterfaceError, match=r"'nosuch0': this host has no such interface \(it has: .*lo"):
        interface_address("nosuch0")


@pytest.mark.parametrize(
    ("peers", "reason"),
    [
        ("", "name the tunnel peers"),
        ("peer.example", "must be an IPv4 address"),
        ("127.0.0.1", "this host's own address"),
        ("192.0.2.7", "not reached through lo"),  # TEST-NET-1: routed elsewhere (or nowhere), never through lo
        ("127.0.0.2;192.0.2.7", "192.0.2.7 is not reached through lo"),
    ],
)
def test_peers_off_the_interface_are_refused(peers: str, reason: str) -> None:
    with pytest.raises(InterfaceError, match=reason):
        check_interface("lo", peers)


def test_a_peer_through_the_interface_is_accepted() -> None:
    bound = check_interface("lo", " 127.0.0.2 ; 127.0.0.3 ")
    assert (bound.name, bound.address, bound.peers) == (
        "lo",
        ipaddress.IPv4Interface("127.0.0.1/8"),
        (ipaddress.IPv4Address("127.0.0.2"), ipaddress.IPv4Address("127.0.0.3")),
    )
    assert bound.mtu == 65536  # Linux's loopback MTU
    assert bound.describe() == "interface lo (127.0.0.1/8), tunnel peers 127.0.0.2, 127.0.0.3"


def _addresses(root: ET.Element, where: str) -> list[str | None]:
    return [a.text for a in root.findall(f"f:participant/f:rtps/f:builtin/f:{where}/f:locator/f:udpv4/f:address", NS)]


def test_the_profile_keeps_to_the_interface_and_names_the_peers() -> None:
    bound = BoundInterface(
        "wg0", ipaddress.IPv4Interface("10.77.0.1/24"), (ipaddress.IPv4Address("10.77.0.2"),), mtu=1420
    )
    root = ET.fromstring(profile_xml(bound))
    (participant,) = root.findall("f:participant", NS)
    assert participant.get("is_default_profile") == "true"
    assert participant.findtext("f:rtps/f:useBuiltinTransports", namespaces=NS) == "false"  # no shared memory
    (descriptor,) = root.findall("f:transport_descriptors/f:transport_descriptor", NS)
    assert descriptor.findtext("f:type", namespaces=NS) == "UDPv4"
    assert [t.text for t in participant.findall("f:rtps/f:userTransports/f:transport_id", NS)] == [
        descriptor.findtext("f:transport_id", namespaces=NS)
    ]
    assert [a.text for a in descriptor.findall("f:interfaceWhiteList/f:address", NS)] == ["10.77.0.1"]
    assert _addresses(root, "metatrafficUnicastLocatorList") == ["10.77.0.1"]
    assert _addresses(root, "initialPeersList") == ["10.77.0.1", "10.77.0.2"]  # this host's processes, the peer
    assert _addresses(root, "metatrafficMulticastLocatorList") == []  # no multicast discovery
    assert "127.0.0.1" not in profile_xml(bound)
    # datagrams that fit the MTU (1420 - 20 IPv4 - 8 UDP): no IP fragments on the tunnel
    assert descriptor.findtext("f:maxMessageSize", namespaces=NS) == "1392"
    big = ET.fromstring(profile_xml(dataclasses.replace(bound, mtu=65536)))  # capped at Fast DDS's largest
    assert big.findtext("f:transport_descriptors/f:transport_descriptor/f:maxMessageSize", namespaces=NS) == "65500"
    # everything else is the loopback profile's (discovery, writers, buffers): the two cannot drift
    loopback = ET.parse(FASTDDS_LOOPBACK_PROFILE).getroot()
    for path in ("f:participant/f:rtps/f:builtin/f:discovery_config", "f:publisher"):
        assert ET.tostring(root.find(path, NS)) == ET.tostring(loopback.find(path, NS)), path  # type: ignore[arg-type]
    for tag in ("maxInitialPeersRange", "sendBufferSize", "receiveBufferSize"):
        assert descriptor.findtext(f"f:{tag}", namespaces=NS) == loopback.findtext(
            f"f:transport_descriptors/f:transport_descriptor/f:{tag}", namespaces=NS
        ), tag


def test_the_profile_file_is_named_by_its_content(tmp_path: Path) -> None:
    bound = check_interface("lo", "127.0.0.2")
    path = interface_profile(bound, tmp_path / "p")
    assert path.read_text() == profile_xml(bound) and interface_profile(bound, tmp_path / "p") == path
    other = interface_profile(check_interface("lo", "127.0.0.3"), tmp_path / "p")
    assert other != path and len(list((tmp_path / "p").iterdir())) == 2
    assert (tmp_path / "p").stat().st_mode & 0o777 == 0o700


def test_set_discovery_binds_to_the_interface_or_changes_nothing() -> None:
    env = {"ROS_STATIC_PEERS": "192.0.2.7", "ROS_LOCALHOST_ONLY": "1", "FASTDDS_DEFAULT_PROFILES_FILE": "/mine.xml"}
    before = dict(env)
    for discovery, peers, iface, error in (
        (None, "127.0.0.2", "nosuch0", InterfaceError),
        (None, "192.0.2.7", "lo", InterfaceError),
        ("SUBNET", "127.0.0.2", "lo", InterfaceError),  # the tunnel peers only: no multicast on top
    ):
        with pytest.raises(error):
            set_discovery(discovery, peers, env, interface=iface)
        assert env == before  # a refused request changes nothing
    set_discovery(None, "127.0.0.2", env, interface="lo")
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SYSTEM_DEFAULT"  # rmw leaves the transports to the profile
    assert set(env) == {"ROS_AUTOMATIC_DISCOVERY_RANGE", "FASTRTPS_DEFAULT_PROFILES_FILE"}  # peers are in the profile
    assert Path(env["FASTRTPS_DEFAULT_PROFILES_FILE"]).read_text() == profile_xml(check_interface("lo", "127.0.0.2"))


def test_the_launcher_refuses_an_interface_it_cannot_bind_to() -> None:
    assert parser().parse_args(["--interface", "wg0"]).interface == "wg0"
    with pytest.raises(InterfaceError, match="no such interface"):
        Launcher(LaunchOptions(interface="nosuch0", static_peers="10.77.0.2"))
    with pytest.raises(InterfaceError, match="not reached through lo"):
        Launcher(LaunchOptions(interface="lo", static_peers="192.0.2.7"))
    env = Launcher(LaunchOptions(interface="lo", static_peers="127.0.0.2", domain_id=42)).plan.env()
    assert env["ROS_DOMAIN_ID"] == "42" and "ROS_STATIC_PEERS" not in env
    root = ET.parse(env["FASTRTPS_DEFAULT_PROFILES_FILE"]).getroot()
    assert _addresses(root, "initialPeersList") == ["127.0.0.1", "127.0.0.2"]

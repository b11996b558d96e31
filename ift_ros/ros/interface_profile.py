"""DDS on one network interface only (``--interface wg0``): the check and the generated Fast DDS profile.

Fast DDS in the installed wheel has no DDS Security, so a graph that spans hosts over an untrusted network runs over
an authenticated, encrypted tunnel (WireGuard: ``docs/deploy.md``), and DDS must use the tunnel's interface and
nothing else. :func:`interface_profile` writes the project's loopback profile
(:data:`~ift_ros.ros_env.FASTDDS_LOOPBACK_PROFILE`) with 127.0.0.1 replaced by the interface's address: UDPv4
sockets on that address only (interface whitelist), discovery by unicast to this host's and the tunnel peers'
addresses (static peers), no multicast, no shared memory. Its discovery and writer settings stay the loopback
profile's, so the two cannot drift.

:func:`check_interface` refuses to open the graph where it would not stay on the named interface: an interface this
host does not have, one without an IPv4 address, a peer that is not an IPv4 address, or a peer that this host's
routes reach through another interface. Nothing here imports rclpy; the checks only ask the kernel (an ``ioctl``,
and a UDP socket's ``connect``, which sends nothing).
"""

from __future__ import annotations

import fcntl
import hashlib
import ipaddress
import os
import socket
import struct
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from ift_ros.ros.errors import InterfaceError
from ift_ros.ros_env import FASTDDS_LOOPBACK_PROFILE

PROFILES_XMLNS = "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"
_NS = {"f": PROFILES_XMLNS}
_SIOCGIFADDR = 0x8915  # <linux/sockios.h>
_SIOCGIFNETMASK = 0x891B
PROFILE_DIR = Path(tempfile.gettempdir()) / f"ift_ros_profiles_{os.getuid()}"
"""Where generated profiles go: one file per content, so processes that generate the same one share it; the
directory is this user's own (mode 0700), so no other user can swap a profile under a node."""


UDP_IP_HEADERS = 28
"""Bytes of the IPv4 (20) and UDP (8) headers in front of every DDS datagram."""
MAX_DATAGRAM = 65500
"""Fast DDS's largest UDPv4 message, bytes (its default ``maxMessageSize``)."""


@dataclass(frozen=True)
class BoundInterface:
    """The interface DDS is bound to, checked: its name, its IPv4 address and network, its MTU, the tunnel peers."""

    name: str
    address: ipaddress.IPv4Interface
    peers: tuple[ipaddress.IPv4Address, ...]
    mtu: int = 1420
    """Bytes (WireGuard's default). DDS datagrams are cut to fit it (:func:`profile_xml`)."""

    def describe(self) -> str:
        """One line for the launcher's log: ``interface wg0 (10.77.0.1/24), tunnel peers 10.77.0.2``."""
        return f"interface {self.name} ({self.address}), tunnel peers {', '.join(map(str, self.peers))}"


def _ioctl_address(sock: socket.socket, request: int, name: str) -> ipaddress.IPv4Address:
    packed = fcntl.ioctl(sock.fileno(), request, struct.pack("256s", name.encode()[:15]))
    return ipaddress.IPv4Address(packed[20:24])  # struct ifreq: 16-byte name, then sockaddr_in (family, port, addr)


def interface_address(name: str) -> ipaddress.IPv4Interface:
    """The IPv4 address and network of interface ``name`` on this host (in this network namespace).

    Raises
    ------
    InterfaceError
        If there is no such interface (the message lists the ones there are), or it has no IPv4 address.
    """
    names = sorted(n for _, n in socket.if_nameindex())
    if not name or name not in names:
        raise InterfaceError(f"interface {name!r}: this host has no such interface (it has: {', '.join(names)})")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        try:
            address = _ioctl_address(sock, _SIOCGIFADDR, name)
            netmask = _ioctl_address(sock, _SIOCGIFNETMASK, name)
        except OSError as exc:
            raise InterfaceError(f"interface {name!r} has no IPv4 address ({exc.strerror})") from None
    return ipaddress.IPv4Interface(f"{address}/{netmask}")


def _source_for(peer: ipaddress.IPv4Address) -> str:
    """The local address this host's routes send to ``peer`` from (a UDP ``connect`` picks it; nothing is sent)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        try:
            sock.connect((str(peer), 7400))
        except OSError as exc:
            return f"none ({exc.strerror})"
        return str(sock.getsockname()[0])


def parse_peers(static_peers: str) -> tuple[ipaddress.IPv4Address, ...]:
    """``;``-separated IPv4 addresses (as ``ROS_STATIC_PEERS`` has them) as addresses; empty entries are skipped.

    Raises
    ------
    InterfaceError
        For an entry that is not an IPv4 address (a host name could resolve to an address off the tunnel).
    """
    peers = []
    for entry in (e.strip() for e in static_peers.split(";")):
        if not entry:
            continue
        try:
            peers.append(ipaddress.IPv4Address(entry))
        except ValueError:
            raise InterfaceError(f"tunnel peer {entry!r}: must be an IPv4 address on the tunnel") from None
    return tuple(peers)


def check_interface(name: str, static_peers: str) -> BoundInterface:
    """Check that DDS can be bound to interface ``name`` with the tunnel peers ``static_peers`` (``;``-separated
    IPv4 addresses), every one reached through that interface.

    Raises
    ------
    InterfaceError
        If the interface is absent or has no IPv4 address, no peer is given, a peer is not an IPv4 address, or a
        peer is reached through another interface (it would be reached outside the tunnel).
    """
    address = interface_address(name)
    peers = parse_peers(static_peers)
    if not peers:
        raise InterfaceError(
            f"interface {name!r}: name the tunnel peers' addresses (--static-peers), e.g. the other end of {name}"
        )
    for peer in peers:
        if peer == address.ip:
            raise InterfaceError(f"tunnel peer {peer} is this host's own address on {name}")
        source = _source_for(peer)
        if source != str(address.ip):
            raise InterfaceError(
                f"tunnel peer {peer} is not reached through {name} ({address}): this host's routes send to it from "
                f"{source}; DDS on {name} only would not reach it, and opening another interface is refused"
            )
    try:
        mtu = int(Path(f"/sys/class/net/{name}/mtu").read_text())
    except (OSError, ValueError):
        mtu = BoundInterface.mtu
    return BoundInterface(name, address, peers, mtu)


def _set_addresses(parent: ET.Element, where: str, addresses: list[str]) -> None:
    """Replace the locators of list ``where`` under ``parent`` by UDPv4 locators at ``addresses``."""
    lst = parent.find(f"f:{where}", _NS)
    if lst is None:
        raise InterfaceError(f"{FASTDDS_LOOPBACK_PROFILE} has no {where}: cannot derive the interface profile")
    for child in list(lst):
        lst.remove(child)
    for a in addresses:
        locator = ET.SubElement(lst, f"{{{PROFILES_XMLNS}}}locator")
        ET.SubElement(ET.SubElement(locator, f"{{{PROFILES_XMLNS}}}udpv4"), f"{{{PROFILES_XMLNS}}}address").text = a


def profile_xml(bound: BoundInterface) -> str:
    """The Fast DDS profile (XML text) that keeps a participant on ``bound``'s interface: the loopback profile with
    127.0.0.1 replaced by the interface's address in the whitelist and the discovery locators, and the tunnel peers
    added to the initial peers."""
    ET.register_namespace("", PROFILES_XMLNS)
    root = ET.parse(FASTDDS_LOOPBACK_PROFILE).getroot()
    own = str(bound.address.ip)
    whitelist = root.findall("f:transport_descriptors/f:transport_descriptor/f:interfaceWhiteList", _NS)
    builtin = root.find("f:participant/f:rtps/f:builtin", _NS)
    if len(whitelist) != 1 or builtin is None:
        raise InterfaceError(f"{FASTDDS_LOOPBACK_PROFILE}: not the expected layout (one whitelist, one participant)")
    for tid in root.iter(f"{{{PROFILES_XMLNS}}}transport_id"):
        tid.text = f"ift_ros_{bound.name}_udp"
    for participant in root.findall("f:participant", _NS):
        participant.set("profile_name", f"ift_ros_{bound.name}_participant")
    for address in whitelist[0]:
        whitelist[0].remove(address)
    ET.SubElement(whitelist[0], f"{{{PROFILES_XMLNS}}}address").text = own
    # datagrams that fit the interface's MTU: no IP fragments, so a lost packet costs one DDS fragment, which the
    # reliable protocol repairs alone, not a whole 64 kB datagram (see docs/deploy.md for what was measured)
    descriptor = root.find("f:transport_descriptors/f:transport_descriptor", _NS)
    assert descriptor is not None
    size = ET.Element(f"{{{PROFILES_XMLNS}}}maxMessageSize")
    size.text = str(min(bound.mtu - UDP_IP_HEADERS, MAX_DATAGRAM))
    descriptor.insert(list(descriptor).index(whitelist[0]) + 1, size)
    _set_addresses(builtin, "metatrafficUnicastLocatorList", [own])
    _set_addresses(builtin, "initialPeersList", [own, *map(str, bound.peers)])  # this host's processes, then peers
    root.insert(
        0,
        ET.Comment(
            f" Generated by ift_ros.ros.interface_profile from {FASTDDS_LOOPBACK_PROFILE.name} for "
            f"{bound.describe()}: UDPv4 on {own} only, discovery by unicast to these addresses, no multicast, no "
            "shared memory. "
        ),
    )
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8" ?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def interface_profile(bound: BoundInterface, directory: Path | None = None) -> Path:
    """Write :func:`profile_xml` for ``bound`` (atomically, named by its content) and return the file.

    ``directory`` defaults to :data:`PROFILE_DIR`.
    """
    text = profile_xml(bound)
    directory = PROFILE_DIR if directory is None else directory
    directory.mkdir(mode=0o700, parents=True, exist_ok=True)
    st = directory.stat()
    if st.st_uid != os.getuid() or st.st_mode & 0o022:
        raise InterfaceError(f"{directory}: not this user's own directory (owner {st.st_uid}, mode {st.st_mode:o})")
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    path = directory / f"fastdds_{bound.name}_{digest}.xml"
    if not path.is_file() or path.read_text() != text:
        tmp = directory / f".{path.name}.{os.getpid()}"
        tmp.write_text(text)
        os.replace(tmp, path)
    return path

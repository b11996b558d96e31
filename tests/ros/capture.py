"""A packet capture on an emulated host's link: ``tcpdump`` to a pcap file, read back as IPv4 packets.

:class:`Capture` starts tcpdump inside a host's network namespace and waits for it to say it listens (the event
that proves it captures); stopping it (SIGINT) makes it flush the file and print how many packets the kernel
dropped. :func:`read_pcap` parses the classic pcap format (Ethernet frames) without any library.
"""

from __future__ import annotations

import re
import signal
import struct
import subprocess
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

from ift_ros.ros.tools.hosts import Host

SNAPLEN = 128
"""Bytes kept of each frame: the Ethernet, IPv4 and UDP headers and the first bytes of the payload (where an RTPS
message starts with ``RTPS`` and a WireGuard one with its type), not the rest."""
RTPS_MAGIC = b"RTPS"


@dataclass(frozen=True)
class Packet:
    """One captured frame, as far as the snap length shows it."""

    ethertype: int
    src: str = ""
    dst: str = ""
    proto: int = -1
    """IPv4 protocol number (1 ICMP, 17 UDP), -1 for a frame that is not IPv4."""
    fragment: bool = False
    """A later fragment of a fragmented datagram: it carries no UDP header."""
    sport: int = -1
    dport: int = -1
    payload: bytes = b""
    """The start of the UDP (or ICMP) payload."""
    length: int = 0
    """The frame's length on the wire, bytes."""


def read_pcap(path: Path) -> Iterator[Packet]:
    """The frames of a classic pcap file of Ethernet frames (link type 1), microsecond or nanosecond stamps."""
    data = path.read_bytes()
    magic = data[:4]
    if magic in (b"\xd4\xc3\xb2\xa1", b"\x4d\x3c\xb2\xa1"):
        endian = "<"
    elif magic in (b"\xa1\xb2\xc3\xd4", b"\xa1\xb2\x3c\x4d"):
        endian = ">"
    else:
        raise ValueError(f"{path}: not a pcap file")
    (linktype,) = struct.unpack(endian + "I", data[20:24])
    if linktype != 1:
        raise ValueError(f"{path}: link type {linktype}, not Ethernet")
    off = 24
    while off + 16 <= len(data):
        _, _, caplen, wirelen = struct.unpack(endian + "IIII", data[off : off + 16])
        frame = data[off + 16 : off + 16 + caplen]
        off += 16 + caplen
        yield _parse(frame, wirelen)


def _parse(frame: bytes, wirelen: int) -> Packet:
    (ethertype,) = struct.unpack("!H", frame[12:14])
    if ethertype != 0x0800 or len(frame) < 34:
        return Packet(ethertype, length=wirelen)
    ip = frame[14:]
    ihl = (ip[0] & 0x0F) * 4
    proto = ip[9]
    (flags_offset,) = struct.unpack("!H", ip[6:8])
    src, dst = ".".join(map(str, ip[12:16])), ".".join(map(str, ip[16:20]))
    if flags_offset & 0x1FFF:  # a later fragment: no transport header
        return Packet(ethertype, src, dst, proto, fragment=True, payload=ip[ihl:], length=wirelen)
    body = ip[ihl:]
    if proto == 17 and len(body) >= 8:
        sport, dport = struct.unpack("!HH", body[:4])
        return Packet(ethertype, src, dst, proto, sport=sport, dport=dport, payload=body[8:], length=wirelen)
    return Packet(ethertype, src, dst, proto, payload=body, length=wirelen)


class Capture:
    """``tcpdump`` on ``host``'s link into ``path`` (promiscuous: every frame the link delivers to it)."""

    def __init__(self, host: Host, path: Path) -> None:
        self.host = host
        self.path = path
        self.dropped = -1
        """Packets the kernel dropped (tcpdump's count at the end), -1 before :meth:`stop`."""
        self._log = tempfile.TemporaryFile()  # noqa: SIM115 (closed by stop())
        self.proc = subprocess.Popen(
            host.command(["tcpdump", "-i", host.link, "-n", "-U", "-s", str(SNAPLEN), "-w", str(path)]),
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=self._log,
        )
        deadline = time.monotonic() + 30.0
        while b"listening on" not in self._text().encode():
            if self.proc.poll() is not None or time.monotonic() > deadline:
                said = self._text()
                self.stop()
                raise RuntimeError(f"tcpdump on {host.netns}/{host.link} did not start: {said}")
            time.sleep(0.02)  # tcpdump says it listens on stderr; no other event to wait on

    def _text(self) -> str:
        self._log.seek(0)
        return self._log.read().decode(errors="replace")

    def stop(self) -> None:
        """SIGINT, then wait for tcpdump to flush the file and report; killed if it does not end in 10 s."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10.0)
        m = re.search(r"(\d+) packets dropped by kernel", self._text())
        self.dropped = int(m.group(1)) if m else -1
        self._log.close()

    def __enter__(self) -> Capture:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if not self._log.closed:
            self.stop()

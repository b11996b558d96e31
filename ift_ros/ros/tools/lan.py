"""Three hosts on one untrusted link, two of them joined by a WireGuard tunnel (needs root, ``wireguard-go``, ``wg``).

The real-time box (``rt``), the workstation (``ws``) and an intruder (``intruder``) are Linux network namespaces,
each with its loopback and one veth to a bridge that lives in a fourth namespace (``br``). The bridge forgets every
address at once (``ageing_time 0``), so it floods every frame to every port like a hub: the intruder sees all the
traffic of the link, as on a shared medium. Link addresses ``10.213.N.1`` (rt), ``.2`` (ws), ``.3`` (intruder).

:meth:`Lan.create` then joins rt and ws by WireGuard (Debian's userspace ``wireguard-go``, keys from ``wg genkey``):
tunnel interfaces ``iwr<tag>`` and ``iww<tag>``, addresses ``10.214.N.1/24`` and ``.2/24``, UDP port 51820 on the
link. What ``docs/deploy.md`` tells an administrator to do on a real machine is done here too: packets that arrive
on the link for a tunnel address are dropped (an ``ip rule`` blackhole), since Linux otherwise accepts them on any
interface (weak host model) and a host on the link could reach the graph's sockets by sending to the tunnel address.
IPv6 is off on the link, so nothing but IPv4 and ARP crosses it.

:class:`Lan` is a context manager that stops the tunnel daemons and removes every namespace (and with them the
links) on exit, also when the body fails. Used by ``tests/ros/test_tunnel.py`` and ``benchmarks/bench_hosts.py``.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import IO

from ift_ros.ros.errors import HostsError
from ift_ros.ros.tools.hosts import Host, _ip

WG_PORT = 51820
"""WireGuard's UDP port on the link (its usual one)."""
UAPI_DIR = Path("/var/run/wireguard")
"""Where ``wireguard-go`` opens its control socket ``<interface>.sock`` once the interface exists."""
TOOLS = ("wireguard-go", "wg")
TXQUEUELEN = 10000
"""Packets the kernel queues for the userspace daemon on the tunnel interface (500 by default): a DDS burst (a
stage's answer, megabytes) waits there instead of being dropped while ``wireguard-go`` encrypts."""


class ToolsMissingError(HostsError):
    """``wireguard-go`` or ``wg`` is not installed (``scripts/setup`` installs them as root)."""


@dataclass
class TunnelEnd:
    """One host's end of the tunnel: its interface, its tunnel address, its key pair and its daemon."""

    host: Host
    interface: str
    address: str
    private_key: str = field(default="", repr=False)
    public_key: str = ""
    daemon: subprocess.Popen[bytes] | None = field(default=None, repr=False)
    log: IO[bytes] | None = field(default=None, repr=False)
    """The daemon's stderr: a file, not a pipe, so that a chatty daemon never blocks on it."""


def _die_with_parent() -> None:
    """In the child, before exec: SIGTERM when the process that started it dies (a killed test run leaves no
    daemon; ``ip netns exec`` execs the daemon, which keeps the setting)."""
    import ctypes

    pr_set_pdeathsig = 1
    ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, signal.SIGTERM)


def _run(cmd: list[str], stdin: str = "") -> str:
    try:
        proc = subprocess.run(cmd, input=stdin, capture_output=True, text=True, timeout=10.0, check=False)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise HostsError(f"{' '.join(cmd)}: {exc}") from None
    if proc.returncode != 0:
        raise HostsError(f"{' '.join(cmd)}: {proc.stderr.strip() or f'exit {proc.returncode}'}")
    return proc.stdout.strip()


@dataclass
class Lan:
    """The real-time box, the workstation and an intruder on one flooding bridge; rt and ws joined by WireGuard.

    Parameters
    ----------
    tag : str
        Part of every name (default: this process's pid), so that parallel runs never share one.
    subnet : int
        ``N`` of the link's ``10.213.N.0/24`` and the tunnel's ``10.214.N.0/24`` (default from the pid, 1..250).
    tunnel : bool
        Join rt and ws by the tunnel (default); without it, the three hosts share the bare link.
    """

    tag: str = field(default_factory=lambda: str(os.getpid()))
    subnet: int = field(default_factory=lambda: os.getpid() % 250 + 1)
    tunnel: bool = True
    rt: Host = field(init=False)
    ws: Host = field(init=False)
    intruder: Host = field(init=False)
    bridge_netns: str = field(init=False)
    rt_tunnel: TunnelEnd = field(init=False)
    ws_tunnel: TunnelEnd = field(init=False)
    _made: list[str] = field(default_factory=list, init=False)

    def __post_init__(self) -> None:
        if not 1 <= self.subnet <= 254:
            raise HostsError(f"subnet {self.subnet}: must be in 1..254")
        n, t = self.subnet, self.tag
        # names apart from TwoHosts' (ift<tag>rt, ivr<tag>): both can exist at once (benchmarks/bench_hosts.py)
        self.rt = Host(f"ifl{t}rt", f"ilr{t}"[:15], f"10.213.{n}.1")
        self.ws = Host(f"ifl{t}ws", f"ilw{t}"[:15], f"10.213.{n}.2")
        self.intruder = Host(f"ifl{t}ix", f"ilx{t}"[:15], f"10.213.{n}.3")
        self.bridge_netns = f"ifl{t}br"
        self.rt_tunnel = TunnelEnd(self.rt, f"iwr{t}"[:15], f"10.214.{n}.1")
        self.ws_tunnel = TunnelEnd(self.ws, f"iww{t}"[:15], f"10.214.{n}.2")

    @property
    def hosts(self) -> tuple[Host, Host, Host]:
        return (self.rt, self.ws, self.intruder)

    @property
    def tunnel_subnet(self) -> str:
        return f"10.214.{self.subnet}.0/24"

    def create(self) -> Lan:
        """Make the namespaces, the bridge, the links and (:attr:`tunnel`) the WireGuard tunnel; on any failure,
        remove what was made and raise :class:`HostsError` (:class:`ToolsMissingError` when the tools are absent)."""
        missing = [t for t in TOOLS if shutil.which(t) is None] if self.tunnel else []
        if missing:
            raise ToolsMissingError(f"{', '.join(missing)} not installed (scripts/setup installs them as root)")
        try:
            for netns in (self.bridge_netns, *(h.netns for h in self.hosts)):
                _ip("netns", "add", netns)
                self._made.append(netns)
            self._no_ipv6(self.bridge_netns)  # the bridge's own ports would send IPv6 neighbour discovery
            _ip("-n", self.bridge_netns, "link", "add", "br0", "type", "bridge", "ageing_time", "0")
            _ip("-n", self.bridge_netns, "link", "set", "br0", "up")
            for h in self.hosts:
                port = "ib" + h.link[2:]
                _ip("link", "add", h.link, "type", "veth", "peer", "name", port)
                _ip("link", "set", port, "netns", self.bridge_netns)
                _ip("link", "set", h.link, "netns", h.netns)
                _ip("-n", self.bridge_netns, "link", "set", port, "master", "br0", "up")
                self._no_ipv6(h.netns)
                _ip("-n", h.netns, "addr", "add", f"{h.address}/24", "dev", h.link)
                _ip("-n", h.netns, "link", "set", "lo", "up")
                _ip("-n", h.netns, "link", "set", h.link, "up")
                # multicast (an intruder's SUBNET discovery) leaves through the link: there is no other route
                _ip("-n", h.netns, "route", "add", "224.0.0.0/4", "dev", h.link)
            if self.tunnel:
                self._tunnel()
        except HostsError:
            self.remove()
            raise
        return self

    @staticmethod
    def _no_ipv6(netns: str) -> None:
        if not Path("/proc/sys/net/ipv6").is_dir():
            return  # a kernel without IPv6 sends none
        for conf in ("all", "default"):
            _run(["ip", "netns", "exec", netns, "sh", "-c", f"echo 1 > /proc/sys/net/ipv6/conf/{conf}/disable_ipv6"])

    def _tunnel(self) -> None:
        ends = (self.rt_tunnel, self.ws_tunnel)
        for end in ends:
            end.private_key = _run(["wg", "genkey"])
            end.public_key = _run(["wg", "pubkey"], stdin=end.private_key + "\n")
            (UAPI_DIR / f"{end.interface}.sock").unlink(missing_ok=True)  # a stale one from a killed run
            end.log = tempfile.TemporaryFile()  # noqa: SIM115 (closed by remove())
            end.daemon = subprocess.Popen(
                end.host.command(["wireguard-go", "--foreground", end.interface]),
                stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL,
                stderr=end.log,
                preexec_fn=_die_with_parent,
            )
        for end in ends:
            self._wait_for_daemon(end)
        for end, other in ((self.rt_tunnel, self.ws_tunnel), (self.ws_tunnel, self.rt_tunnel)):
            h = end.host
            _run(
                h.command(["wg", "set", end.interface, "private-key", "/dev/stdin", "listen-port", str(WG_PORT),
                           "peer", other.public_key, "allowed-ips", f"{other.address}/32",
                           "endpoint", f"{other.host.address}:{WG_PORT}"]),
                stdin=end.private_key + "\n",
            )  # fmt: skip
            _ip("-n", h.netns, "addr", "add", f"{end.address}/24", "dev", end.interface)
            _ip("-n", h.netns, "link", "set", end.interface, "txqueuelen", str(TXQUEUELEN), "up")
            # weak host model: the kernel would accept a packet for the tunnel address arriving on the link
            _ip("-n", h.netns, "rule", "add", "pref", "10", "iif", h.link, "to", self.tunnel_subnet, "blackhole")
            _ip("-n", h.netns, "rule", "add", "pref", "20", "lookup", "local")
            _ip("-n", h.netns, "rule", "del", "pref", "0")  # the local table after the blackhole, not before

    @staticmethod
    def _wait_for_daemon(end: TunnelEnd, timeout_s: float = 30.0) -> None:
        """Until the daemon's control socket exists (it has made the interface), or it exits, or ``timeout_s``."""
        sock = UAPI_DIR / f"{end.interface}.sock"
        deadline = time.monotonic() + timeout_s
        assert end.daemon is not None
        while not sock.exists():
            if end.daemon.poll() is not None:
                err = ""
                if end.log is not None:
                    end.log.seek(0)
                    err = end.log.read().decode(errors="replace")
                raise HostsError(f"wireguard-go {end.interface} exited ({end.daemon.returncode}): {err.strip()}")
            if time.monotonic() > deadline:
                raise HostsError(f"wireguard-go {end.interface}: no control socket after {timeout_s:g} s")
            time.sleep(0.02)  # polling a file the daemon makes; no event to wait on

    def remove(self) -> None:
        """Stop the tunnel daemons, delete every namespace (the links go with them); what is gone is skipped."""
        for end in (self.rt_tunnel, self.ws_tunnel):
            if end.daemon is not None:
                end.daemon.terminate()
                try:
                    end.daemon.wait(timeout=10.0)
                except subprocess.TimeoutExpired:
                    end.daemon.kill()
                    end.daemon.wait(timeout=10.0)
                end.daemon = None
            if end.log is not None:
                end.log.close()
                end.log = None
            (UAPI_DIR / f"{end.interface}.sock").unlink(missing_ok=True)
        for netns in reversed(self._made):
            with contextlib.suppress(HostsError):
                _ip("netns", "del", netns)
        self._made.clear()

    def __enter__(self) -> Lan:
        return self.create()

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.remove()

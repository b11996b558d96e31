"""Two hosts emulated on one machine: two Linux network namespaces joined by a veth pair (needs root).

The real-time box (stage, controller) runs in one namespace, the workstation (orchestrator, tuner, recorder) in the
other; each has its loopback and one end of the link, ``10.211.N.1/24`` and ``10.211.N.2/24``, and nothing else:
no route out, so DDS traffic between them crosses the link and goes nowhere else. Names carry the creating
process's pid (``ift<pid>rt``, ``ift<pid>ws``) so parallel runs do not clash. :class:`TwoHosts` is a context
manager that removes both namespaces (and with them the link) on exit, also when the body fails.

Used by ``tests/ros/test_two_hosts.py`` and ``benchmarks/bench_hosts.py``.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
from collections.abc import Sequence
from dataclasses import dataclass, field
from types import TracebackType

from ift_ros.ros.errors import HostsError


def _ip(*args: str) -> None:
    try:
        proc = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=10.0, check=False)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise HostsError(f"ip {' '.join(args)}: {exc}") from None
    if proc.returncode != 0:
        raise HostsError(f"ip {' '.join(args)}: {proc.stderr.strip() or f'exit {proc.returncode}'}")


@dataclass
class Host:
    """One emulated host: its network namespace, its end of the link and that end's address."""

    netns: str
    link: str
    address: str

    def command(self, cmd: Sequence[str]) -> list[str]:
        """``cmd`` run inside this host's namespace (``ip netns exec`` execs it: the pid is the command's)."""
        return ["ip", "netns", "exec", self.netns, *cmd]

    def link_bytes(self) -> tuple[int, int]:
        """Bytes (received, sent) on this host's end of the link so far."""
        out = subprocess.run(
            ["ip", "netns", "exec", self.netns, "cat", f"/sys/class/net/{self.link}/statistics/rx_bytes",
             f"/sys/class/net/{self.link}/statistics/tx_bytes"],
            capture_output=True, text=True, timeout=10.0, check=True,
        ).stdout.split()  # fmt: skip
        return int(out[0]), int(out[1])


@dataclass
class TwoHosts:
    """The real-time box (``rt``) and the workstation (``ws``) joined by a veth pair.

    Parameters
    ----------
    tag : str
        Part of every name (default: this process's pid), so that parallel runs never share one.
    subnet : int
        ``N`` of the link's ``10.211.N.0/24`` (default from the pid, 1..250).
    """

    tag: str = field(default_factory=lambda: str(os.getpid()))
    subnet: int = field(default_factory=lambda: os.getpid() % 250 + 1)
    rt: Host = field(init=False)
    ws: Host = field(init=False)
    _made: list[str] = field(default_factory=list, init=False)

    def __post_init__(self) -> None:
        if not 1 <= self.subnet <= 254:
            raise HostsError(f"subnet {self.subnet}: must be in 1..254")
        self.rt = Host(f"ift{self.tag}rt", f"ivr{self.tag}"[:15], f"10.211.{self.subnet}.1")
        self.ws = Host(f"ift{self.tag}ws", f"ivw{self.tag}"[:15], f"10.211.{self.subnet}.2")

    def create(self) -> TwoHosts:
        """Make both namespaces and the link; on any failure, remove what was made and raise :class:`HostsError`."""
        try:
            for h in (self.rt, self.ws):
                _ip("netns", "add", h.netns)
                self._made.append(h.netns)
            _ip("link", "add", self.rt.link, "type", "veth", "peer", "name", self.ws.link)
            for h in (self.rt, self.ws):
                _ip("link", "set", h.link, "netns", h.netns)
                _ip("-n", h.netns, "addr", "add", f"{h.address}/24", "dev", h.link)
                _ip("-n", h.netns, "link", "set", "lo", "up")
                _ip("-n", h.netns, "link", "set", h.link, "up")
                # multicast (SUBNET discovery) leaves through the link: the namespace has no other route
                _ip("-n", h.netns, "route", "add", "224.0.0.0/4", "dev", h.link)
        except HostsError:
            self.remove()
            raise
        return self

    def shape(self, rate_mbit: float) -> None:
        """Shape both ends of the link to ``rate_mbit`` Mbit/s with a token bucket (``tc qdisc ... tbf``: burst 64 kB,
        packets queued up to 1 s), as a slow link between the two machines is.

        Raises
        ------
        HostsError
            If ``tc`` refuses (or the rate is not positive).
        """
        if not rate_mbit > 0.0:
            raise HostsError(f"rate {rate_mbit} Mbit/s: must be > 0")
        for h in (self.rt, self.ws):
            cmd = ["tc", "qdisc", "replace", "dev", h.link, "root", "tbf", "rate", f"{rate_mbit:g}mbit"]
            try:
                proc = subprocess.run(
                    h.command([*cmd, "burst", "64kb", "latency", "1000ms"]), capture_output=True, text=True, timeout=10
                )
            except (OSError, subprocess.TimeoutExpired) as exc:
                raise HostsError(f"{' '.join(cmd)}: {exc}") from None
            if proc.returncode != 0:
                raise HostsError(f"{' '.join(cmd)}: {proc.stderr.strip() or f'exit {proc.returncode}'}")

    def remove(self) -> None:
        """Delete both namespaces (the veth pair goes with them); what is already gone is skipped."""
        for netns in reversed(self._made):
            with contextlib.suppress(HostsError):
                _ip("netns", "del", netns)
        self._made.clear()

    def __enter__(self) -> TwoHosts:
        return self.create()

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.remove()

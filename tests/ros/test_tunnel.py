"""Two hosts over an untrusted link: a WireGuard tunnel, DDS on the tunnel only, and an intruder on the same link.

Three network namespaces on one flooding bridge (:mod:`ift_ros.ros.tools.lan`): the real-time box and the
workstation, joined by WireGuard, start their parts of the graph with ``--interface <tunnel>`` and the other end's
tunnel address as static peer, and tune a campaign across the tunnel; it must be the single-host one (the offline
campaign, same seed) to 1e-9. Meanwhile the intruder, on the same link, runs a stock rclpy client (rmw's own
transports, no project profile) on every discovery setting it can try: it must discover no node and find no
service, while the same client on the workstation, on the tunnel, finds the graph (so the client can find it, and
how fast). A capture on the intruder's port (the bridge floods every frame to it) must show nothing of the two
hosts but WireGuard packets between them, ARP, and ICMP errors answering the intruder's own probes; no RTPS.
The namespaces and every process are removed by the fixtures and contexts, also when the test fails; where the
kernel or the user may not make them, the test is skipped.
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.ros

from ift_ros.core.scenario import load_scenario  # noqa: E402
from ift_ros.core.tune.campaign import run_campaign  # noqa: E402
from ift_ros.ros.errors import HostsError  # noqa: E402
from ift_ros.ros.tools.lan import WG_PORT, Lan, ToolsMissingError  # noqa: E402
from ift_ros.testing.domains import pool  # noqa: E402
from ift_ros.testing.graphs import cli_tune, graph_env, launched  # noqa: E402
from tests.ros.capture import RTPS_MAGIC, Capture, Packet, read_pcap  # noqa: E402
from tests.ros.test_security import shm_files, udp_addresses  # noqa: E402

SCENARIO = "mass_damper_quick"
"""Feedforward tuning, 1 s experiments: see docs/deploy.md for what a constrained wafer-stage campaign (its 20 s FRF
experiment) did over userspace WireGuard on a loaded machine."""
ITERATIONS = 3
INTRUDER_WINDOW_S = 20.0
"""How long each intruder client looks for the graph, s: many times what the same client on the tunnel needs."""

PROBE = """
import json, sys, time
import rclpy
from rcl_interfaces.srv import GetParameters
window_s, stop_when_found = float(sys.argv[1]), sys.argv[2] == "1"
rclpy.init()
node = rclpy.create_node("probe")
services = ("/controller/get_parameters", "/stage/get_parameters", "/tuner/get_parameters")
clients = {s: node.create_client(GetParameters, s) for s in services}
t0 = time.monotonic()
nodes, ready, found_s = set(), set(), None
while time.monotonic() - t0 < window_s:
    rclpy.spin_once(node, timeout_sec=0.1)
    nodes |= {ns.rstrip("/") + "/" + n for n, ns in node.get_node_names_and_namespaces()} - {"/probe"}
    ready |= {s for s, c in clients.items() if c.service_is_ready()}
    if found_s is None and len(ready) == len(services):
        found_s = time.monotonic() - t0
        if stop_when_found:
            break
kp = None
if "/controller/get_parameters" in ready:
    fut = clients["/controller/get_parameters"].call_async(GetParameters.Request(names=["kp"]))
    rclpy.spin_until_future_complete(node, fut, timeout_sec=10.0)
    kp = fut.result().values[0].double_value if fut.done() else None
print(json.dumps({"nodes": sorted(nodes), "services": sorted(ready), "found_s": found_s, "kp": kp}))
"""


@pytest.fixture
def lan() -> Iterator[Lan]:
    """The three hosts and the tunnel, removed afterwards (also on failure); skipped where they cannot be made."""
    if os.geteuid() != 0:
        pytest.skip("network namespaces need root")
    lan = Lan()
    try:
        lan.create()
    except ToolsMissingError:
        raise  # not the kernel's refusal: scripts/setup installs the tools
    except HostsError as exc:
        pytest.skip(f"the kernel refused the emulated hosts: {exc}")
    try:
        yield lan
    finally:
        lan.remove()


def stock_env(domain_id: int, **settings: str) -> dict[str, str]:
    """A stock ROS 2 client's environment: rmw_fastrtps's own transports (no project profile), ``settings`` set."""
    env = {k: v for k, v in graph_env(domain_id).items() if not k.endswith("_DEFAULT_PROFILES_FILE")}
    env.pop("ROS_STATIC_PEERS", None)
    return {**env, **settings}


def probe(command: list[str], env: dict[str, str], window_s: float, stop_when_found: bool) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [*command, sys.executable, "-c", PROBE, str(window_s), "1" if stop_when_found else "0"],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def finish(proc: subprocess.Popen[str], timeout_s: float) -> dict[str, object]:
    try:
        out, err = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
    assert proc.returncode == 0, (out, err)
    return dict(json.loads(out.strip().splitlines()[-1]))


DOMAIN_ID = (pool() or range(17, 18))[0]
"""Every participant of this test runs inside the test's own namespaces, which no other graph reaches: it needs no
lock of the machine-wide pool (ift_ros/testing/domains.py), which other test runs may hold whole; it keeps to the
run's ``IFT_ROS_TEST_DOMAINS`` if one is given."""


def test_a_campaign_through_the_tunnel_and_nothing_for_the_intruder(lan: Lan, tmp_path: Path) -> None:
    domain_id = DOMAIN_ID
    rt, ws, ix = lan.rt, lan.ws, lan.intruder
    rt_end, ws_end = lan.rt_tunnel, lan.ws_tunnel
    # the intruder may route to the tunnel addresses over the link too (the hosts drop what arrives that way)
    subprocess.run(ix.command(["ip", "route", "add", lan.tunnel_subnet, "dev", ix.link]), check=True, timeout=10)
    intruder_settings = {
        "localhost": {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"},
        "subnet": {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"},
        "static_peers_link": {
            "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
            "ROS_STATIC_PEERS": f"{rt.address};{ws.address}",
        },
        "static_peers_tunnel": {
            "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET",
            "ROS_STATIC_PEERS": f"{rt_end.address};{ws_end.address}",
        },
    }
    ws_args = ("--scenario", SCENARIO, "--interface", ws_end.interface, "--static-peers", rt_end.address)
    rt_args = ("--scenario", SCENARIO, "--interface", rt_end.interface, "--static-peers", ws_end.address)
    probes: list[subprocess.Popen[str]] = []
    try:
        with (
            Capture(ix, tmp_path / "link.pcap") as capture,
            launched(domain_id, "--nodes", "orchestrator,tuner,recorder", *ws_args, prefix=ws.command([])) as gws,
            launched(domain_id, "--nodes", "stage,controller", *rt_args, prefix=rt.command([])) as grt,
        ):
            assert gws.wait_for_line("peers up: /stage, /controller", 60.0), gws.text[-3000:]
            assert f"DDS on interface {ws_end.interface}" in gws.text, gws.text[-3000:]
            intruders = {
                name: probe(ix.command([]), stock_env(domain_id, **s), INTRUDER_WINDOW_S, False)
                for name, s in intruder_settings.items()
            }
            probes += intruders.values()
            on_tunnel = probe(
                ws.command([]),
                {**graph_env(domain_id), **_interface_env(ws_end.interface, rt_end.address, ws.command([]))},
                60.0,
                True,
            )
            probes.append(on_tunnel)
            tune = ("--iterations", str(ITERATIONS), "--mode", "feedforward")
            bind = ("--interface", ws_end.interface, "--static-peers", rt_end.address)
            code, res, out = cli_tune(domain_id, *tune, *bind, tmp=tmp_path, prefix=ws.command([]))
            legit = finish(on_tunnel, 90.0)
            seen = {name: finish(p, INTRUDER_WINDOW_S + 60.0) for name, p in intruders.items()}
            for name, pid in {**gws.node_pids, **grt.node_pids}.items():
                own = ws_end.address if name in gws.node_pids else rt_end.address
                bound = udp_addresses(pid)
                assert bound and set(bound) == {own}, (name, bound)  # the tunnel's address only
                assert shm_files(pid) == [], name
    finally:
        for p in probes:
            if p.poll() is None:
                p.kill()
                p.wait(timeout=10)
    # the campaign across the tunnel is the single-host one
    assert code == 0, out
    sc = load_scenario(SCENARIO)
    single_host = run_campaign(sc.rig(), dataclasses.replace(sc.campaign, iterations=ITERATIONS))
    hist = np.vstack([res["history"][0]["parameters"], *[r["parameters_next"] for r in res["history"]]])
    np.testing.assert_allclose(hist, single_host.rho_history, rtol=1e-9, atol=0)
    # the same stock client finds the graph on the tunnel, and nothing from the link
    assert legit["found_s"] is not None and legit["kp"], legit
    for name, s in seen.items():
        assert s["nodes"] == [] and s["services"] == [] and s["kp"] is None, (name, s)
    # on the link: only the tunnel's packets between the two hosts
    packets = list(read_pcap(capture.path))
    hosts = {rt.address, ws.address}

    def is_tunnel(p: Packet) -> bool:
        return p.proto == 17 and {p.src, p.dst} == hosts and p.sport == p.dport == WG_PORT

    def is_unreachable_to_intruder(p: Packet) -> bool:
        """The kernel's answer to a probe of a closed port: ICMP "unreachable" quoting the intruder's own datagram
        (its IPv4 header starts 8 bytes in; the source address 12 bytes into that)."""
        quoted_src = ".".join(map(str, p.payload[20:24]))
        return p.proto == 1 and p.dst == ix.address and p.payload[:1] == b"\x03" and quoted_src == ix.address

    tunnel = [p for p in packets if is_tunnel(p)]
    from_hosts = [p for p in packets if p.src in hosts]
    others = [p for p in from_hosts if not is_tunnel(p) and not is_unreachable_to_intruder(p)]
    assert [p for p in packets if p.ethertype not in (0x0800, 0x0806)] == []  # IPv4 and ARP only
    assert others == [], others[:5]  # the hosts sent nothing but tunnel packets (and "unreachable" to the intruder)
    assert not [p for p in tunnel if RTPS_MAGIC in p.payload], "RTPS in the clear"
    assert all(p.payload[:1] in (b"\x01", b"\x02", b"\x03", b"\x04") for p in tunnel)  # WireGuard message types
    # the capture saw what crossed the link (the campaign's data) and what the intruder tried
    assert sum(p.length for p in tunnel) > 1_000_000, sum(p.length for p in tunnel)
    assert any(p.src == ix.address and RTPS_MAGIC in p.payload for p in packets)
    assert capture.dropped == 0, capture.dropped


def _interface_env(interface: str, peers: str, netns_command: list[str]) -> dict[str, str]:
    """The environment :func:`~ift_ros.ros.tools.client.set_discovery` gives a client bound to ``interface`` in a
    namespace (computed there: the interface exists only inside it)."""
    code = (
        "import json, os; from ift_ros.ros.tools.client import set_discovery; env = {};"
        f"set_discovery(None, {peers!r}, env, interface={interface!r}); print(json.dumps(env))"
    )
    out = subprocess.run(
        [*netns_command, sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True
    )
    return dict(json.loads(out.stdout.strip().splitlines()[-1]))

"""Security defaults: discovery limited to this host unless opened on purpose, the domain id configurable, bag paths
confined to the bags directory unless given explicitly (through /recorder/start), scenario files parsed safely."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from ift_ros_msgs.srv import StartBag, StopBag

from ift_ros.ros.nodes.recorder import RecorderNode
from ift_ros.ros.tools.client import set_discovery
from ift_ros.ros.tools.launch_cli import parser
from ift_ros.ros.tools.launch_options import LaunchOptions
from ift_ros.ros.tools.launcher import Launcher
from ift_ros.ros_env import FASTDDS_LOOPBACK_PROFILE, FASTDDS_PROFILE
from ift_ros.testing.graphs import InProcessGraph, graph_env, launched

pytestmark = pytest.mark.ros


def test_discovery_is_localhost_only_by_default(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ROS_STATIC_PEERS", "192.0.2.7")
    monkeypatch.setenv("ROS_LOCALHOST_ONLY", "0")
    env = Launcher(LaunchOptions(domain_id=42)).plan.env()
    assert env["ROS_DOMAIN_ID"] == "42"
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SYSTEM_DEFAULT"  # LOCALHOST, through the loopback profile
    assert env["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(FASTDDS_LOOPBACK_PROFILE)
    assert "ROS_STATIC_PEERS" not in env and "ROS_LOCALHOST_ONLY" not in env
    assert parser().parse_args([]).discovery == "LOCALHOST"


def test_opening_discovery_is_explicit(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ROS_STATIC_PEERS", "192.0.2.7")
    env = Launcher(LaunchOptions(discovery="SUBNET")).plan.env()
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET" and env["ROS_STATIC_PEERS"] == "192.0.2.7"
    assert parser().parse_args(["--discovery", "subnet"]).discovery == "SUBNET"
    env = Launcher(LaunchOptions(static_peers="192.0.2.9;192.0.2.10")).plan.env()  # localhost plus named hosts
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST" and env["ROS_STATIC_PEERS"] == "192.0.2.9;192.0.2.10"
    for bad in (LaunchOptions(discovery="EVERYWHERE"), LaunchOptions(domain_id=233), LaunchOptions(domain_id=-1)):
        with pytest.raises(ValueError):
            Launcher(bad)


def test_clients_limit_discovery_too(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ROS_STATIC_PEERS", "192.0.2.7")
    for var in ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE"):
        monkeypatch.delenv(var, raising=False)
    set_discovery(None)
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SYSTEM_DEFAULT" and "ROS_STATIC_PEERS" not in os.environ
    assert os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(FASTDDS_LOOPBACK_PROFILE)
    set_discovery("LOCALHOST", "192.0.2.7")  # plus named hosts: rmw's LOCALHOST, which reaches them
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST" and os.environ["ROS_STATIC_PEERS"] == "192.0.2.7"
    assert os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(FASTDDS_PROFILE)
    set_discovery(None)
    with pytest.raises(ValueError):
        set_discovery("EVERYWHERE")


def open_files(pid: int) -> list[str]:
    """What process ``pid``'s file descriptors point at (``/proc/<pid>/fd``; one closed meanwhile is skipped)."""
    targets = []
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            targets.append(os.readlink(fd))
        except OSError:
            continue
    return targets


def shm_files(pid: int) -> list[str]:
    """The Fast DDS shared-memory files process ``pid`` holds open."""
    return [t for t in open_files(pid) if t.startswith("/dev/shm/fastrtps")]


def udp_addresses(pid: int) -> list[str]:
    """The local IPv4 addresses of the UDP sockets process ``pid`` holds (from ``/proc/<pid>/net/udp``)."""
    inodes = {t[8:-1] for t in open_files(pid) if t.startswith("socket:[")}
    found = []
    for line in Path(f"/proc/{pid}/net/udp").read_text().splitlines()[1:]:
        fields = line.split()
        if fields[9] in inodes:
            address = bytes.fromhex(fields[1].split(":")[0])[::-1]  # little-endian hex
            found.append(".".join(str(b) for b in address))
    return found


def test_every_node_process_runs_localhost_only_on_its_domain(domain_id: int) -> None:
    with launched(domain_id, "--no-record") as g:
        for name, pid in g.node_pids.items():
            env = dict(kv.split("=", 1) for kv in Path(f"/proc/{pid}/environ").read_text().split("\0") if "=" in kv)
            assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SYSTEM_DEFAULT", name
            assert env["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(FASTDDS_LOOPBACK_PROFILE), name
            assert env["ROS_DOMAIN_ID"] == str(domain_id), name
            assert "ROS_STATIC_PEERS" not in env, name
            assert shm_files(pid) == [], name  # no shared-memory transport (rmw's own LOCALHOST would have one)
            bound = udp_addresses(pid)
            assert bound and all(a == "127.0.0.1" for a in bound), (name, bound)  # loopback only


STOCK_CLIENT = """
import sys, rclpy
from rcl_interfaces.srv import GetParameters
rclpy.init()
node = rclpy.create_node("stock_client")
client = node.create_client(GetParameters, "/controller/get_parameters")
if not client.wait_for_service(timeout_sec=30.0):
    sys.exit("no /controller/get_parameters")
future = client.call_async(GetParameters.Request(names=["kp"]))
rclpy.spin_until_future_complete(node, future, timeout_sec=30.0)
print("kp", future.result().values[0].double_value)
"""


def test_a_stock_localhost_participant_reaches_the_graph(domain_id: int) -> None:
    """The stock ros2 CLI under LOCALHOST has rmw_fastrtps's own transports (shared memory among them, and no
    project profile): it must still find the nodes, which have UDPv4 on 127.0.0.1 only."""
    env = {k: v for k, v in graph_env(domain_id).items() if k not in ("FASTRTPS_DEFAULT_PROFILES_FILE",)}
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    with launched(domain_id, "--no-record"):
        out = subprocess.run(
            [sys.executable, "-c", STOCK_CLIENT], env=env, capture_output=True, text=True, timeout=90, check=False
        )
    assert out.returncode == 0, out.stdout + out.stderr
    assert float(out.stdout.split()[-1]) > 0.0


@pytest.fixture
def recorder(domain_id: int, tmp_path: Path) -> Iterator[InProcessGraph]:
    with InProcessGraph(domain_id, [RecorderNode], {"bags_dir": str(tmp_path / "bags")}) as g:
        yield g


def test_bag_names_are_confined_and_explicit_paths_are_honoured(recorder: InProcessGraph, tmp_path: Path) -> None:
    bags = tmp_path / "bags"
    outside = tmp_path / "elsewhere" / "mine"
    for name in ("../escape", "a/b", "/tmp/evil", "..", "x" * 101):
        resp = recorder.call(StartBag, "/recorder/start", StartBag.Request(name=name))
        assert not resp.success and "no path" in resp.message, (name, resp.message)
    assert not (tmp_path / "escape").exists() and not Path("/tmp/evil").exists()
    resp = recorder.call(StartBag, "/recorder/start", StartBag.Request(name="plain-name_1.0"))
    assert resp.success and Path(resp.bag_path) == bags / "plain-name_1.0"
    assert recorder.call(StopBag, "/recorder/stop", StopBag.Request(), 30.0).success
    resp = recorder.call(StartBag, "/recorder/start", StartBag.Request(path=str(outside)))  # explicit: anywhere
    assert resp.success and Path(resp.bag_path) == outside
    assert recorder.call(StopBag, "/recorder/stop", StopBag.Request(), 30.0).success
    assert (outside / "metadata.yaml").is_file() and sorted(p.name for p in bags.iterdir()) == ["plain-name_1.0"]

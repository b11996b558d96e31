"""Security defaults: discovery limited to this host unless opened on purpose, the domain id configurable, bag paths
confined to the bags directory unless given explicitly (through /recorder/start), scenario files parsed safely."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros

from ift_ros_msgs.srv import StartBag, StopBag  # noqa: E402

from ift_ros.ros.nodes.recorder import RecorderNode  # noqa: E402
from ift_ros.ros.tools.client import set_discovery  # noqa: E402
from ift_ros.ros.tools.launcher import Launcher, LaunchOptions, parser  # noqa: E402
from tests.ros.graphs import InProcessGraph, launched  # noqa: E402


def test_discovery_is_localhost_only_by_default(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ROS_STATIC_PEERS", "192.0.2.7")
    monkeypatch.setenv("ROS_LOCALHOST_ONLY", "0")
    env = Launcher(LaunchOptions(domain_id=42)).env()
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST" and env["ROS_DOMAIN_ID"] == "42"
    assert "ROS_STATIC_PEERS" not in env and "ROS_LOCALHOST_ONLY" not in env
    assert parser().parse_args([]).discovery == "LOCALHOST"


def test_opening_discovery_is_explicit(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ROS_STATIC_PEERS", "192.0.2.7")
    env = Launcher(LaunchOptions(discovery="SUBNET")).env()
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET" and env["ROS_STATIC_PEERS"] == "192.0.2.7"
    assert parser().parse_args(["--discovery", "subnet"]).discovery == "SUBNET"
    env = Launcher(LaunchOptions(static_peers="192.0.2.9;192.0.2.10")).env()  # localhost plus named hosts
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST" and env["ROS_STATIC_PEERS"] == "192.0.2.9;192.0.2.10"
    for bad in (LaunchOptions(discovery="EVERYWHERE"), LaunchOptions(domain_id=233), LaunchOptions(domain_id=-1)):
        with pytest.raises(ValueError):
            Launcher(bad)


def test_clients_limit_discovery_too(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ROS_STATIC_PEERS", "192.0.2.7")
    set_discovery(None)
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST" and "ROS_STATIC_PEERS" not in os.environ
    with pytest.raises(ValueError):
        set_discovery("EVERYWHERE")


def test_every_node_process_runs_localhost_only_on_its_domain(domain_id: int) -> None:
    with launched(domain_id, "--no-record") as g:
        for name, pid in g.node_pids.items():
            env = dict(kv.split("=", 1) for kv in Path(f"/proc/{pid}/environ").read_text().split("\0") if "=" in kv)
            assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST", name
            assert env["ROS_DOMAIN_ID"] == str(domain_id), name
            assert "ROS_STATIC_PEERS" not in env, name
            assert env["FASTRTPS_DEFAULT_PROFILES_FILE"].endswith("ift_ros/ros/fastdds_profile.xml"), name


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

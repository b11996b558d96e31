"""One graph across two hosts, emulated by two network namespaces joined by a veth pair (root needed).

The real-time box runs the stage and the controller (``launch.py --nodes stage,controller``), the workstation
the orchestrator, the tuner and the recorder; discovery goes over the link, by multicast (``--discovery SUBNET``) or
to the other host's address (``--static-peers``). The campaign, asked for on the workstation, must be the
single-host one (the offline campaign, same seed) to 1e-9, the workstation's bag complete, and the stage's data
must have crossed the link (its bytes counted on the workstation's end). The namespaces are made and removed by
the fixture, also when the test fails; where the kernel or the user may not make them, the test is skipped.
"""

from __future__ import annotations

import dataclasses
import os
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ift_ros.bag.reader import scan_bag
from ift_ros.core.scenario import load_scenario
from ift_ros.core.study.crosscheck import RESIMULATED_REL_TOLERANCE as RESIMULATED
from ift_ros.core.study.crosscheck import compare
from ift_ros.core.tune.campaign import run_campaign
from ift_ros.ros.errors import HostsError
from ift_ros.ros.tools.bag_campaign import retune
from ift_ros.ros.tools.hosts import Host, TwoHosts
from ift_ros.testing.graphs import cli_tune, launched

pytestmark = pytest.mark.ros

RT_NODES = "stage,controller"
WS_NODES = "orchestrator,tuner,recorder"


@pytest.fixture
def hosts() -> Iterator[TwoHosts]:
    """Two emulated hosts, removed afterwards (also on failure); skipped where they cannot be made."""
    if os.geteuid() != 0:
        pytest.skip("network namespaces need root")
    h = TwoHosts()
    try:
        h.create()
    except HostsError as exc:
        pytest.skip(f"the kernel refused the emulated hosts: {exc}")
    try:
        yield h
    finally:
        h.remove()


def _campaign_from(ws: Host, domain_id: int, tmp: Path) -> tuple[dict[str, Any], int]:
    """A 10-iteration campaign asked for with ``ift-ros tune`` on the workstation ``ws``: its answer, and the bytes
    that reached the workstation over the link meanwhile."""
    rx0, _ = ws.link_bytes()
    code, res, out = cli_tune(domain_id, "--iterations", "10", tmp=tmp, prefix=ws.command([]))
    rx1, _ = ws.link_bytes()
    assert code == 0, out
    return res, rx1 - rx0


def _assert_the_single_host_campaign(res: dict[str, Any]) -> None:
    """The campaign's rho history is the offline one's (the single-host graph's, same seed) to the re-simulated
    tolerance."""
    sc = load_scenario("wafer_stage")
    offline = run_campaign(sc.rig(), dataclasses.replace(sc.campaign, iterations=10))
    hist = np.vstack([res["history"][0]["parameters"], *[r["parameters_next"] for r in res["history"]]])
    same = compare(hist, offline.rho_history, rel_tolerance=RESIMULATED)
    assert same.ok, same.describe()


def test_the_hosts_are_made_and_removed() -> None:
    """The fixture's promise: both namespaces exist while in use and are gone after, also when the body raises."""
    if os.geteuid() != 0:
        pytest.skip("network namespaces need root")
    netns = Path("/run/netns")
    h = TwoHosts(tag=f"{os.getpid()}t")
    try:
        with h:
            assert (netns / h.rt.netns).exists() and (netns / h.ws.netns).exists()
            raise RuntimeError("the body failed")
    except HostsError as exc:
        pytest.skip(f"the kernel refused the emulated hosts: {exc}")
    except RuntimeError:
        pass
    assert not (netns / h.rt.netns).exists() and not (netns / h.ws.netns).exists()


@pytest.mark.parametrize("discovery", ["subnet", "static_peers"])
def test_one_graph_across_two_hosts(hosts: TwoHosts, domain_id: int, tmp_path: Path, discovery: str) -> None:
    rt, ws = hosts.rt, hosts.ws
    if discovery == "subnet":
        rt_args, ws_args = ("--discovery", "SUBNET"), ("--discovery", "SUBNET")
    else:
        rt_args, ws_args = ("--static-peers", ws.address), ("--static-peers", rt.address)
    with launched(domain_id, "--nodes", WS_NODES, *ws_args, prefix=ws.command([])) as gws:
        assert "waits for peers /stage, /controller" in gws.text, gws.text
        with launched(domain_id, "--nodes", RT_NODES, *rt_args, prefix=rt.command([])) as grt:
            assert "needs no peer" in grt.text and set(grt.node_pids) == {"stage", "controller"}
            assert set(gws.node_pids) == {"orchestrator", "tuner", "recorder"}
            assert gws.wait_for_line("peers up: /stage, /controller", 30.0), gws.text[-3000:]
            res, crossed = _campaign_from(ws, domain_id, tmp_path)
    _assert_the_single_host_campaign(res)
    # the workstation's bag: complete, and the campaign re-computes from it exactly
    assert "incomplete" not in res["message"], res["message"]
    scan = scan_bag(Path(res["bag_path"]))
    assert scan.complete, scan.problem
    for topic in ("/stage/trace", "/stage/telemetry", "/controller/params", "/controller/realisation"):
        assert scan.count(topic) > 0, (topic, sorted(scan.topics))
    assert retune(Path(res["bag_path"])).reproduces
    # what the stage and the controller sent reached the workstation over the link (not through shared memory)
    from_rt = sum(len(m.data) for m in scan.messages if m.topic.startswith(("/stage/", "/controller/")))
    assert crossed >= from_rt, f"{crossed} bytes over the link, {from_rt} recorded from the real-time box"


def test_over_a_20_mbit_link_the_recorder_beside_the_stage_keeps_the_traces_off_it(
    hosts: TwoHosts, domain_id: int, tmp_path: Path
) -> None:
    """The lab's slow link: both ends shaped to 20 Mbit/s, the recorder on the real-time box beside the stage. The
    campaign is the offline one, its bag (on the box) complete and retuned exactly; what crossed the link is the
    answers the tuner reads, under 30 MB, less than the bag holds of the stage's data (every trace and telemetry
    batch stays on the box); no node was taken for gone while its answer crawled over the link."""
    rt, ws = hosts.rt, hosts.ws
    hosts.shape(20.0)
    box_nodes, station_nodes = "stage,controller,recorder", "orchestrator,tuner"
    with (
        launched(domain_id, "--nodes", station_nodes, "--static-peers", rt.address, prefix=ws.command([])) as gws,
        launched(domain_id, "--nodes", box_nodes, "--static-peers", ws.address, prefix=rt.command([])) as grt,
    ):
        assert gws.wait_for_line("peers up: /stage, /controller, /recorder", 60.0), gws.text[-3000:]
        res, crossed = _campaign_from(ws, domain_id, tmp_path)
    _assert_the_single_host_campaign(res)
    scan = scan_bag(Path(res["bag_path"]))
    assert scan.complete, scan.problem
    assert retune(Path(res["bag_path"])).reproduces
    from_stage = sum(len(m.data) for m in scan.messages if m.topic.startswith("/stage/"))
    assert crossed <= 30e6 and crossed < 0.5 * from_stage, f"{crossed} bytes crossed, {from_stage} recorded"
    for line in (gws.text + grt.text).splitlines():
        assert not re.search(r"went away|is gone", line), line

"""Readiness and the peers, without a graph: the probe node is a stand-in that lists services and nodes, and the
lines said of the peers as they come and go are written out by hand."""

from __future__ import annotations

import time

import pytest

from ift_ros.ros.tools.readiness import PeerReport, missing_peers, wait_for_services
from ift_ros.ros.tools.stop_request import StopRequest

pytestmark = pytest.mark.ros


class Node:
    """A stand-in probe node: the services it sees from its ``seen_after``-th look on, and the nodes on the graph."""

    def __init__(self, services: list[str], seen_after: int = 0, nodes: list[tuple[str, str]] | None = None) -> None:
        self.services, self.seen_after, self.looks = services, seen_after, 0
        self.nodes = nodes or []

    def get_service_names_and_types(self) -> list[tuple[str, list[str]]]:
        self.looks += 1
        return [(s, ["t"]) for s in self.services] if self.looks > self.seen_after else []

    def get_node_names_and_namespaces(self) -> list[tuple[str, str]]:
        return self.nodes


def test_the_wait_ends_once_every_service_is_seen() -> None:
    node = Node(["/a", "/b", "/c"], seen_after=2)
    wait_for_services(node, ["/a", "/b"], dead=list, timeout_s=30.0, started_s=time.monotonic())
    assert node.looks == 3


@pytest.mark.parametrize(
    ("dead", "started_ago_s", "cancel", "message"),
    [
        (["stage", "tuner"], 0.0, False, "stage, tuner exited during start-up"),
        ([], 2.0, False, r"graph not ready after 1 s; missing \['/b'\]"),
        ([], 0.0, True, r"stopped during start-up; missing \['/b'\]"),
    ],
)
def test_the_wait_ends_on_a_death_the_timeout_or_a_stop(
    dead: list[str], started_ago_s: float, cancel: bool, message: str
) -> None:
    stop = StopRequest()
    if cancel:
        stop.set()
    with pytest.raises(RuntimeError, match=f"^{message}$"):
        wait_for_services(
            Node(["/a"]),
            ["/a", "/b"],
            dead=lambda: dead,
            timeout_s=1.0,
            started_s=time.monotonic() - started_ago_s,
            cancel=stop,
        )


def test_missing_peers_by_full_name() -> None:
    node = Node([], nodes=[("stage", "/x"), ("tuner", "/"), ("controller", "/y")])
    assert missing_peers(node, ("/x/stage", "/x/controller", "/tuner")) == ["/x/controller"]


def test_the_peers_are_named_while_missing_and_when_they_come_or_go() -> None:
    lines: list[str] = []
    report = PeerReport(("/x/stage", "/x/controller"), lines.append)
    steps = [  # (missing, now_s): what is said
        (
            (["/x/stage", "/x/controller"], 1.0),
            ["waiting for peers: /x/stage, /x/controller missing (started by another launcher)"],
        ),
        ((["/x/stage", "/x/controller"], 3.0), []),  # named again only every 5 s
        ((["/x/controller"], 4.0), ["peer /x/stage up"]),
        ((["/x/controller"], 6.0), ["waiting for peers: /x/controller missing (started by another launcher)"]),
        (([], 7.5), ["peers up: /x/stage, /x/controller (7.50 s after start)"]),  # the last came: all up, said once
        (([], 8.0), []),
        (
            (["/x/stage"], 9.0),
            ["peer /x/stage gone", "waiting for peers: /x/stage missing (started by another launcher)"],
        ),
    ]
    for (missing, now_s), said in steps:
        lines.clear()
        report.update(missing, now_s=now_s, started_s=0.0)
        assert lines == said, (missing, now_s)


def test_peers_up_at_the_first_check_are_said_once() -> None:
    lines: list[str] = []
    report = PeerReport(("/a", "/b", "/c"), lines.append)
    report.update([], now_s=2.0, started_s=0.5)
    report.update([], now_s=3.0, started_s=0.5)
    assert lines == ["peers up: /a, /b, /c (1.50 s after start)"]
    lines.clear()
    report.update(["/a", "/c"], now_s=4.0, started_s=0.5)
    report.update([], now_s=4.5, started_s=0.5)
    assert lines == [
        "peers /a, /c gone",
        "waiting for peers: /a, /c missing (started by another launcher)",
        "peers up: /a, /b, /c (4.00 s after start)",
    ]

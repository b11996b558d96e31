"""Closing a bag waits for what was published: messages still in flight when the stop is asked for (a loaded
machine holds them back) land in the bag; a shortfall is reported, not hidden."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from ift_ros_msgs.srv import StartBag, StopBag
from rclpy.parameter import Parameter
from std_msgs.msg import String

from ift_ros.bag.reader import scan_bag
from ift_ros.ros.nodes.recorder import MATCH_SETTLE_S, RecorderNode
from ift_ros.testing.graphs import InProcessGraph, wait_until

pytestmark = pytest.mark.ros

QUIET_S = 0.2
QUIET_TIMEOUT_S = 6.0
LATE_S = 1.0  # well past quiet_s: a stop that only waits for quiet closes the bag before these arrive
APPEAR_AFTER_S = 0.5  # a node starts this long after a bag that expects it was asked for
QUIET_STOP_BOUND_S = 5.0  # a stop on quiet alone (measured ~0.25 s): generous for a loaded machine, < the timeout


@pytest.fixture
def recorder(domain_id: int, tmp_path: Path) -> Iterator[tuple[InProcessGraph, object]]:
    g = InProcessGraph(
        domain_id,
        [RecorderNode],
        {"bags_dir": str(tmp_path / "bags"), "quiet_s": QUIET_S, "quiet_timeout_s": QUIET_TIMEOUT_S},
    )
    try:
        pub = g.client.create_publisher(String, "/probe", 100)
        rec = g.node(RecorderNode)
        assert wait_until(lambda: "/probe" in rec._subs and pub.get_subscription_count() == 1, 10.0)
        yield g, pub
    finally:
        g.close()


def _campaign(g: InProcessGraph, pub: object, name: str, now: int, late: int, expect: int | None) -> tuple:  # type: ignore[type-arg]
    """Open a bag, publish ``now`` messages, ask for the stop, publish ``late`` more LATE_S later."""
    assert g.call(StartBag, "/recorder/start", StartBag.Request(name=name)).success
    for i in range(now):
        pub.publish(String(data=f"{name} {i}"))  # type: ignore[attr-defined]

    answered = threading.Event()

    def publish_late() -> None:
        time.sleep(LATE_S)
        if expect is None:  # the control: these come after a bag closed on quiet, however long the stop took
            answered.wait(QUIET_TIMEOUT_S + 10.0)
        for i in range(now, now + late):
            pub.publish(String(data=f"{name} {i}"))  # type: ignore[attr-defined]

    late_thread = threading.Thread(target=publish_late, daemon=True)
    late_thread.start()
    req = StopBag.Request()
    if expect is not None:
        req.expect_topics, req.expect_counts = ["/probe"], [expect]
    t0 = time.monotonic()
    ans = g.call(StopBag, "/recorder/stop", req, 30.0)
    took = time.monotonic() - t0
    answered.set()
    late_thread.join()
    print(f"{name}: the stop took {took:.3f} s")
    assert ans.success, ans.message
    return ans, took, [m.data for m in scan_bag(Path(ans.bag_path)).on("/probe")]


def test_stop_waits_for_the_expected_messages(recorder: tuple[InProcessGraph, object]) -> None:
    g, pub = recorder
    ans, took, data = _campaign(g, pub, "expected", now=3, late=2, expect=5)
    assert ans.complete and len(data) == 5 and LATE_S <= took < QUIET_TIMEOUT_S, (ans.message, took)
    assert "short of" not in ans.message
    assert ans.topics == ["/probe"] and list(ans.message_counts) == [5] and ans.total_messages == 5


def test_without_an_expectation_the_stop_closes_after_quiet(recorder: tuple[InProcessGraph, object]) -> None:
    """The control: what the expectation is for (late messages miss a bag closed on quiet alone)."""
    g, pub = recorder
    ans, took, data = _campaign(g, pub, "quiet-only", now=3, late=2, expect=None)
    assert ans.complete and len(data) == 3 and QUIET_S <= took < QUIET_STOP_BOUND_S, (ans.message, took)


def test_a_shortfall_is_reported_and_the_bag_still_closes(recorder: tuple[InProcessGraph, object]) -> None:
    g, pub = recorder
    ans, took, data = _campaign(g, pub, "short", now=2, late=0, expect=10)
    assert not ans.complete and len(data) == 2, ans.message
    assert "short of what was published: /probe 2 of 10" in ans.message
    assert QUIET_TIMEOUT_S <= took < QUIET_TIMEOUT_S + 5.0
    assert ans.topics == ["/probe"] and list(ans.message_counts) == [2] and ans.total_messages == 2
    assert (Path(ans.bag_path) / "metadata.yaml").is_file()  # closed properly


def test_a_bag_opens_only_once_every_topic_is_matched(recorder: tuple[InProcessGraph, object]) -> None:
    """A publisher that appeared just before the start is matched when the start returns: on a loaded machine DDS
    can take seconds to match, and a latched value replaced before the match would never reach the bag."""
    g, _ = recorder
    rec = g.node(RecorderNode)
    late = g.client.create_publisher(String, "/appeared_just_now", 10)
    assert wait_until(lambda: "/appeared_just_now" in dict(g.client.get_topic_names_and_types()), 10.0)
    ans = g.call(StartBag, "/recorder/start", StartBag.Request(name="matched"))
    assert ans.success, ans.message
    sub = rec._subs["/appeared_just_now"][0]
    assert sub is not None and sub.get_publisher_count() == 1 and late.get_subscription_count() >= 1
    # and the publisher's side had time to learn of the new subscription before the bag opened
    assert time.monotonic() - rec._created["/appeared_just_now"] >= MATCH_SETTLE_S
    late.publish(String(data="first"))
    req = StopBag.Request(expect_topics=["/appeared_just_now"], expect_counts=[1])
    stop = g.call(StopBag, "/recorder/stop", req)
    assert stop.success and stop.complete, stop.message
    assert stop.bag_path == ans.bag_path and "short of" not in stop.message
    counts = dict(zip(stop.topics, stop.message_counts, strict=True))
    assert counts.get("/appeared_just_now") == 1 and stop.total_messages == sum(counts.values()), stop.message
    (recorded,) = [m.data for m in scan_bag(Path(ans.bag_path)).on("/appeared_just_now")]
    assert b"first" in recorded


def test_a_bag_waits_for_an_expected_publisher_that_appears_late(recorder: tuple[InProcessGraph, object]) -> None:
    """A node that starts a moment before a campaign may not be discovered by the recorder yet (seen under
    scripts/stress: a bag opened 0.6 s after the controller came up missed its parameter sets). The owner names
    the publishers it expects; the bag opens only once they are matched, and holds their first message."""
    import rclpy

    g, _ = recorder
    started: dict[str, object] = {}

    def start() -> None:
        req = StartBag.Request(name="late-node", expect_topics=["/late/data"], expect_nodes=["/late"])
        started["ans"] = g.call(StartBag, "/recorder/start", req)
        started["at"] = time.monotonic()

    t = threading.Thread(target=start, daemon=True)
    t.start()
    time.sleep(APPEAR_AFTER_S)  # the node is not there when the start is asked for
    appeared_at = time.monotonic()
    late = rclpy.create_node("late", context=g.context)
    try:
        pub = late.create_publisher(String, "/late/data", 10)
        t.join(30.0)
        ans = started["ans"]
        assert ans.success and list(ans.unmatched) == [], ans.message  # type: ignore[attr-defined]
        assert started["at"] >= appeared_at  # type: ignore[operator]
        pub.publish(String(data="first"))
        req = StopBag.Request(expect_topics=["/late/data"], expect_counts=[1])
        stop = g.call(StopBag, "/recorder/stop", req)
        assert stop.success and stop.complete, stop.message
        (recorded,) = [m.data for m in scan_bag(Path(stop.bag_path)).on("/late/data")]
        assert b"first" in recorded
    finally:
        late.destroy_node()


def test_an_expected_publisher_that_never_appears_is_named(recorder: tuple[InProcessGraph, object]) -> None:
    g, _ = recorder
    rec = g.node(RecorderNode)
    rec.set_parameters([Parameter("match_timeout_s", value=0.5)])
    req = StartBag.Request(name="ghost", expect_topics=["/ghost/data", "/probe"], expect_nodes=["/ghost", "/ghost"])
    t0 = time.monotonic()
    ans = g.call(StartBag, "/recorder/start", req)
    took = time.monotonic() - t0
    assert ans.success, ans.message
    assert list(ans.unmatched) == ["/ghost/data from /ghost", "/probe from /ghost"], ans.unmatched
    assert "opened before these matched: /ghost/data from /ghost" in ans.message
    assert 0.5 <= took < 0.5 + QUIET_STOP_BOUND_S, took
    assert g.call(StopBag, "/recorder/stop", StopBag.Request()).success


@pytest.mark.parametrize(
    ("topics", "nodes", "says"),
    [
        (["/a"], [], "expect_nodes"),
        (["a"], ["/n"], "expect_topics"),
        (["/a"], ["n"], "expect_nodes"),
    ],
)
def test_a_malformed_expectation_is_refused_and_opens_nothing(
    recorder: tuple[InProcessGraph, object], topics: list[str], nodes: list[str], says: str
) -> None:
    g, _ = recorder
    req = StartBag.Request(name="malformed", expect_topics=topics, expect_nodes=nodes)
    ans = g.call(StartBag, "/recorder/start", req)
    assert not ans.success and says in ans.message, ans.message
    assert g.node(RecorderNode)._writer is None


def test_a_repeated_start_or_stop_runs_once(recorder: tuple[InProcessGraph, object]) -> None:
    """The tuner sends a start or stop again while its answer is late (DDS here lost answers for seconds): a repeat
    of the same ``call_id`` gets the first answer, it opens or closes nothing more."""
    g, pub = recorder
    start = StartBag.Request(name="once", call_id="start-1")
    first = g.call(StartBag, "/recorder/start", start)
    again = g.call(StartBag, "/recorder/start", start)
    assert first.success and not again.pending and again.bag_path == first.bag_path and again.success
    pub.publish(String(data="in the bag"))  # type: ignore[attr-defined]
    stop = StopBag.Request(expect_topics=["/probe"], expect_counts=[1], call_id="stop-1")
    closed = g.call(StopBag, "/recorder/stop", stop)
    repeat = g.call(StopBag, "/recorder/stop", stop)
    assert closed.success and closed.complete, closed.message
    assert repeat.success and repeat.bag_path == closed.bag_path and repeat.total_messages == closed.total_messages
    other = g.call(StopBag, "/recorder/stop", StopBag.Request(call_id="stop-2"))  # a new call runs: no bag is open
    assert not other.success
    assert [p.name for p in Path(first.bag_path).parent.iterdir()] == ["once"]

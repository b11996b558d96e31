"""A campaign's bag through the recorder, driven without a graph: stand-ins for the calls, the recorder's liveness
and the logger; each expected value is the answer's own field or a hand-written line."""

from __future__ import annotations

from typing import Any

import pytest
from ift_ros_msgs.srv import StartBag, StopBag, Tune

from ift_ros.ros.errors import GraphError
from ift_ros.ros.nodes.campaign_bag import RECORDER_DISCOVERY_S, CampaignBag, CampaignRecording

pytestmark = pytest.mark.ros

EXPECT = [("/stage/trace", "/stage"), ("/parameter_events", "/controller")]


class _Client:
    def __init__(self, ready: bool) -> None:
        self.ready = ready

    def service_is_ready(self) -> bool:
        return self.ready


class _Caller:
    """Answers each call with the next of ``answers`` (an exception is raised), recording what was asked."""

    def __init__(self, *answers: Any) -> None:
        self.answers = list(answers)
        self.requests: list[Any] = []
        self.graces: list[float] = []

    def spin_until(self, _ready: Any, grace: float) -> None:
        self.graces.append(grace)

    def call(self, _client: Any, request: Any, _timeout: float, **_kw: Any) -> Any:
        self.requests.append(request)
        ans = self.answers.pop(0)
        if isinstance(ans, Exception):
            raise ans
        return ans


class _Peer:
    def __init__(self, known: bool = True, gone: bool = False) -> None:
        self.known, self.gone = known, gone


class _Log:
    def __init__(self) -> None:
        self.lines: list[str] = []

    def info(self, message: str) -> None:
        self.lines.append(message)

    def warning(self, message: str) -> None:
        self.lines.append(message)


def _bag(caller: _Caller, *, ready: bool = True, peer: _Peer | None = None) -> CampaignBag:
    return CampaignBag(caller, _Client(ready), _Client(ready), peer or _Peer(), _Log(), "/tuner")


def _opened(path: str = "/bags/c1", unmatched: tuple[str, ...] = ()) -> Any:
    return StartBag.Response(success=True, bag_path=path, unmatched=list(unmatched), message="opened")


def _closed(path: str = "/bags/c1", *, complete: bool = True) -> Any:
    return StopBag.Response(
        success=True,
        bag_path=path,
        topics=["/stage/trace"],
        message_counts=[3],
        total_messages=3,
        complete=complete,
        message="" if complete else "/stage/trace: 3 of 4",
    )


def test_a_recorder_never_heard_of_is_waited_for_once_then_not_at_all() -> None:
    caller = _Caller()
    bag = _bag(caller, ready=False, peer=_Peer(known=False))
    assert bag.start("c1", EXPECT, 10.0) == "" and bag.start("c2", EXPECT, 10.0) == ""
    assert caller.graces == [RECORDER_DISCOVERY_S, 0.0] and caller.requests == []


def test_the_bag_opens_for_the_expected_publishers_and_closes_with_their_counts() -> None:
    caller = _Caller(_opened(), _closed())
    bag = _bag(caller)
    assert bag.start("c1", EXPECT, 10.0) == "/bags/c1"
    start = caller.requests[0]
    assert (start.name, start.owner) == ("c1", "/tuner")
    assert list(start.expect_topics) == ["/stage/trace", "/parameter_events"]
    assert list(start.expect_nodes) == ["/stage", "/controller"]
    resp = Tune.Response()
    bag.stop(resp, "/bags/c1", {"/stage/trace": 3}, [], 10.0)
    stop = caller.requests[1]
    assert list(stop.expect_topics) == ["/stage/trace"] and list(stop.expect_counts) == [3]
    assert (resp.bag_path, resp.bag_messages) == ("/bags/c1", 3)
    assert resp.message == "; bag /bags/c1 (3 messages: /stage/trace: 3)"


def test_what_the_recorder_had_not_matched_and_what_a_dead_node_took_are_said() -> None:
    caller = _Caller(_opened(unmatched=("/stage/trace from /stage",)), _closed(complete=False))
    bag = _bag(caller)
    bag.start("c1", EXPECT, 10.0)
    resp = Tune.Response()
    bag.stop(resp, "/bags/c1", {}, ["/stage"], 10.0)
    assert resp.message == (
        "; the bag was not made to wait for what /stage published, which died during the campaign (what it had "
        "not delivered is lost); bag /bags/c1 (3 messages: /stage/trace: 3); the bag is incomplete: it opened "
        "before the recorder had matched /stage/trace from /stage; the bag is incomplete: /stage/trace: 3 of 4"
    )


def test_a_bag_the_recorder_closed_in_place_of_ours_is_not_taken_for_ours() -> None:
    caller = _Caller(_opened(), _closed("/bags/other"))
    bag = _bag(caller)
    bag.start("c1", EXPECT, 10.0)
    resp = Tune.Response()
    bag.stop(resp, "/bags/c1", {}, [], 10.0)
    assert resp.bag_path == "/bags/c1" and resp.bag_messages == 0
    assert "not closed: the recorder closed /bags/other instead" in resp.message
    assert "ift-ros bag repair /bags/c1" in resp.message


def test_a_refusal_raises_and_a_silent_recorder_leaves_the_campaign_unrecorded() -> None:
    with pytest.raises(GraphError, match="refused to start a bag: no room"):
        _bag(_Caller(StartBag.Response(success=False, message="no room"))).start("c1", EXPECT, 10.0)
    assert _bag(_Caller(GraphError("no answer"))).start("c1", EXPECT, 10.0) == ""
    resp = Tune.Response()
    _bag(_Caller()).stop(resp, "", {}, [], 10.0)
    assert resp.bag_path == "" and resp.message == ""


class _Node:
    """A publishing node's liveness: its name and the instance beating now."""

    def __init__(self, name: str, instance: str) -> None:
        self.name, self.instance = name, instance

    def current(self) -> str:
        return self.instance


def test_a_namespaced_campaign_expects_every_nodes_topics_and_not_what_a_restarted_node_took() -> None:
    """The bag of a campaign in ``/x``: every watched node's campaign topics and the tuner's, each with its parameter
    events, when it opens; when it closes, what was published less the topics of the node whose instance changed
    (and of none that merely was not heard), named in the answer. The expected lists are written out by hand."""
    caller = _Caller(_opened("/bags/c1"), _closed("/bags/c1"))
    bag = CampaignBag(caller, _Client(True), _Client(True), _Peer(), _Log(), "/x/tuner")
    recording = CampaignRecording(bag, namespace="/x", owner="/x/tuner", parameter_events="/x/parameter_events")
    stage, controller, orchestrator = _Node("stage", "s1"), _Node("controller", "c1"), _Node("orchestrator", "")
    recording.watch([stage, controller, orchestrator])
    assert recording.open("c1", 10.0) == "/bags/c1"
    start = caller.requests[0]
    assert list(zip(start.expect_topics, start.expect_nodes, strict=True)) == [
        ("/x/stage/trace", "/x/stage"),
        ("/x/stage/telemetry", "/x/stage"),
        ("/x/parameter_events", "/x/stage"),
        ("/x/controller/params", "/x/controller"),
        ("/x/controller/realisation", "/x/controller"),
        ("/x/parameter_events", "/x/controller"),
        ("/x/orchestrator/frf", "/x/orchestrator"),
        ("/x/parameter_events", "/x/orchestrator"),
        ("/x/tuner/progress", "/x/tuner"),
        ("/x/tuner/campaign", "/x/tuner"),
        ("/x/tuner/sensitivity", "/x/tuner"),
        ("/x/parameter_events", "/x/tuner"),
    ]
    stage.instance = "s2"  # restarted during the campaign
    orchestrator.instance = "o1"  # not heard when the campaign began: nothing to compare with
    assert recording.died() == ["stage"]
    published = {"/x/stage/trace": 3, "/x/orchestrator/frf": 1, "/x/stage/telemetry": 40, "/x/tuner/progress": 4}
    resp = Tune.Response()
    recording.close(resp, "/bags/c1", published, 10.0)
    stop = caller.requests[1]
    assert list(zip(stop.expect_topics, stop.expect_counts, strict=True)) == [
        ("/x/orchestrator/frf", 1),
        ("/x/tuner/progress", 4),
    ]
    assert resp.message.startswith("; the bag was not made to wait for what /x/stage published, which died")

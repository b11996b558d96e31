"""A campaign's bag through the graph's recorder: opened before the campaign, closed after it with what it must hold.

The tuner owns the bag (``StartBag.owner``): if the tuner dies mid-campaign the recorder closes it. The bag opens once
the recorder has matched every node's campaign topics (:func:`bag_publishers`): a node that started a moment ago may
not be discovered by the recorder yet. It closes once the recorder has written every message the campaign published,
less what a node that died during it took with it (:func:`expectations_without`).

:class:`CampaignBag` makes the two calls and writes what they mean into the campaign's answer;
:class:`CampaignRecording` says what the bag must hold: the publishing nodes' topics when it opens, what they
published when it closes, less the nodes whose instance changed meanwhile. Neither uses a node of its own: the calls,
the peers' liveness and the logger are given (a test drives them with stand-ins).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Protocol

from ift_ros_msgs.srv import StartBag, StopBag, Tune

from ift_ros.ros.errors import GraphError
from ift_ros.ros.names import qualified

RECORDER_DISCOVERY_S = 3.0
"""How long the first campaign waits for a recorder that has not been heard of (discovery after start-up), s."""

CAMPAIGN_TOPICS = {
    "stage": ("trace", "telemetry"),
    "controller": ("params", "realisation"),
    "orchestrator": ("frf",),
    "tuner": ("progress", "campaign", "sensitivity"),
}
"""What each node publishes during a campaign (topics relative to the node), besides ``/parameter_events``."""


def bag_publishers(nodes: Sequence[str], parameter_events: str = "/parameter_events") -> list[tuple[str, str]]:
    """The ``(topic, node)`` publishers a campaign's bag must hold from its first message on: each node's
    :data:`CAMPAIGN_TOPICS` and its parameter events (``parameter_events``: ``/NS/parameter_events`` in a
    namespaced graph, see :mod:`ift_ros.ros.names`). ``nodes`` are full names (``/stage``, ``/x/stage``)."""
    return [
        (topic, node)
        for node in nodes
        for topic in (*(f"{node}/{t}" for t in CAMPAIGN_TOPICS[node.rsplit("/", 1)[-1]]), parameter_events)
    ]


def expectations_without(published: Mapping[str, int], nodes: set[str], namespace: str = "/") -> dict[str, int]:
    """What a bag must hold (topic -> messages) less the topics of ``nodes`` (``<namespace>/<node>/...``): a node
    that died took with it what it had published and not yet delivered, so a bag waiting for it would only time
    out."""
    return {t: n for t, n in published.items() if not any(t.startswith(qualified(namespace, d) + "/") for d in nodes)}


class _Logger(Protocol):
    def info(self, message: str) -> Any: ...

    def warning(self, message: str) -> Any: ...


class CampaignBag:
    """The recorder's ``start`` and ``stop`` for one tuner, one campaign at a time.

    Parameters
    ----------
    caller : Caller
        The tuner's (:class:`~ift_ros.ros.runtime.calls.Caller`): ``spin_until`` and ``call``.
    start, stop : client
        The recorder's ``StartBag`` and ``StopBag`` services.
    recorder : Peer
        The recorder's liveness (``known``, ``gone``).
    logger : logger
    owner : str
        The tuner's fully qualified name, the bag's owner.

    Attributes
    ----------
    unmatched : list of str
        What the recorder had not matched when the campaign's bag opened.
    """

    def __init__(self, caller: Any, start: Any, stop: Any, recorder: Any, logger: _Logger, owner: str) -> None:
        self._caller, self._start, self._stop, self._recorder = caller, start, stop, recorder
        self._log, self._owner = logger, owner
        self.unmatched: list[str] = []
        self._missing = False  # a first campaign found no recorder: later ones do not wait for one

    def start(self, campaign_id: str, expect: Sequence[tuple[str, str]], timeout_s: float) -> str:
        """Open the campaign's bag, to hold ``expect`` (``(topic, node)`` publishers) from their first message on;
        returns its path, or "" when there is no recorder (or it did not answer: the campaign is not recorded).

        Raises
        ------
        GraphError
            When the recorder refuses.
        """
        self.unmatched = []
        # Right after start-up the recorder may not be discovered yet: wait for it (a recorder that was heard is
        # waited for up to the timeout, an unknown one up to RECORDER_DISCOVERY_S, once).
        grace = timeout_s if self._recorder.known else (0.0 if self._missing else RECORDER_DISCOVERY_S)
        self._caller.spin_until(self._start.service_is_ready, grace)
        if not self._start.service_is_ready() or self._recorder.gone:
            self._missing = not self._recorder.known
            self._log.warning("no /recorder: this campaign is not recorded")
            return ""
        request = StartBag.Request(
            name=campaign_id,
            owner=self._owner,
            expect_topics=[t for t, _ in expect],
            expect_nodes=[n for _, n in expect],
        )
        try:
            ans = self._caller.call(self._start, request, timeout_s, peer=self._recorder, resend=True)
        except GraphError as exc:
            self._log.warning(f"recorder did not start a bag: {exc}; this campaign is not recorded")
            return ""
        if not ans.success:
            raise GraphError(f"the recorder refused to start a bag: {ans.message}")
        self.unmatched = list(ans.unmatched)
        if self.unmatched:
            self._log.warning(f"campaign {campaign_id}: {ans.bag_path}: {ans.message}")
        else:
            self._log.info(f"campaign {campaign_id}: recording into {ans.bag_path}")
        return str(ans.bag_path)

    def stop(
        self, resp: Tune.Response, bag: str, expected: Mapping[str, int], died: Sequence[str], timeout_s: float
    ) -> None:
        """Close ``bag`` once it holds ``expected`` (topic -> messages), and say in ``resp`` (its ``message``,
        ``bag_path``, ``bag_messages``) what it holds; ``died``: the nodes (full names) that died during the
        campaign, whose undelivered messages the bag was not made to wait for. Nothing when ``bag`` is ""."""
        if not bag:
            return
        resp.bag_path = bag
        repair = f"(what was written is readable; `ift-ros bag repair {bag}` makes it whole)"
        if died:
            resp.message += (
                f"; the bag was not made to wait for what {', '.join(died)} published, "
                "which died during the campaign (what it had not delivered is lost)"
            )
        request = StopBag.Request(expect_topics=list(expected), expect_counts=list(expected.values()))
        try:
            ans = self._caller.call(self._stop, request, timeout_s, peer=self._recorder, resend=True)
        except GraphError as exc:
            resp.message += f"; bag {bag} not closed: {exc} {repair}"
            self._log.warning(f"bag {bag} not closed: {exc}")
            return
        if not ans.success or str(ans.bag_path) != bag:
            why = ans.message if not ans.success else f"the recorder closed {ans.bag_path} instead"
            resp.message += f"; bag {bag} not closed: {why} (was the recorder restarted?) {repair}"
            self._log.warning(f"bag {bag} not closed: {why}")
            return
        resp.bag_path = str(ans.bag_path)
        resp.bag_messages = int(ans.total_messages)
        counts = ", ".join(f"{t}: {c}" for t, c in zip(ans.topics, ans.message_counts, strict=True))
        resp.message += f"; bag {ans.bag_path} ({ans.total_messages} messages: {counts})"
        if self.unmatched:  # the recorder could not have had their first messages
            resp.message += (
                f"; the bag is incomplete: it opened before the recorder had matched {', '.join(self.unmatched)}"
            )
        if not ans.complete:
            resp.message += f"; the bag is incomplete: {ans.message}"
            self._log.warning(f"bag {ans.bag_path}: {ans.message}")
        else:
            self._log.info(f"bag {ans.bag_path}: {ans.message}")


class _Peer(Protocol):
    @property
    def name(self) -> str: ...

    def current(self) -> str: ...


class CampaignRecording:
    """What one campaign's bag must hold, opened and closed through a :class:`CampaignBag`.

    Parameters
    ----------
    bag : CampaignBag
        The recorder's calls.
    namespace : str
        The graph's namespace (``/`` or ``/x``): the peers' names are relative to it.
    owner : str
        The tuner's fully qualified name: its own campaign topics are expected as well.
    parameter_events : str
        The parameter events topic as the graph's nodes publish it (``/x/parameter_events`` in a namespaced graph).
    """

    def __init__(self, bag: CampaignBag, *, namespace: str, owner: str, parameter_events: str) -> None:
        self._bag, self._namespace, self._owner, self._events = bag, namespace, owner, parameter_events
        self._instances: dict[str, tuple[_Peer, str]] = {}

    def watch(self, peers: Sequence[_Peer]) -> None:
        """Note each publishing node's instance as the campaign begins (``peers``: their liveness, in the order the
        bag is asked to expect them)."""
        self._instances = {p.name: (p, p.current()) for p in peers}

    def open(self, campaign_id: str, timeout_s: float) -> str:
        """Open the campaign's bag for every watched node's campaign topics and the tuner's; its path, or "" when
        not recorded (see :meth:`CampaignBag.start`, which raises what it raises)."""
        nodes = [qualified(self._namespace, name) for name in self._instances]
        return self._bag.start(campaign_id, bag_publishers([*nodes, self._owner], self._events), timeout_s)

    def died(self) -> list[str]:
        """The watched nodes whose instance changed since :meth:`watch` (relative names, sorted)."""
        return sorted(name for name, (peer, inst) in self._instances.items() if inst and peer.current() != inst)

    def close(self, resp: Tune.Response, bag: str, published: Mapping[str, int], timeout_s: float) -> None:
        """Close ``bag`` once it holds ``published`` (topic -> messages), less what a node that died during the
        campaign took with it (see :meth:`CampaignBag.stop`)."""
        died = self.died()
        expected = expectations_without(published, set(died), self._namespace)
        self._bag.stop(resp, bag, expected, [qualified(self._namespace, n) for n in died], timeout_s)

"""A client of the graph for programs without the ros2 CLI: call ``/tuner/tune`` and follow ``/tuner/progress``,
or run a campaign through the ``/tuner/campaign`` action (feedback, cancel).

It uses its own rclpy context (so it can live next to other contexts, e.g. in tests) on an explicit domain, and
spins its own single-threaded executor in the calling thread; every wait is bounded, and a tune call ends at once
(failing) when the tuner dies during the campaign (:class:`~ift_ros.ros.runtime.Peer`).

Its parts: the wait for the stage (:mod:`.stage_wait`), a campaign's sending (:mod:`.campaign_send`) and its goal
followed (:mod:`.campaign_goal`); how far discovery reaches is :mod:`.discovery`. Their public names are
importable from here as well.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from types import TracebackType
from typing import Any

import rclpy
from ift_ros_msgs.msg import TuningProgress
from ift_ros_msgs.srv import Tune
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from ift_ros.ros.errors import GraphError
from ift_ros.ros.names import normalize_namespace
from ift_ros.ros.runtime import STREAM, Caller, Peer
from ift_ros.ros.runtime.peer_watch import PeerWatch
from ift_ros.ros.settings import set_request
from ift_ros.ros.tools import stage_wait
from ift_ros.ros.tools.campaign_goal import ENDED_STATUSES, RESULT_RETRY_S, CampaignGoal
from ift_ros.ros.tools.campaign_send import STATUS_TOPIC, CampaignSender
from ift_ros.ros.tools.discovery import DISCOVERY_RANGES, set_discovery
from ift_ros.ros.tools.stage_wait import STAGE_RECHECK_S, STAGE_VISIBLE_S

__all__ = [
    "DISCOVERY_RANGES",
    "ENDED_STATUSES",
    "RESULT_RETRY_S",
    "STAGE_RECHECK_S",
    "STAGE_VISIBLE_S",
    "STATUS_TOPIC",
    "CampaignGoal",
    "GraphClient",
    "set_discovery",
    "tune_request",
]


def tune_request(**fields: Any) -> Tune.Request:
    """A ``Tune`` request that names ``fields`` (``None``: left unset, so the tuner's value, the scenario's,
    holds). Settings are given as plain values: ``constrained=False``, ``sb_db=8.0`` or a curve
    ``sb_db=[(10, 6), (1000, 9)]`` (:func:`ift_ros.ros.settings.set_request`).

    Raises
    ------
    InvalidParameterError
        For a name that is not a request field.
    """
    return set_request(Tune.Request(), fields)


class GraphClient:
    """A node in its own context on ``domain_id`` that talks to the graph.

    Parameters
    ----------
    domain_id : int, optional
        ``ROS_DOMAIN_ID`` of the graph; default the environment's (0 if unset).
    node_name : str, optional
        Default ``ift_ros_client_<pid>``.
    namespace : str, optional
        The graph's namespace (``launch.py --namespace``): relative names (``tuner/tune``, ``controller``) resolve
        under it. Default none.

    Raises
    ------
    InvalidParameterError
        For a namespace ROS refuses (:func:`~ift_ros.ros.names.normalize_namespace`).
    """

    def __init__(self, *, domain_id: int | None = None, node_name: str | None = None, namespace: str = "") -> None:
        if domain_id is None:
            domain_id = int(os.environ.get("ROS_DOMAIN_ID", "0") or 0)
        self.domain_id = domain_id
        self.namespace = normalize_namespace(namespace)  # before anything is made: bad input changes nothing
        self.context = Context()
        # no rclpy signal handlers: Ctrl-C is a KeyboardInterrupt in the caller, whose ``with`` cleans up
        rclpy.init(context=self.context, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(
            node_name or f"ift_ros_client_{os.getpid()}", namespace=self.namespace, context=self.context
        )
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._clients: dict[tuple[Any, str], Any] = {}
        # calls and waits run in the calling thread, on this client's own executor
        self._caller = Caller(self.node, executor=self.executor, restart_wait_s=0.0)
        self._campaigns = CampaignSender(self)

    @property
    def goal_answers_lost(self) -> int:
        """Campaign goals whose answer did not come, found accepted from the action's status or rejected."""
        return self._campaigns.goal_answers_lost

    def close(self) -> None:
        """Destroy the node and shut the context down."""
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        if self.context.ok():
            rclpy.shutdown(context=self.context)

    def __enter__(self) -> GraphClient:
        return self

    def __exit__(self, *exc: type[BaseException] | BaseException | TracebackType | None) -> None:
        self.close()

    def spin_until(self, done: Callable[[], bool], timeout_s: float) -> bool:
        """Spin this client's executor until ``done()`` or ``timeout_s`` seconds; returns ``done()``."""
        return self._caller.spin_until(done, timeout_s)

    def wait_for(
        self, future: Any, timeout_s: float, *, what: str = "the answer", watch: PeerWatch | None = None
    ) -> bool:
        """Spin until ``future`` is done (True) or ``timeout_s`` (False); raises GraphError if the node ``watch``
        follows dies meanwhile (:meth:`~ift_ros.ros.runtime.Caller.wait_for`)."""
        return self._caller.wait_for(future, timeout_s, what=what, watch=watch)

    def call(
        self,
        srv_type: Any,
        name: str,
        request: Any,
        timeout_s: float,
        *,
        discovery_timeout_s: float = 30.0,
        peer: Peer | None = None,
    ) -> Any:
        """Call a service and return its response; the calling thread spins this client's executor until it is there.

        The service's client is made on the first call and kept, so later calls pay no discovery.

        Raises
        ------
        GraphError
            If the service is not discovered within ``discovery_timeout_s``, does not answer in ``timeout_s``, or
            ``peer`` (the serving node) dies while the call is pending.
        """
        client = self._clients.get((srv_type, name))
        if client is None:
            client = self._clients[(srv_type, name)] = self.node.create_client(srv_type, name)
        if not self.spin_until(client.service_is_ready, discovery_timeout_s):
            raise GraphError(
                f"service {client.srv_name} not found on domain {self.domain_id} within {discovery_timeout_s:g} s"
            )
        return self._caller.call(client, request, timeout_s, peer=peer, discovery_timeout_s=0.0)

    def tune(
        self,
        request: Tune.Request,
        *,
        timeout_s: float = 3600.0,
        on_progress: Callable[[TuningProgress], None] | None = None,
        discovery_timeout_s: float = 30.0,
    ) -> Tune.Response:
        """Call ``/tuner/tune``; ``on_progress`` gets every ``/tuner/progress`` message meanwhile."""
        sub = None
        tuner = Peer(self.node, "tuner")
        if on_progress is not None:
            sub = self.node.create_subscription(TuningProgress, "tuner/progress", on_progress, STREAM)
            self.spin_until(lambda: sub.get_publisher_count() > 0, min(discovery_timeout_s, 5.0))
        try:
            return self.call(
                Tune, "tuner/tune", request, timeout_s, discovery_timeout_s=discovery_timeout_s, peer=tuner
            )
        finally:
            tuner.destroy(self.node)
            if sub is not None:
                self.node.destroy_subscription(sub)

    def wait_for_stage(self, timeout_s: float) -> float:
        """Wait until the stage's lifecycle state is ``active`` (``stage/get_state``; a graph just launched activates
        its stage once every node's services are visible); returns how long it waited, s. A stage this client does
        not see within :data:`STAGE_VISIBLE_S` (on another host, behind discovery it does not share) is left to the
        tuner, which refuses a campaign while its stage is not active.

        Raises
        ------
        GraphError
            If the stage, once seen, is not active within ``timeout_s``, naming its state.
        """
        return stage_wait.wait_for_stage(self, timeout_s)

    def parameters(self, node: str, timeout_s: float = 10.0) -> dict[str, Any]:
        """Every parameter of ``node`` (e.g. ``controller``) by name, as Python values (what ``ros2 param dump``
        reads)."""
        from rcl_interfaces.srv import GetParameters, ListParameters
        from rclpy.parameter import parameter_value_to_python

        names = list(
            self.call(ListParameters, f"{node}/list_parameters", ListParameters.Request(), timeout_s).result.names
        )
        values = self.call(GetParameters, f"{node}/get_parameters", GetParameters.Request(names=names), timeout_s)
        return {n: parameter_value_to_python(v) for n, v in zip(names, values.values, strict=True)}

    def send_campaign(
        self,
        request: Tune.Request,
        *,
        on_feedback: Callable[[TuningProgress], None] | None = None,
        discovery_timeout_s: float = 30.0,
        timeout_s: float = 10.0,
        needs_stage: bool = True,
    ) -> CampaignGoal:
        """Send a campaign to the ``/tuner/campaign`` action (the goal has the request's fields); returns the
        accepted goal, whose result, feedback and cancel are waited for in the calling thread.

        The goal is sent once the stage is active (:meth:`wait_for_stage`; ``needs_stage=False``: at once, for a
        graph without a stage, such as a test's stand-in tuner): the tuner refuses a campaign on a stage that is not,
        and a graph launched a moment ago activates its stage last.

        Raises
        ------
        GraphError
            If the action is not found or the stage is not active in ``discovery_timeout_s``, the goal is not
            answered in ``timeout_s``, or the tuner rejects it (a campaign is running).
        """
        return self._campaigns.send(
            request,
            on_feedback=on_feedback,
            discovery_timeout_s=discovery_timeout_s,
            timeout_s=timeout_s,
            needs_stage=needs_stage,
        )

"""A client of the graph for programs without the ros2 CLI: call ``/tuner/tune`` and follow ``/tuner/progress``,
or run a campaign through the ``/tuner/campaign`` action (feedback, cancel).

It uses its own rclpy context (so it can live next to other contexts, e.g. in tests) on an explicit domain, and
spins its own single-threaded executor in the calling thread; every wait is bounded, and a tune call ends at once
(failing) when the tuner dies during the campaign (:class:`~ift_ros.ros.runtime.Peer`).
"""

from __future__ import annotations

import os
import time
import uuid
import weakref
from collections.abc import Callable, MutableMapping, Sequence
from types import TracebackType
from typing import Any

import rclpy
from action_msgs.msg import GoalStatus, GoalStatusArray
from ift_ros_msgs.msg import TuningProgress
from ift_ros_msgs.srv import Tune
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import qos_profile_action_status_default
from rclpy.signals import SignalHandlerOptions
from unique_identifier_msgs.msg import UUID  # type: ignore[import-untyped]

from ift_ros.ros import convert
from ift_ros.ros.errors import GraphError, InterfaceError
from ift_ros.ros.interface_profile import check_interface, interface_profile
from ift_ros.ros.names import normalize_namespace, qualified
from ift_ros.ros.runtime import STREAM, Caller, Peer
from ift_ros.ros.runtime.liveness import IDLE
from ift_ros.ros.runtime.peer_watch import PeerWatch
from ift_ros.ros.settings import set_request
from ift_ros.ros_env import LOOPBACK_RANGE, PROFILE_VARS, RANGE_VAR, ensure_fastdds_profile

DISCOVERY_RANGES = ("LOCALHOST", "SUBNET", "OFF", "SYSTEM_DEFAULT")

ENDED_STATUSES = (GoalStatus.STATUS_SUCCEEDED, GoalStatus.STATUS_ABORTED, GoalStatus.STATUS_CANCELED)

RESULT_RETRY_S = 1.0
"""A goal whose status says it ended and whose result has not come this long after is asked for its result again,
s (the action server keeps results; DDS here lost service answers between live nodes, see
:mod:`ift_ros.ros.runtime.serve`). Also how long a goal's or a cancel's answer is waited for before the action's
status topic is asked instead (a goal it lists was accepted; a cancel is sent again until the status shows it)."""

STAGE_RECHECK_S = 0.5
STAGE_VISIBLE_S = 5.0
"""How long the client looks for the stage's ``get_state`` once the tuner's action is there (s): on one host a
graph's services appear within a second of each other; a stage on another host behind discovery this client does
not share stays unseen, and the tuner, which sees it, judges it before it claims anything."""
"""While the stage is not active, how often its state is asked for again, s (a ``stage/transition_event`` to active
ends the wait at once; the event sent before this client's reader matched is lost, the next ask finds it)."""

STATUS_TOPIC = "tuner/campaign/_action/status"
"""The campaign action's goal statuses (latched, published by the server on every change)."""


def set_discovery(
    discovery: str | None,
    static_peers: str = "",
    env: MutableMapping[str, str] | None = None,
    *,
    interface: str = "",
) -> None:
    """Limit DDS discovery for this process (before ``rclpy.init``), or for a child's environment ``env``:
    ``LOCALHOST`` by default.

    ``LOCALHOST`` drops ``ROS_STATIC_PEERS`` from the environment unless ``static_peers`` (``;``-separated hosts) names
    some on purpose. Without them it is carried out by the project's loopback profile (see
    :func:`ift_ros.ros_env.ensure_fastdds_profile`): the range variable reads ``SYSTEM_DEFAULT`` afterwards.

    With ``interface`` (a tunnel's, e.g. ``wg0``) DDS uses that interface only, and ``static_peers`` are the tunnel
    peers' addresses: a profile generated for them (:mod:`ift_ros.ros.interface_profile`) replaces any other,
    ``ROS_STATIC_PEERS`` is dropped (the peers are in the profile), and the range reads ``SYSTEM_DEFAULT``.

    Raises
    ------
    ValueError
        For a range other than :data:`DISCOVERY_RANGES`.
    InterfaceError
        With ``interface`` (a ``ValueError`` too): a range other than ``LOCALHOST``, an absent interface or one
        without an IPv4 address, or a peer not reached through it. Nothing in the environment is changed then.
    """
    env = os.environ if env is None else env
    value = (discovery or "LOCALHOST").upper()
    if value not in DISCOVERY_RANGES:
        raise ValueError(f"discovery {discovery!r}: must be one of {DISCOVERY_RANGES}")
    if interface:
        _bind_to_interface(value, interface, static_peers, env)
        return
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = value
    env.pop("ROS_LOCALHOST_ONLY", None)  # deprecated; it would override the range
    if value == "LOCALHOST":
        env.pop("ROS_STATIC_PEERS", None)  # a stray shell setting must not open the graph
    if static_peers:
        env["ROS_STATIC_PEERS"] = static_peers
    ensure_fastdds_profile(env)  # after the peers: they decide between the loopback and the builtin profile


def _bind_to_interface(discovery: str, interface: str, static_peers: str, env: MutableMapping[str, str]) -> None:
    if discovery != "LOCALHOST":
        raise InterfaceError(
            f"discovery {discovery}: with an interface ({interface}) the graph is found through the tunnel peers "
            "only; leave discovery at LOCALHOST"
        )
    bound = check_interface(interface, static_peers)  # raises before anything changes
    profile = interface_profile(bound)
    env[RANGE_VAR] = LOOPBACK_RANGE  # rmw_fastrtps leaves the transports to the profile
    env.pop("ROS_LOCALHOST_ONLY", None)
    env.pop("ROS_STATIC_PEERS", None)  # the peers are in the profile; rmw must not add locators of its own
    env.pop(PROFILE_VARS[1], None)
    env[PROFILE_VARS[0]] = str(profile)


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
        self._actions: dict[str, Any] = {}
        # calls and waits run in the calling thread, on this client's own executor
        self._caller = Caller(self.node, executor=self.executor, restart_wait_s=0.0)
        self.goal_answers_lost = 0
        """Campaign goals whose answer did not come and that the action's status showed accepted."""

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
        from lifecycle_msgs.msg import TransitionEvent
        from lifecycle_msgs.srv import GetState

        t0 = time.monotonic()
        deadline = t0 + timeout_s
        activated: list[bool] = []
        told = False  # the log says once that this client waits

        def on_event(m: TransitionEvent) -> None:
            if m.goal_state.label == "active":
                activated.append(True)

        sub = self.node.create_subscription(TransitionEvent, "stage/transition_event", on_event, 10)
        stage = qualified(self.namespace, "stage")
        try:
            while True:
                left = max(deadline - time.monotonic(), 0.0)
                try:
                    ans = self.call(
                        GetState,
                        "stage/get_state",
                        GetState.Request(),
                        max(left, 1.0),
                        discovery_timeout_s=left if told else min(left, STAGE_VISIBLE_S),
                    )
                except GraphError:
                    if told:
                        raise
                    self.node.get_logger().info(
                        f"{stage} is not visible from here within {STAGE_VISIBLE_S:g} s: the tuner judges its state"
                    )
                    return time.monotonic() - t0
                state = str(ans.current_state.label)
                if state == "active":
                    return time.monotonic() - t0
                left = deadline - time.monotonic()
                if not told:
                    self.node.get_logger().info(f"{stage} is {state}: waiting for it to be active ({left:.1f} s left)")
                    told = True
                if left <= 0.0:
                    raise GraphError(
                        f"{stage} is {state}, not active, after {timeout_s:g} s (a launcher activates it once the "
                        f"graph is up; else `ros2 lifecycle set {stage} activate`)"
                    )
                self.spin_until(lambda: bool(activated), min(STAGE_RECHECK_S, left))
                activated.clear()
        finally:
            self.node.destroy_subscription(sub)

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
        from ift_ros_msgs.action import Tune as TuneAction
        from rclpy.action.client import ActionClient

        t0 = time.monotonic()
        goal = convert.copy_fields(request, TuneAction.Goal())
        action = self._actions.get("tuner/campaign")
        if action is None:
            action = self._actions["tuner/campaign"] = ActionClient(self.node, TuneAction, "tuner/campaign")
        if not self.spin_until(action.server_is_ready, discovery_timeout_s):
            raise GraphError(
                f"action {qualified(self.namespace, 'tuner/campaign')} not found on domain {self.domain_id} "
                f"within {discovery_timeout_s:g} s"
            )
        if needs_stage:  # a graph still coming up activates its stage last
            self.wait_for_stage(max(discovery_timeout_s - (time.monotonic() - t0), 0.0))

        def feedback(m: Any) -> None:
            if on_feedback is not None:
                on_feedback(m.feedback.progress)

        # the tuner instance the goal goes to, known before it is sent: if it dies and the launcher restarts it,
        # the wait for the result must end, not follow the new instance (which knows nothing of this goal)
        tuner = Peer(self.node, "tuner")
        statuses: dict[bytes, int] = {}
        heard: list[bool] = []  # whether a status message came (the latched one, or one since): the topic works

        def on_status(m: GoalStatusArray) -> None:
            heard[:] = [True]
            for st in m.status_list:
                statuses[bytes(st.goal_info.goal_id.uuid)] = int(st.status)

        status_sub = self.node.create_subscription(
            GoalStatusArray, qualified(self.namespace, STATUS_TOPIC), on_status, qos_profile_action_status_default
        )
        try:
            self.spin_until(lambda: tuner.known, min(timeout_s, 5.0))
            watch = PeerWatch(tuner)
            goal_id = UUID(uuid=list(uuid.uuid4().bytes))
            key = bytes(goal_id.uuid)
            busy = tuner.beat.state if tuner.beat.state != IDLE else ""  # the tuner must reject the goal
            sent = action.send_goal_async(goal, feedback_callback=feedback, goal_uuid=goal_id)
            handle = self._goal_answer(
                action, sent, goal_id, lambda: statuses.get(key, 0), tuner, timeout_s, busy=busy, heard=heard
            )
        except BaseException:
            tuner.destroy(self.node)
            raise
        finally:
            self.node.destroy_subscription(status_sub)
        if not handle.accepted:
            tuner.destroy(self.node)
            raise GraphError(
                "the tuner rejected the campaign: one is running (one at a time; "
                "`ros2 service call /tuner/cancel std_srvs/srv/Trigger` cancels it)"
            )
        return CampaignGoal(self, handle, tuner, watch)

    def _goal_answer(
        self,
        action: Any,
        sent: Any,
        goal_id: Any,
        status: Callable[[], int],
        tuner: Peer,
        timeout_s: float,
        *,
        busy: str = "",
        heard: Sequence[bool] = (),
    ) -> Any:
        """The goal handle of ``sent`` (a goal request): its answer, or, when that is late by
        :data:`RESULT_RETRY_S`, a handle made from the action's status topic once it lists the goal (the goal was
        accepted and its answer lost on the way: DDS here loses answers).

        A rejection's answer can be lost too, and a rejected goal is never listed. When the tuner said it was in
        ``busy`` (a campaign) as the goal was sent, and twice :data:`RESULT_RETRY_S` later the status topic
        (``heard`` from: its latched message or a newer one) still does not list the goal while the tuner still
        says it is busy, the goal was rejected: one campaign at a time."""
        from rclpy.action.client import ClientGoalHandle

        deadline = time.monotonic() + timeout_s
        late_at = time.monotonic() + RESULT_RETRY_S
        what = qualified(self.namespace, "tuner/campaign")
        while not sent.done():
            if time.monotonic() >= deadline:
                state = tuner.beat.state
                busy = f" (the tuner says it is in {state}: it would reject the goal)" if state != IDLE else ""
                raise GraphError(f"{what} did not answer the goal within {timeout_s:g} s{busy}")
            self.spin_until(sent.done, min(0.1, max(deadline - time.monotonic(), 0.0)))
            if (
                busy
                and not sent.done()
                and time.monotonic() >= late_at + RESULT_RETRY_S
                and any(heard)
                and status() == 0
                and tuner.beat.state != IDLE
            ):
                self.node.get_logger().warning(
                    f"{what}: the answer to the goal did not come; the tuner was in {busy} and the status does not "
                    "list the goal: it was rejected"
                )
                _forget_goal_request(action, goal_id)
                self.goal_answers_lost += 1
                return _Rejected()
            if not sent.done() and time.monotonic() >= late_at and status() >= GoalStatus.STATUS_ACCEPTED:
                # Accepted, its answer lost: a handle of our own, and the late answer (if it comes) is ignored
                _forget_goal_request(action, goal_id)
                self.node.get_logger().warning(
                    f"{what}: the answer to the goal did not come; its status says it was accepted"
                )
                response = action._action_type.Impl.SendGoalService.Response(accepted=True)
                handle = ClientGoalHandle(action, goal_id, response)
                action._goal_handles[bytes(goal_id.uuid)] = weakref.ref(handle)
                self.goal_answers_lost += 1
                return handle
        return sent.result()


def _forget_goal_request(action: Any, goal_id: Any) -> None:
    """Drop the action client's pending request of ``goal_id``, so that its late answer, if it comes, is ignored
    (rclpy has no public call for it)."""
    for seq, gid in list(action._goal_sequence_number_to_goal_id.items()):
        if bytes(gid.uuid) == bytes(goal_id.uuid):
            action._goal_sequence_number_to_goal_id.pop(seq, None)
            action._pending_goal_requests.pop(seq, None)


class _Rejected:
    """A goal found rejected after its answer was lost (:meth:`GraphClient._goal_answer`)."""

    accepted = False


class CampaignGoal:
    """An accepted ``/tuner/campaign`` goal: wait for its result, or cancel it (bounded waits, in this thread)."""

    def __init__(self, client: GraphClient, handle: Any, tuner: Peer, watch: PeerWatch) -> None:
        self._client = client
        self._handle = handle
        self._result = handle.get_result_async()
        self.tuner = tuner
        self._watch = watch  # one watch over every slice of the wait: the instance that runs the goal
        self._ended_at: float | None = None  # when the goal's status said it ended, with no result here yet
        self.result_requests = 1
        """``get_result`` requests sent (more than one: an answer was late or lost, see :meth:`wait`)."""
        self.cancel_requests = 0
        """Cancel requests sent (more than one: an answer was late or lost, see :meth:`cancel`)."""

    @property
    def done(self) -> bool:
        return bool(self._result.done())

    def wait(self, timeout_s: float) -> Any | None:
        """Spin until the result is there or ``timeout_s``; returns it (``ift_ros_msgs/action/Tune`` result) or None.

        Called in slices until it returns the result: when the goal's status has said it ended for
        :data:`RESULT_RETRY_S` and no result came, the result is asked for again.

        Raises
        ------
        GraphError
            If the tuner dies meanwhile ("/tuner went away").
        """
        if self._client.wait_for(self._result, timeout_s, what="campaign /tuner/campaign", watch=self._watch):
            return self._result.result().result
        if self._handle.status in ENDED_STATUSES:  # ended, but its result is late or lost (DDS here loses answers)
            now = time.monotonic()
            self._ended_at = self._ended_at or now
            if now - self._ended_at >= RESULT_RETRY_S:  # ask again: the action server keeps the result
                self._result = self._handle.get_result_async()
                self.result_requests += 1
                self._ended_at = now
        return None

    def cancel(self, timeout_s: float = 10.0) -> bool:
        """Ask the tuner to cancel; returns whether it accepted (it stops once the call in flight has ended).

        A cancel whose answer has not come within :data:`RESULT_RETRY_S` is sent again (cancelling twice is
        harmless), until it is answered or the goal's status shows it canceling or ended."""
        deadline = time.monotonic() + timeout_s
        shown = (GoalStatus.STATUS_CANCELING, *ENDED_STATUSES)
        while time.monotonic() < deadline:
            fut = self._handle.cancel_goal_async()
            self.cancel_requests += 1
            wait = min(RESULT_RETRY_S, max(deadline - time.monotonic(), 0.0))

            def over(f: Any = fut) -> bool:
                return bool(f.done()) or self._handle.status in shown

            if self._client.spin_until(over, wait):
                if fut.done():
                    return bool(fut.result().goals_canceling) or self._handle.status in shown
                return True
        return False

    def close(self) -> None:
        self.tuner.destroy(self._client.node)

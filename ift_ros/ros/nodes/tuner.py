"""The ``/tuner`` node: the ``/tuner/tune`` service and the ``/tuner/campaign`` action run the core's campaign
against the graph.

``/tuner/tune`` (``ift_ros_msgs/srv/Tune``) runs :func:`ift_ros.core.tune.campaign.run_campaign` with a
:class:`~ift_ros.ros.nodes.graph_rig.GraphRig` (experiments from ``/orchestrator``, parameters applied to
``/controller``), publishes ``/tuner/progress`` after every iteration and once at the end (``done``, ``failed``
or ``cancelled``), and answers when the campaign ends. ``/tuner/campaign`` (``ift_ros_msgs/action/Tune``,
:mod:`~ift_ros.ros.nodes.campaign_action`) does the same as an action with feedback and cancel; ``/tuner/cancel``
(``std_srvs/srv/Trigger``) cancels a campaign however it was started. One campaign at a time across both: a
request while one runs is answered ``success: false`` at once. The campaign runs in a worker thread; the node's
executor keeps serving its other callbacks (parameters, the clients' answers, the busy answer, a cancel) meanwhile.

Everything a request can get wrong is refused before anything runs or is recorded: the settings (named, with
their ranges; one its mode does not read, see :func:`~ift_ros.core.tune.campaign.check_request_applies`),
``feedback_parameters`` (an unknown or repeated name, a notch the controller does not have),
``initial_parameters``, a mode the controller cannot tune, and (feedback) settings the controller's
safety gate would refuse mid-campaign: ``constrained: false`` while ``/controller``'s ``safety.check_bound`` is on,
or a bound looser than the gate's. With the gate's bound switched off on purpose, an unconstrained campaign runs
and says so in its answer (the gate still checks stability). A campaign asked for while the stage is not active (a
graph still coming up) is refused too, before the controller is claimed (``ift-ros tune`` first waits for the stage
to be active, within its ``--wait``). If a node the campaign needs dies, the campaign fails
within about a second (or its timeout), the bag is closed, and the controller keeps its last accepted set.

The tuner knows the scenario only through :func:`~ift_ros.ros.nodes.tuner_view.tuner_view`: trajectory, controller
structure, tuning settings. Experiment ids continue across campaigns (the first starts at the scenario's
``first_experiment_id``), so every experiment of the node's life has its own disturbance realisation.
"""

from __future__ import annotations

import dataclasses
import itertools
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from ift_ros_msgs.msg import CampaignInfo, SensitivityCheck, TuningProgress
from ift_ros_msgs.srv import StartBag, StopBag, Tune
from rcl_interfaces.msg import ParameterEvent, SetParametersResult
from rcl_interfaces.srv import GetParameters
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python

from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.model.controllers import (
    FEEDBACK_RHO_NAMES,
    FEEDFORWARD_RHO_NAMES,
    ControllerParams,
    feedback_names,
    feedforward_names,
)
from ift_ros.core.records import campaign_to_dict, structure_to_dict, to_yaml, trajectory_to_dict
from ift_ros.core.tune.autotune import refined_names, rho_named
from ift_ros.core.tune.campaign import CampaignLog, CampaignSettings, rho_of, run_campaign
from ift_ros.core.tune.ff_tuning import check_feedforward_reference
from ift_ros.core.tune.ift import FeedbackSettings, SensitivityBound, sensitivity_db
from ift_ros.core.tune.modes import GATED_MODES, CampaignMode
from ift_ros.core.tune.precedence import Resolved, resolve
from ift_ros.core.tune.safety import campaign_within_gate, check_controller, feedback_part
from ift_ros.core.tune.tuning import CampaignOutcome, CampaignResult, TuningStep
from ift_ros.errors import CampaignCancelledError, IftRosError, InvalidParameterError, UnsafeControllerError
from ift_ros.ros import convert, params
from ift_ros.ros import settings as settings_io
from ift_ros.ros.errors import GraphError
from ift_ros.ros.names import qualified
from ift_ros.ros.nodes.campaign_action import CampaignAction
from ift_ros.ros.nodes.campaign_bag import CampaignBag
from ift_ros.ros.nodes.graph_rig import GraphRig
from ift_ros.ros.nodes.health import tuner_health
from ift_ros.ros.nodes.options import TunerOptions
from ift_ros.ros.nodes.tuner_view import TunerView, tuner_view
from ift_ros.ros.runtime import (
    LATCHED,
    STREAM,
    Caller,
    Diagnostics,
    Peer,
    announce_alive,
    declare_restart_wait,
    declare_typed,
    now_stamp,
    run_nodes,
    threaded,
)
from ift_ros.ros.runtime.options import declare_options

FEEDBACK_REPORTED = (
    "feedback.sb_db",
    "feedback.epsilon_db",
    "feedback.alpha_m2",
    "feedback.gamma0",
    "feedback.frf_margin_db",
)
"""The feedback settings a campaign's answer names with their sources."""
AUTOTUNE_REPORTED = ("feedback.sb_db", "feedback.epsilon_db", "placement.margin_db")
"""What an autotune campaign's answer names with their sources (it keeps ``|S| <= S_b - margin`` on the FRF)."""

STAGE_ACTIVE = "active"
"""The stage's lifecycle state (``lifecycle_msgs/msg/State`` label) in which it runs experiments."""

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


def campaign_settings(
    view: TunerView, req: Tune.Request, *, parameters: Mapping[str, Any] | None = None, first_experiment_id: int
) -> Resolved:
    """The campaign's settings: the scenario's, under the tuner's ``tuning.*`` ``parameters`` (flat names, from
    :func:`~ift_ros.ros.settings.settings_from_parameters`), under what the request names; validated by the core,
    with where each came from (:func:`ift_ros.core.tune.precedence.resolve`).

    A notch index the controller does not have is refused by :meth:`TunerNode._preflight`, which knows it.

    Raises
    ------
    InvalidParameterError
        Naming the setting (``mode``, ``iterations``, ``sb_db``, ``feedback.epsilon_db``, ``feedback_parameters``,
        ...).
    """
    resolved = resolve(
        view.campaign, view.campaign_keys, parameters=parameters, request=settings_io.request_overrides(req)
    )
    return Resolved(dataclasses.replace(resolved.settings, first_experiment_id=first_experiment_id), resolved.sources)


def expectations_without(published: dict[str, int], nodes: set[str], namespace: str = "/") -> dict[str, int]:
    """What a bag must hold (topic -> messages) less the topics of ``nodes`` (``<namespace>/<node>/...``): a node
    that died took with it what it had published and not yet delivered, so a bag waiting for it would only time
    out."""
    return {t: n for t, n in published.items() if not any(t.startswith(qualified(namespace, d) + "/") for d in nodes)}


def with_rho(
    base: ControllerParams,
    mode: str,
    rho: Sequence[float],
    names: Sequence[str] = FEEDBACK_RHO_NAMES,
    *,
    feedforward: Sequence[str] = FEEDFORWARD_RHO_NAMES,
) -> ControllerParams:
    """``base`` with the tuned vector of ``mode`` replaced by ``rho`` (``initial_parameters``; feedback: the
    parameters ``names``; feedforward: the gains ``feedforward``).

    Raises
    ------
    InvalidParameterError
        If ``rho`` has the wrong length or makes an invalid controller.
    """
    try:
        if mode == CampaignMode.FEEDBACK:
            return base.with_feedback_vector(names, rho)
        if mode == CampaignMode.FEEDFORWARD:
            return base.with_feedforward_vector(feedforward, rho)
        return base.with_ripple_theta(rho)
    except InvalidParameterError as exc:
        raise InvalidParameterError("initial_parameters", list(rho), str(exc)) from None


@dataclasses.dataclass
class _JudgedSets:
    """What ``tuner/sensitivity`` has shown of a campaign: the FRF the rig held before it (a set is shown on the
    campaign's own), the refused candidates shown, the loop last shown as applied."""

    frf_before: FrequencyResponse | None
    loop: ControllerParams | None
    refused: int = 0


class TunerNode(Node):
    """The tuner as a node (see the module docstring)."""

    def __init__(self, node_name: str = "tuner", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self._options = declare_options(self, TunerOptions)
        start_options = self._options.current
        self._view: TunerView = tuner_view(start_options.scenario)
        start = settings_io.tuning_parameter_values(self._view.campaign)
        for tp in settings_io.tuning_parameters():
            spec = params.ParamSpec(tp.name, tp.kind, tp.setting)
            declare_typed(self, tp.name, start[tp.name], params.descriptor(spec, ts_s=self._view.ts_s))
        self._tuning_parameters()  # a --params-file's values are checked here: a bad one stops the node at start
        self.add_on_set_parameters_callback(self._on_set_tuning)
        first = start_options.first_experiment_id
        self._next_id = first if first >= 0 else self._view.campaign.first_experiment_id
        self._busy = threading.Lock()
        self._campaign: str = ""
        self._count = itertools.count(1)
        group = ReentrantCallbackGroup()  # the heartbeats must not wait for the tune task
        self._caller = Caller(self)
        declare_restart_wait(self, self._caller)
        self.rig = GraphRig(
            self,
            self._view.trajectory,
            caller=self._caller,
            callback_group=group,
            timeout_s=start_options.timeout_s,
            apply_timeout_s=start_options.apply_timeout_s,
        )
        self._progress = self.create_publisher(TuningProgress, "~/progress", STREAM)
        self._sensitivity = self.create_publisher(SensitivityCheck, "~/sensitivity", STREAM)
        self._info = self.create_publisher(CampaignInfo, "~/campaign", LATCHED)
        self._recorder = Peer(self, "recorder", callback_group=group)
        self._bag = CampaignBag(
            self._caller,
            self._caller.client(StartBag, "recorder/start"),  # the recorder of this graph's namespace
            self._caller.client(StopBag, "recorder/stop"),
            self._recorder,
            self.get_logger(),
            self.get_fully_qualified_name(),
        )
        self._instances: dict[str, tuple[Peer, str]] = {}  # publishing nodes' instances when the campaign began
        self._feedback: Callable[[TuningProgress], None] | None = None  # the action goal's, while one runs
        self._state = ""  # how the campaign last run ended: done, failed, cancelled
        self._total = 0  # iterations of the campaign running, over every part
        self._foreign: list[str] = []  # /controller changes others made during the campaign
        # /parameter_events as this node's own events are remapped (/NS/parameter_events in a namespaced graph)
        self._parameter_events = self.resolve_topic_name("/parameter_events")
        self._controller_name = qualified(self.get_namespace(), "controller")
        self._caller.subscription(ParameterEvent, self._parameter_events, self._on_parameter_event, STREAM)
        self._controller_params = self._caller.client(GetParameters, "controller/get_parameters")
        self.create_service(Tune, "~/tune", threaded(self, self._on_tune), callback_group=group)
        self._action = CampaignAction(self, callback_group=group)
        self._alive = announce_alive(self)
        self.diagnostics = Diagnostics(self, lambda: tuner_health(self))
        self.get_logger().info(
            f"scenario {self._view.name}: trajectory {self._view.trajectory.name} "
            f"({self._view.trajectory.duration_s:g} s), next experiment id {self._next_id}"
        )

    @property
    def next_experiment_id(self) -> int:
        return self._next_id

    # -- the tuning.* parameters ----------------------------------------------------------------------------
    def _tuning_parameters(self, changes: Sequence[Parameter] = ()) -> dict[str, Any]:
        """The campaign settings the ``tuning.*`` parameters say (flat names), with ``changes`` applied; checked by
        resolving them over the scenario.

        Raises
        ------
        InvalidParameterError
            Naming the setting.
        """
        names = [tp.name for tp in settings_io.tuning_parameters()]
        values = {n: self.get_parameter(n).value for n in names}
        values.update({p.name: p.value for p in changes if p.name in values})
        flat = settings_io.settings_from_parameters(values)
        resolve(self._view.campaign, self._view.campaign_keys, parameters=flat)
        return flat

    def _on_set_tuning(self, changes: list[Parameter]) -> SetParametersResult:
        """Refuse a ``tuning.*`` set that makes invalid campaign settings (it applies from the next campaign)."""
        if not any(p.name.startswith(settings_io.TUNING_PREFIX) for p in changes):
            return SetParametersResult(successful=True)
        try:
            self._tuning_parameters(changes)
        except (IftRosError, TypeError, ValueError) as exc:
            named = ", ".join(p.name for p in changes if p.name.startswith(settings_io.TUNING_PREFIX))
            return SetParametersResult(successful=False, reason=f"{named}: {exc}")
        return SetParametersResult(successful=True)

    # -- the service, the action ----------------------------------------------------------------------------
    def _on_tune(self, req: Tune.Request, resp: Tune.Response) -> Tune.Response:
        return self.run_request(req, resp)[1]

    @property
    def running(self) -> str:
        """The id of the campaign running, or ""."""
        return self._campaign if self._busy.locked() else ""

    def run_request(
        self, req: Tune.Request, resp: Tune.Response, *, feedback: Callable[[TuningProgress], None] | None = None
    ) -> tuple[str, Tune.Response]:
        """Run one campaign (for ``/tuner/tune`` or ``/tuner/campaign``), one at a time; blocks its caller.

        ``feedback`` gets each iteration's progress message. Returns how it ended (``"done"``, ``"failed"``,
        ``"cancelled"``) and the answer; a request while a campaign runs fails at once, naming it.
        """
        if not self._busy.acquire(blocking=False):
            resp.success = False
            resp.message = (
                f"busy: campaign {self._campaign} is running; one campaign at a time, try again when it ends "
                "(or cancel it: /tuner/cancel)"
            )
            return "failed", resp
        try:
            self.rig.cancel.clear()  # a cancel is for the campaign it was asked during
            self._feedback, self._state = feedback, "failed"
            resp = self._tune(req, resp)
            return self._state, resp
        finally:
            self._feedback = None
            self._alive.idle()
            self._busy.release()

    def cancel(self) -> str:
        """Ask the running campaign to stop once the call in flight has ended; returns its id ("" if none runs)."""
        running = self.running
        if running:
            self.rig.cancel.set()
            self.get_logger().info(f"campaign {running}: cancel asked for; it stops once the call in flight has ended")
        return running

    def _tune(self, req: Tune.Request, resp: Tune.Response) -> Tune.Response:
        campaign_id = f"{self._view.name}-{next(self._count):03d}-{time.strftime('%Y%m%dT%H%M%S')}"
        self._campaign = resp.campaign_id = campaign_id
        self._alive.busy(f"campaign:{campaign_id}")  # no bound: the executor keeps serving meanwhile
        mode = str(req.mode) or self._view.campaign.mode  # the campaign's, once its settings are resolved
        rig = self.rig
        options = self._options.current
        rig.timeout_s, rig.apply_timeout_s = options.timeout_s, options.apply_timeout_s
        rig.published = {}  # what this campaign publishes: the recorder waits for all of it before closing its bag
        publishers = {p.name: p for p in (rig.stage, rig.orchestrator, rig.controller)}
        self._instances = {name: (peer, peer.current()) for name, peer in publishers.items()}
        t0 = time.perf_counter()
        ids_before = len(rig.experiment_ids)
        self._total = int(req.iterations)
        try:
            resolved = campaign_settings(
                self._view, req, parameters=self._tuning_parameters(), first_experiment_id=self._next_id
            )
            settings = resolved.settings
            self._total = settings.total_iterations
            resp.settings_yaml = to_yaml(resolved.report())
            rho0, note = self._preflight(settings, req)
            mode = settings.mode
            if mode in GATED_MODES:
                promise = resolved.line(AUTOTUNE_REPORTED if mode == CampaignMode.AUTOTUNE else FEEDBACK_REPORTED)
                note = f"{promise}; {note}" if note else promise
            self.get_logger().info(
                f"campaign {campaign_id}: {settings.mode} x{settings.iterations}, first experiment {self._next_id}"
                + (f"; {note}" if note else "")
            )
            bag = self._start_bag(campaign_id)
        except IftRosError as exc:
            return self._failed(resp, campaign_id, mode, req, str(exc))
        try:
            try:
                self._foreign = []
                fb = settings.feedback
                promised = fb.bound if settings.mode in GATED_MODES and fb.constrained else None
                rig.claim(campaign_id, promised, fb.epsilon_db)  # /controller belongs to this campaign until it ends
                if rho0 is not None:
                    self._apply_initial(settings, rho0)
                    settings = dataclasses.replace(settings, first_experiment_id=self._next_id)
                self._publish_info(campaign_id, resolved, settings, bag)

                log = CampaignLog()
                checks = _JudgedSets(rig.last_frf, rig.in_force)

                def on_step(step: TuningStep) -> None:
                    self._publish(campaign_id, mode, settings.total_iterations, step, "running", step.note, bag=bag)
                    if settings.mode in GATED_MODES:
                        self._publish_check(campaign_id, step, log, fb.bound, checks)

                result = run_campaign(rig, settings, on_step=on_step, log=log)
            except CampaignCancelledError as exc:  # before the campaign proper (initial_parameters)
                return self._cancelled(resp, campaign_id, mode, req, f"{exc}{self._kept()}", bag=bag)
            except IftRosError as exc:
                return self._failed(resp, campaign_id, mode, req, str(exc) + self._kept(), bag=bag)
            except Exception as exc:  # no request may kill the node
                self.get_logger().error(f"campaign {campaign_id}: internal error: {exc!r}")
                return self._failed(resp, campaign_id, mode, req, f"internal error: {exc!r}", bag=bag)
            finally:
                used = rig.experiment_ids[ids_before:]
                if used:
                    self._next_id = max(self._next_id, max(used) + 1)
            self._fill(resp, result, settings)
            resp.message = (
                f"{result.stopped}: {len(result.steps)} iterations in {time.perf_counter() - t0:.2f} s, "
                f"final {dict(zip(resp.parameter_names, np.round(resp.final_parameters, 6).tolist(), strict=True))}"
            ) + (f"; eq. (30) notch gain read {resp.notch_gain}" if mode == CampaignMode.FEEDBACK else "")
            resp.message += f"; {log.autotune.summary()}" if log.autotune is not None else ""
            resp.message += f"; {note}" if note else ""
            if result.outcome is CampaignOutcome.CANCELLED:
                resp.success = False
                return self._cancelled(resp, campaign_id, mode, req, resp.message + self._kept(), bag=bag)
            self._state = "done"
            total, done = settings.total_iterations, len(result.steps)
            self._publish(campaign_id, mode, total, None, "done", resp.message, iteration=done, bag=bag)
            self.get_logger().info(f"campaign {campaign_id} {resp.message}")
            return resp
        finally:
            self._release(resp)
            self._stop_bag(resp, bag)

    def _release(self, resp: Tune.Response) -> None:
        """Give /controller back, and name the changes others made to it during the campaign."""
        rig = self.rig
        if rig.campaign_id and rig.controller.gone:  # a restarted controller starts without the lock
            rig.campaign_id = ""
        elif rig.campaign_id:
            try:
                rig.release()
            except IftRosError as exc:  # a controller that died meanwhile restarts without the lock
                self.get_logger().warning(f"could not clear /controller's {params.CAMPAIGN_ID}: {exc}")
        rig.caller.drain()  # the last parameter events
        if rig.notes:  # a controller restart the campaign went on over
            resp.message += "; " + "; ".join(rig.notes)
        if self._foreign:
            resp.message += (
                "; /controller was changed during the campaign, not by it: "
                + ", ".join(self._foreign)
                + " (ROS 2 parameter events do not name who set them)"
            )

    def _on_parameter_event(self, m: ParameterEvent) -> None:
        """Note a change of /controller's parameters that is not this campaign's (its sets name campaign.id)."""
        if m.node != self._controller_name or not self.rig.campaign_id:
            return
        changed = [*m.new_parameters, *m.changed_parameters]
        names = {p.name for p in changed}
        if params.CAMPAIGN_ID in names or names & set(params.NAMES):  # the campaign's own, or its lock
            return
        for p in changed:
            self._foreign.append(f"{p.name}={parameter_value_to_python(p.value)!r}")

    def _kept(self) -> str:
        """What the controller runs after a failed campaign (its last accepted set), for the failure message."""
        v = self.rig.version
        return f"; the controller keeps its last accepted set (version {v})" if v else ""

    def _preflight(self, settings: CampaignSettings, req: Tune.Request) -> tuple[list[float] | None, str]:
        """Refuse, before anything runs or is recorded, what the campaign could not do; returns the initial
        parameters (None: the controller's) and a note for the answer ("" or what is not enforced)."""
        self._check_stage()
        current = self.rig.current_controller()
        names = settings.feedback.parameters
        if settings.mode == CampaignMode.FEEDBACK:
            feedback_names(names, len(current.notches))  # raises naming feedback_parameters
        rho0 = None
        if len(req.initial_parameters):
            rho0 = convert.from_array(req.initial_parameters).tolist()
            if settings.mode in (CampaignMode.COMBINED, CampaignMode.AUTOTUNE):
                raise InvalidParameterError(
                    "initial_parameters", rho0, f"not taken in mode {settings.mode}: set /controller's parameters first"
                )
            # raises naming initial_parameters
            with_rho(current, settings.mode, rho0, names, feedforward=settings.feedforward.parameters)
        if settings.mode in (CampaignMode.FEEDFORWARD, CampaignMode.COMBINED):
            check_feedforward_reference(settings.feedforward.parameters, self._view.trajectory)  # ff_snap needs snap
        if settings.mode == CampaignMode.RIPPLE and current.ripple is None:
            raise InvalidParameterError(
                "mode", "ripple", "needs ripple compensation on /controller (ripple_enabled: true)"
            )
        if settings.mode == CampaignMode.AUTOTUNE and not settings.feedback.constrained:
            raise InvalidParameterError(
                "constrained", False, "autotune keeps |S| <= S_b - margin on the measured FRF for every set it applies"
            )
        return rho0, self._check_gate(settings.feedback) if settings.mode in GATED_MODES else ""

    def _check_stage(self) -> None:
        """Refuse a campaign while the stage is not active (a graph still coming up: the launcher activates the
        stage once every node's services are visible), before the controller is claimed or a bag opened."""
        state = self.rig.stage_state()
        if state != STAGE_ACTIVE:
            stage = qualified(self.get_namespace(), "stage")
            raise GraphError(
                f"{stage} is {state}, not active: a campaign starts only on an active stage (the launcher activates "
                f"it once the graph is up; else `ros2 lifecycle set {stage} activate`); nothing was claimed or recorded"
            )

    def _gate_settings(self) -> dict[str, Any]:
        """``/controller``'s safety-gate parameters (an unset one is None)."""
        rig = self.rig
        req = GetParameters.Request(names=list(params.SAFETY_NAMES))
        ans = self._caller.call(self._controller_params, req, rig.apply_timeout_s, peer=rig.controller)
        return {n: parameter_value_to_python(v) for n, v in zip(params.SAFETY_NAMES, ans.values, strict=False)}

    def _check_gate(self, fb: FeedbackSettings) -> str:
        """Refuse feedback settings the controller's safety gate would refuse mid-campaign (a bound looser than its
        own anywhere, plain IFT while it checks the bound); say what the campaign does not enforce."""
        gate = params.gate_from_values(self._gate_settings())
        if gate.enforce and gate.check_bound:
            if not fb.constrained:
                raise InvalidParameterError(
                    "constrained",
                    False,
                    f"plain IFT would be refused by /controller's safety gate ({params.SAFETY_CHECK_BOUND} is on: "
                    f"g <= {gate.epsilon_db:g} dB for S_b = {gate.sb_db:g} dB); to run it on purpose, first "
                    f"`ros2 param set /controller {params.SAFETY_CHECK_BOUND} false` (stability is still checked)",
                )
            campaign_within_gate(fb.bound, fb.epsilon_db, gate, what="sb_db")
            return ""
        if fb.constrained:
            return ""
        checks = "checks stability only" if gate.enforce else "is off"
        return (
            f"unconstrained: plain IFT, the sensitivity bound is not enforced (the controller's safety gate {checks})"
        )

    def _apply_initial(self, settings: CampaignSettings, rho: list[float]) -> None:
        """Apply ``initial_parameters``; in feedback mode only if the FRF measured with the controller in force
        says they are stable and (constrained) within the bound, so an unsafe controller never runs."""
        rig = self.rig
        start = with_rho(
            rig.current_controller(),
            settings.mode,
            rho,
            settings.feedback.parameters,
            feedforward=settings.feedforward.parameters,
        )
        fb = settings.feedback
        if settings.mode == CampaignMode.FEEDBACK:
            frf = rig.identify_frf(experiment_id=self._next_id)
            self._next_id += 1
            verdict = check_controller(start, frf, bound=fb.bound if fb.constrained else None, epsilon_db=fb.epsilon_db)
            if not verdict.safe:
                raise UnsafeControllerError(
                    f"initial_parameters {rho} refused on the FRF measured with the controller in force: "
                    f"{verdict.reason}; nothing applied"
                )
        rig.apply_controller(start)

    # -- recording -------------------------------------------------------------------------------------------
    def _start_bag(self, campaign_id: str) -> str:
        """Open the campaign's bag through /recorder (:class:`~ift_ros.ros.nodes.campaign_bag.CampaignBag`), to hold
        every node's campaign topics (:func:`bag_publishers`); returns its path, or "" when not recording."""
        if not self._options.current.record:
            return ""
        rig = self.rig
        nodes = [qualified(self.get_namespace(), p.name) for p in (rig.stage, rig.controller, rig.orchestrator)]
        expect = bag_publishers([*nodes, self.get_fully_qualified_name()], self._parameter_events)
        return self._bag.start(campaign_id, expect, self._options.current.recorder_timeout_s)

    def _stop_bag(self, resp: Tune.Response, bag: str) -> None:
        """Close the campaign's bag once it holds what the campaign published, less what a node that died during it
        took with it."""
        died = {name for name, (peer, inst) in self._instances.items() if inst and peer.current() != inst}
        expected = expectations_without(self.rig.published, died, self.get_namespace())
        names = [qualified(self.get_namespace(), n) for n in sorted(died)]
        self._bag.stop(resp, bag, expected, names, self._options.current.recorder_timeout_s)

    def _publish_info(self, campaign_id: str, resolved: Resolved, settings: CampaignSettings, bag: str) -> None:
        # settings_yaml: the tuner settings, under "controller" what the parameters do not say (eq. (30)'s reading),
        # under "sources" where each setting came from
        self._info.publish(
            CampaignInfo(
                stamp=now_stamp(self),
                campaign_id=campaign_id,
                mode=settings.mode,
                settings_yaml=to_yaml(
                    {
                        **campaign_to_dict(settings),
                        "controller": structure_to_dict(self.rig.current_controller()),
                        "sources": dict(resolved.sources),
                    }
                ),
                trajectory_yaml=to_yaml(trajectory_to_dict(self._view.trajectory)),
                initial=convert.params_to_msg(self.rig.current_controller()),
                first_experiment_id=int(settings.first_experiment_id),
                bag_path=bag,
            )
        )
        self._tally(self._info)

    def _fill(self, resp: Tune.Response, result: CampaignResult, settings: CampaignSettings) -> None:
        resp.success = True
        names = settings.feedback.parameters
        ff_names = feedforward_names(settings.feedforward.parameters)
        defaults: dict[str, tuple[str, ...]] = {
            CampaignMode.FEEDBACK: tuple(names),
            CampaignMode.FEEDFORWARD: ff_names,
            CampaignMode.COMBINED: ff_names + tuple(names),
            CampaignMode.AUTOTUNE: refined_names(len(result.final.notches)),
        }
        default = defaults.get(result.mode, ())
        resp.parameter_names = list(result.parameter_names or default)
        if result.mode == CampaignMode.AUTOTUNE:  # the final set's own: autotune ends on the best set it measured
            final = rho_named(result.final, tuple(resp.parameter_names))
        elif result.mode == CampaignMode.COMBINED and result.steps:  # its vector follows its parts' order
            final = result.rho_history[-1]
        else:
            final = rho_of(result.final, result.mode, names, feedforward=ff_names)
        resp.final_parameters = convert.to_array(final)
        resp.notch_gain = result.final.notch_gain
        resp.history = [convert.step_to_record(s) for s in result.steps]
        resp.final_cost_e = float(result.final_cost_e)

    def _failed(
        self, resp: Tune.Response, campaign_id: str, mode: str, req: Tune.Request, message: str, *, bag: str = ""
    ) -> Tune.Response:
        self.get_logger().warning(f"campaign {campaign_id} failed: {message}")
        return self._ended("failed", resp, campaign_id, mode, req, message, bag=bag)

    def _cancelled(
        self, resp: Tune.Response, campaign_id: str, mode: str, req: Tune.Request, message: str, *, bag: str = ""
    ) -> Tune.Response:
        self.get_logger().info(f"campaign {campaign_id}: {message}")
        return self._ended("cancelled", resp, campaign_id, mode, req, message, bag=bag)

    def _ended(
        self, state: str, resp: Tune.Response, campaign_id: str, mode: str, req: Tune.Request, message: str, *, bag: str
    ) -> Tune.Response:
        """Answer an unsuccessful campaign and publish its final progress (``state``: failed or cancelled)."""
        resp.success, resp.message = False, message
        self._state = state
        total, done = self._total, len(resp.history)
        self._publish(campaign_id, mode, total, None, state, message, iteration=done, bag=bag)
        return resp

    def _publish_check(
        self, campaign_id: str, step: TuningStep, log: CampaignLog, bound: SensitivityBound, seen: _JudgedSets
    ) -> None:
        """``tuner/sensitivity``: |S| on the campaign's measured FRF of the set ``step`` ended with, when it is new
        to the loop: the candidate the gate refused, or the set applied (its feedback changed)."""
        frf = self.rig.last_frf
        if frf is None or frf is seen.frf_before:
            return
        if len(log.refused) > seen.refused:
            seen.refused = len(log.refused)
            params, applied, verdict = log.refused[-1], False, step.note
        else:
            params_in_force = self.rig.in_force
            if not step.accepted or params_in_force is None:
                return
            if seen.loop is not None and feedback_part(params_in_force) == feedback_part(seen.loop):
                return
            params, applied, verdict = params_in_force, True, ""
            seen.loop = params
        m = convert.sensitivity_check_to_msg(
            campaign_id,
            step.iteration + 1,
            frf.f_hz,
            sensitivity_db(params, frf),
            bound.at(frf.f_hz),
            applied=applied,
            verdict=verdict,
            stamp=now_stamp(self),
        )
        self._sensitivity.publish(m)
        self._tally(self._sensitivity)

    def _publish(
        self,
        campaign_id: str,
        mode: str,
        total: int,
        step: TuningStep | None,
        state: str,
        message: str,
        *,
        iteration: int | None = None,
        bag: str = "",
    ) -> None:
        m = TuningProgress(
            stamp=now_stamp(self),
            campaign_id=campaign_id,
            mode=mode,
            iterations_total=max(int(total), 0),
            state=state,
            message=message,
            bag_path=bag,
        )
        if step is not None:
            m.iteration = step.iteration + 1
            m.record = convert.step_to_record(step)
        elif iteration is not None:
            m.iteration = iteration
        self._progress.publish(m)
        self._tally(self._progress)
        if self._feedback is not None and state == "running":
            self._feedback(m)

    def _tally(self, publisher: Any) -> None:
        """Count one message of this campaign on ``publisher``'s topic (see :meth:`_stop_bag`)."""
        convert.count_published(self.rig.published, publisher.topic_name)


def main(args: Sequence[str] | None = None) -> int:
    """Run the ``/tuner`` node until Ctrl-C or SIGTERM."""
    return run_nodes([TunerNode], args)


if __name__ == "__main__":
    raise SystemExit(main())

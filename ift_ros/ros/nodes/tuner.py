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

The node schedules a campaign and says how it ended; its parts live beside it: the checks before it runs
(:mod:`~ift_ros.ros.nodes.tuner_preflight`), its bag (:mod:`~ift_ros.ros.nodes.campaign_bag`), what it publishes
(:mod:`~ift_ros.ros.nodes.campaign_feed`), the answer (:mod:`~ift_ros.ros.nodes.tuner_answer`), the ``tuning.*``
parameters (:mod:`~ift_ros.ros.nodes.tuning_parameters`), others' changes of the controller
(:mod:`~ift_ros.ros.nodes.controller_changes`) and the graph itself (:mod:`~ift_ros.ros.nodes.graph_rig`).
"""

from __future__ import annotations

import dataclasses
import itertools
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

from ift_ros_msgs.msg import CampaignInfo, SensitivityCheck, TuningProgress
from ift_ros_msgs.srv import StartBag, StopBag, Tune
from rcl_interfaces.msg import ParameterEvent
from rcl_interfaces.srv import GetParameters
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python

from ift_ros.core.records import to_yaml
from ift_ros.core.tune.campaign import CampaignLog, run_campaign
from ift_ros.core.tune.modes import GATED_MODES
from ift_ros.core.tune.tuning import CampaignOutcome, TuningStep
from ift_ros.errors import CampaignCancelledError, IftRosError
from ift_ros.ros import convert, params
from ift_ros.ros.names import qualified
from ift_ros.ros.nodes.campaign_action import CampaignAction
from ift_ros.ros.nodes.campaign_bag import CampaignBag, CampaignRecording
from ift_ros.ros.nodes.campaign_feed import CampaignFeed, JudgedSets
from ift_ros.ros.nodes.controller_changes import ControllerChanges
from ift_ros.ros.nodes.graph_rig import GraphRig
from ift_ros.ros.nodes.health import tuner_health
from ift_ros.ros.nodes.options import TunerOptions
from ift_ros.ros.nodes.tuner_answer import final_parameters, summary, with_promise
from ift_ros.ros.nodes.tuner_preflight import Preflight, campaign_settings
from ift_ros.ros.nodes.tuner_view import TunerView, tuner_view
from ift_ros.ros.nodes.tuning_parameters import TuningParameters
from ift_ros.ros.runtime import (
    LATCHED,
    STREAM,
    Caller,
    Diagnostics,
    Peer,
    announce_alive,
    declare_restart_wait,
    now_stamp,
    run_nodes,
    threaded,
)
from ift_ros.ros.runtime.options import declare_options


class TunerNode(Node):
    """The tuner as a node (see the module docstring)."""

    def __init__(self, node_name: str = "tuner", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self._options = declare_options(self, TunerOptions)
        start_options = self._options.current
        self._view: TunerView = tuner_view(start_options.scenario)
        self._tuning = TuningParameters(self, self._view)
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
        self._feed = CampaignFeed(
            progress=self.create_publisher(TuningProgress, "~/progress", STREAM),
            sensitivity=self.create_publisher(SensitivityCheck, "~/sensitivity", STREAM),
            info=self.create_publisher(CampaignInfo, "~/campaign", LATCHED),
            stamp=lambda: now_stamp(self),
            count=self.rig.count_published,
        )
        # /parameter_events as this node's own events are remapped (/NS/parameter_events in a namespaced graph)
        self._parameter_events = self.resolve_topic_name("/parameter_events")
        self._recorder = Peer(self, "recorder", callback_group=group)
        bag = CampaignBag(
            self._caller,
            self._caller.client(StartBag, "recorder/start"),  # the recorder of this graph's namespace
            self._caller.client(StopBag, "recorder/stop"),
            self._recorder,
            self.get_logger(),
            self.get_fully_qualified_name(),
        )
        self._recording = CampaignRecording(
            bag,
            namespace=self.get_namespace(),
            owner=self.get_fully_qualified_name(),
            parameter_events=self._parameter_events,
        )
        self._preflight = Preflight(self.rig, self._view.trajectory, self.get_namespace(), self._gate_settings)
        self._state = ""  # how the campaign last run ended: done, failed, cancelled
        self._total = 0  # iterations of the campaign running, over every part
        self._foreign = ControllerChanges(qualified(self.get_namespace(), "controller"), lambda: self.rig.campaign_id)
        self._caller.subscription(ParameterEvent, self._parameter_events, self._foreign.on_event, STREAM)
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
            self._feed.feedback, self._state = feedback, "failed"
            resp = self._tune(req, resp)
            return self._state, resp
        finally:
            self._feed.feedback = None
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
        options = self._options.current
        # what this campaign publishes from now on: the recorder waits for all of it before closing its bag
        self.rig.begin(timeout_s=options.timeout_s, apply_timeout_s=options.apply_timeout_s)
        self._recording.watch((self.rig.stage, self.rig.controller, self.rig.orchestrator))
        t0 = time.perf_counter()
        ids_before = len(self.rig.experiment_ids)
        self._total = int(req.iterations)
        try:
            resolved = campaign_settings(
                self._view, req, parameters=self._tuning.values(), first_experiment_id=self._next_id
            )
            settings = resolved.settings
            self._total = settings.total_iterations
            resp.settings_yaml = to_yaml(resolved.report())
            rho0 = convert.from_array(req.initial_parameters).tolist() if len(req.initial_parameters) else None
            note = with_promise(resolved, self._preflight.check(settings, rho0))
            mode = settings.mode
            self.get_logger().info(
                f"campaign {campaign_id}: {settings.mode} x{settings.iterations}, first experiment {self._next_id}"
                + (f"; {note}" if note else "")
            )
            bag = self._open_bag(campaign_id)
        except IftRosError as exc:
            return self._failed(resp, campaign_id, mode, str(exc))
        try:
            try:
                self._foreign.clear()
                fb = settings.feedback
                promised = fb.bound if settings.mode in GATED_MODES and fb.constrained else None
                self.rig.claim(
                    campaign_id, promised, fb.epsilon_db
                )  # /controller belongs to this campaign until it ends
                if rho0 is not None:
                    self._next_id = self._preflight.apply_initial(settings, rho0, self._next_id)
                    settings = dataclasses.replace(settings, first_experiment_id=self._next_id)
                start = self.rig.current_controller()
                self._feed.info(campaign_id, settings, resolved.sources, start, self._view.trajectory, bag)
                log = CampaignLog()
                checks = JudgedSets(self.rig.last_frf, self.rig.in_force)

                def on_step(step: TuningStep) -> None:
                    self._feed.progress(
                        campaign_id, mode, settings.total_iterations, step, "running", step.note, bag=bag
                    )
                    frf = self.rig.last_frf  # a set is shown on the campaign's own FRF
                    judged = checks.new_set(step, log, frf, self.rig.in_force) if settings.mode in GATED_MODES else None
                    if judged is not None and frf is not None:
                        self._feed.sensitivity(campaign_id, step, judged, frf, fb.bound)

                result = run_campaign(self.rig, settings, on_step=on_step, log=log)
            except CampaignCancelledError as exc:  # before the campaign proper (initial_parameters)
                return self._cancelled(resp, campaign_id, mode, f"{exc}{self._kept()}", bag=bag)
            except IftRosError as exc:
                return self._failed(resp, campaign_id, mode, str(exc) + self._kept(), bag=bag)
            except Exception as exc:  # no request may kill the node
                self.get_logger().error(f"campaign {campaign_id}: internal error: {exc!r}")
                return self._failed(resp, campaign_id, mode, f"internal error: {exc!r}", bag=bag)
            finally:
                used = self.rig.experiment_ids[ids_before:]
                if used:
                    self._next_id = max(self._next_id, max(used) + 1)
            names, final = final_parameters(result, settings)
            convert.result_to_response(resp, result, names, final)
            elapsed_s = time.perf_counter() - t0
            resp.message = summary(
                result,
                resp.parameter_names,
                resp.final_parameters,
                mode=mode,
                elapsed_s=elapsed_s,
                notch_gain=resp.notch_gain,
                autotune=log.autotune,
                note=note,
            )
            if result.outcome is CampaignOutcome.CANCELLED:
                resp.success = False
                return self._cancelled(resp, campaign_id, mode, resp.message + self._kept(), bag=bag)
            self._state = "done"
            total, done = settings.total_iterations, len(result.steps)
            self._feed.progress(campaign_id, mode, total, None, "done", resp.message, iteration=done, bag=bag)
            self.get_logger().info(f"campaign {campaign_id} {resp.message}")
            return resp
        finally:
            self._release(resp)
            self._recording.close(resp, bag, self.rig.published, self._options.current.recorder_timeout_s)

    def _open_bag(self, campaign_id: str) -> str:
        """The campaign's bag through /recorder (:class:`~ift_ros.ros.nodes.campaign_bag.CampaignRecording`), or ""
        when not recording."""
        options = self._options.current
        return self._recording.open(campaign_id, options.recorder_timeout_s) if options.record else ""

    def _release(self, resp: Tune.Response) -> None:
        """Give /controller back, and name the changes others made to it during the campaign."""
        try:
            self.rig.release()
        except IftRosError as exc:  # a controller that died meanwhile restarts without the lock
            self.get_logger().warning(f"could not clear /controller's {params.CAMPAIGN_ID}: {exc}")
        self.rig.caller.drain()  # the last parameter events
        if self.rig.notes:  # a controller restart the campaign went on over
            resp.message += "; " + "; ".join(self.rig.notes)
        resp.message += self._foreign.sentence()

    def _kept(self) -> str:
        """What the controller runs after a failed campaign (its last accepted set), for the failure message."""
        v = self.rig.version
        return f"; the controller keeps its last accepted set (version {v})" if v else ""

    def _gate_settings(self) -> dict[str, Any]:
        """``/controller``'s safety-gate parameters (an unset one is None)."""
        req = GetParameters.Request(names=list(params.SAFETY_NAMES))
        ans = self._caller.call(self._controller_params, req, self.rig.apply_timeout_s, peer=self.rig.controller)
        return {n: parameter_value_to_python(v) for n, v in zip(params.SAFETY_NAMES, ans.values, strict=False)}

    def _failed(
        self, resp: Tune.Response, campaign_id: str, mode: str, message: str, *, bag: str = ""
    ) -> Tune.Response:
        self.get_logger().warning(f"campaign {campaign_id} failed: {message}")
        return self._ended("failed", resp, campaign_id, mode, message, bag=bag)

    def _cancelled(
        self, resp: Tune.Response, campaign_id: str, mode: str, message: str, *, bag: str = ""
    ) -> Tune.Response:
        self.get_logger().info(f"campaign {campaign_id}: {message}")
        return self._ended("cancelled", resp, campaign_id, mode, message, bag=bag)

    def _ended(
        self, state: str, resp: Tune.Response, campaign_id: str, mode: str, message: str, *, bag: str
    ) -> Tune.Response:
        """Answer an unsuccessful campaign and publish its final progress (``state``: failed or cancelled)."""
        resp.success, resp.message = False, message
        self._state = state
        self._feed.progress(campaign_id, mode, self._total, None, state, message, iteration=len(resp.history), bag=bag)
        return resp


def main(args: Sequence[str] | None = None) -> int:
    """Run the ``/tuner`` node until Ctrl-C or SIGTERM."""
    return run_nodes([TunerNode], args)


if __name__ == "__main__":
    raise SystemExit(main())

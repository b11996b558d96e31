"""The :class:`~ift_ros.core.emulate.rig.ExperimentRig` protocol over the ROS graph, for the tuner.

Experiments and the FRF come from ``/orchestrator``; controllers are applied through
``/controller/set_parameters_atomically`` (so ``ros2 param get /controller kp`` shows them), and the rig
then waits until ``/controller/realisation`` carries the new version and passes that version with the next
experiment, so the stage never runs an experiment with a stale controller. It has no plant and no scenario:
only the trajectory the tuner commands.

Every method blocks the calling thread (the tune service's worker) with bounded waits; the answers, and the
realisations, are taken by that thread itself (:class:`~ift_ros.ros.runtime.Caller`). A call ends at once,
failing, when the orchestrator or the controller dies meanwhile; one asked for while either is gone (restarting)
waits for it, up to the caller's ``restart_wait_s`` (:class:`~ift_ros.ros.runtime.Peer`).

A campaign's controller that restarts (the launcher restarts a deaf or dead one) comes back with its last accepted
set and version (:mod:`~ift_ros.ros.nodes.controller_state`). The campaign then goes on if that set is the one it
last applied: it claims the controller again, sends a set that the old instance never answered once more, and
says so in :attr:`GraphRig.notes`. A controller that came back with another set stops it, naming both versions:
its experiments belong to the controller it applied.

The claim is :class:`~ift_ros.ros.nodes.controller_claim.ControllerClaim`'s, the realisations heard
:class:`~ift_ros.ros.nodes.realisations.Realisations`'.
"""

from __future__ import annotations

import threading
import time

from ift_ros_msgs.msg import ControllerRealisation as ControllerRealisationMsg
from ift_ros_msgs.srv import IdentifyFrf, RunExperiment, RunIftTriple
from lifecycle_msgs.srv import GetState
from rcl_interfaces.srv import SetParametersAtomically
from rclpy.callback_groups import CallbackGroup
from rclpy.node import Node
from rclpy.parameter import Parameter

from ift_ros.core.emulate.trace import Trace
from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.model.controllers import ControllerParams
from ift_ros.core.model.lti import FloatArray
from ift_ros.core.model.trajectories import JerkProfile
from ift_ros.core.tune.ift import SensitivityBound
from ift_ros.errors import CampaignCancelledError, ExperimentAbortedError, IftRosError
from ift_ros.ros import convert, params
from ift_ros.ros.errors import ControllerRefusedError, GraphError
from ift_ros.ros.nodes.controller_claim import ControllerClaim
from ift_ros.ros.nodes.realisations import Realisations
from ift_ros.ros.runtime import LATCHED, Caller, Peer

SET_ANSWER_POLL_S = 0.25
"""While a parameter set's answer has not come, how often the controller's realisation is looked at, s (the answer
normally comes milliseconds after the realisation)."""

IFT_SIGNALS = ("t_s", "e_m", "y_m")
"""What the feedback update reads of an IFT triple (:func:`~ift_ros.core.tune.ift.feedback_update`): the time for its
window, experiment I's error, experiments II and III's output."""
EXPERIMENT_SIGNALS = ("t_s", "r_m", "y_m", "e_m", "u_aux_m")
"""What a campaign reads of one experiment's trace (:meth:`GraphRig.run_experiment`): the feedforward and ripple
updates' tracking error (``t_s``, ``r_m``, ``y_m``, and ``u_aux_m`` to check the experiment is nominal), and the
costs' ``e_m``. Half the data of a whole trace; the bag still gets whole ones on ``/stage/trace``."""


class GraphRig:
    """Experiments through ``/orchestrator``, controllers through ``/controller``'s parameter service.

    Parameters
    ----------
    node : rclpy.node.Node
        The node on whose behalf it calls (the tuner). Its executor must be spinning in another thread (it delivers
        the peers' heartbeats); the methods block their caller, a worker thread, which takes the answers itself.
    caller : Caller
        Owns the clients and the realisation subscription.
    trajectory : JerkProfile
        The tuning reference (what the experiments command).
    callback_group : CallbackGroup
        For the heartbeat subscriptions: reentrant, so that a running service task of the node (the campaign)
        does not hold them back.
    timeout_s : float
        Bound of one experiment or FRF call, s.
    apply_timeout_s : float
        Bound of a parameter set plus the wait for its realisation, s.
    """

    def __init__(
        self,
        node: Node,
        trajectory: JerkProfile,
        *,
        caller: Caller,
        callback_group: CallbackGroup,
        timeout_s: float = 120.0,
        apply_timeout_s: float = 10.0,
    ) -> None:
        self._node = node
        self._trajectory = trajectory
        self.timeout_s = timeout_s
        self.apply_timeout_s = apply_timeout_s
        g = callback_group
        self.caller = caller
        self._run = caller.client(RunExperiment, "orchestrator/run_experiment")
        self._triple = caller.client(RunIftTriple, "orchestrator/run_ift_triple")
        self._frf = caller.client(IdentifyFrf, "orchestrator/identify_frf")
        self._set = caller.client(SetParametersAtomically, "controller/set_parameters_atomically")
        self._stage_state = caller.client(GetState, "stage/get_state")
        self.orchestrator = Peer(node, "orchestrator", callback_group=g)
        self.controller = Peer(node, "controller", callback_group=g)
        self.stage = Peer(node, "stage", callback_group=g)
        """Asked only for its lifecycle state (:meth:`stage_state`), else watched: a stage that dies takes what it
        had not delivered yet with it."""
        self.last_frf: FrequencyResponse | None = None
        """The FRF this rig identified last (what a campaign that changes the loop gates its sets on)."""
        self._seen = Realisations(caller, node.get_logger())
        caller.subscription(ControllerRealisationMsg, "controller/realisation", self._seen.on_message, LATCHED)
        self.version = 0
        """The controller version the next experiment must run with (0 until the first one is known)."""
        self.experiment_ids: list[int] = []
        """Every experiment id used, in order."""
        self.published: dict[str, int] = {}
        """What the graph published for the campaign's experiments, per topic (traces, telemetry, FRF), as reported,
        and the tuner's own messages (:meth:`count_published`); emptied by :meth:`begin`."""
        self.cancel = threading.Event()
        """Once set, every call raises :class:`~ift_ros.errors.CampaignCancelledError` instead of starting: the
        call in flight (an experiment, an IFT triple, the FRF, a parameter set) ends first, none is cut short."""
        self._claim = ControllerClaim(caller, self._set, self.controller)
        self.notes: list[str] = []
        """What the campaign went through that its answer should say (a controller restart it carried on over)."""

    @property
    def campaign_id(self) -> str:
        """The campaign this rig serves: it owns ``/controller`` meanwhile (``campaign.id``, see :meth:`claim`)."""
        return self._claim.campaign_id

    def claim(self, campaign_id: str, bound: SensitivityBound | None = None, epsilon_db: float = 0.0) -> None:
        """Take ``/controller`` for ``campaign_id`` (its ``campaign.id``) and the bound it promised (the gate then
        judges every set on it, besides its own ``safety.*``): until :meth:`release`, the controller refuses any set
        of its parameters that does not name this campaign, as :meth:`apply_controller`'s do."""
        self._claim.claim(campaign_id, bound, epsilon_db, timeout_s=self.apply_timeout_s)
        self.notes = []

    def release(self) -> None:
        """Give ``/controller`` back (see :meth:`ControllerClaim.release`, which raises what it raises)."""
        self._claim.release(timeout_s=self.apply_timeout_s)

    def begin(self, *, timeout_s: float, apply_timeout_s: float) -> None:
        """Start serving a campaign: the call bounds in force (s, see the class) and nothing published yet."""
        self.timeout_s, self.apply_timeout_s = timeout_s, apply_timeout_s
        self.published = {}

    def count_published(self, topic: str) -> None:
        """Count one message the tuner published on ``topic`` for the campaign, besides what the graph reported
        (:attr:`published`: the recorder waits for all of it before it closes the campaign's bag)."""
        convert.count_published(self.published, topic)

    def _go_on(self, what: str) -> None:
        if self.cancel.is_set():
            raise CampaignCancelledError(f"cancelled before {what}")
        self._follow_controller()

    def _follow_controller(self) -> None:
        """If the campaign's controller restarted, go on only with the set the campaign last applied (see the module
        docstring); nothing when it did not, or no campaign claimed it.

        Raises
        ------
        GraphError
            The restarted controller runs another set (or does not show its set in time).
        """
        if not self._claim.restarted():
            return
        expected = self._seen.latest
        m = self._seen.wait_newer(self.apply_timeout_s)
        if m is None:
            raise GraphError(f"/controller restarted and did not show its set within {self.apply_timeout_s:g} s")
        try:
            p = convert.realised_params_from_msg(m)
        except IftRosError as exc:
            raise GraphError(f"/controller restarted with an unusable realisation {m.version}: {exc}") from None
        if expected is None or int(m.version) != expected[0] or p != expected[1]:
            was = f"version {expected[0]}" if expected is not None else "none"
            raise GraphError(
                f"/controller restarted into version {m.version}, not the {was} this campaign last applied: the "
                "campaign stops (its experiments belong to the controller it applied)"
            )
        self._seen.take(m, p)
        self._claim.renew(timeout_s=self.apply_timeout_s)  # the restarted controller belongs to no campaign
        note = f"/controller restarted into version {m.version}, the set this campaign last applied: it went on"
        self.notes.append(note)
        self._node.get_logger().warning(f"campaign {self.campaign_id}: {note}")

    # -- controller -----------------------------------------------------------------------------------------
    @property
    def trajectory(self) -> JerkProfile:
        return self._trajectory

    def stage_state(self) -> str:
        """The stage's lifecycle state (``stage/get_state``): ``active``, ``inactive``, ``unconfigured`` ...

        Raises
        ------
        GraphError
            If the stage is not discovered or does not answer within ``apply_timeout_s``.
        """
        ans = self.caller.call(self._stage_state, GetState.Request(), self.apply_timeout_s, peer=self.stage)
        return str(ans.current_state.label)

    @property
    def in_force(self) -> ControllerParams | None:
        """The controller of the newest realisation seen (no wait; None before the first)."""
        latest = self._seen.latest
        return None if latest is None else latest[1]

    def current_controller(self) -> ControllerParams:
        """The controller in force, from the latched ``/controller/realisation``."""
        version, p = self._seen.wait(lambda v, p: True, self.apply_timeout_s, "the controller in force")
        self.version = version
        return p

    def apply_controller(self, params_: ControllerParams) -> None:
        """Set every controller parameter in one atomic call and wait until the realisation shows them.

        Raises
        ------
        ControllerRefusedError
            With the controller's reason; nothing changed.
        GraphError
            If the controller does not answer or publish in time.
        """
        self._go_on("applying a controller")
        try:
            self._apply(params_)
        except GraphError:
            # its instance died with the set pending (a deaf one is restarted): the restarted one, if it runs the set
            # this campaign last applied, gets the set once more
            if not self._claim.lost() or not self.controller.wait_back(self.caller.restart_wait_s):
                raise
            self._follow_controller()
            self._apply(params_)

    def _apply(self, params_: ControllerParams) -> None:
        """:meth:`apply_controller`'s one set and wait."""
        self.caller.drain()  # the newest realisation already sent
        latest = self._seen.latest
        before = latest[0] if latest is not None else 0
        msgs = params.to_parameter_msgs(params.changed_values(params_, latest[1] if latest else None))
        if self.campaign_id:  # the campaign's own set: the controller's lock lets it through
            msgs.append(Parameter(params.CAMPAIGN_ID, value=self.campaign_id).to_parameter_msg())
        req = SetParametersAtomically.Request(parameters=msgs)
        self._seen.sending(convert.params_to_msg(params_), params_)
        t0 = time.monotonic()

        def shown(v: int, p: ControllerParams) -> bool:
            return v > before and p == params_

        call = self.caller.send(self._set, req, self.apply_timeout_s, peer=self.controller)
        # The set cannot be sent again (a repeat arriving after a later set would undo it), and DDS here has lost
        # answers for seconds (see ift_ros.ros.runtime.serve): the realisation the controller publishes before it
        # answers shows the set as well, so either ends the wait.
        while not self.caller.wait(call, SET_ANSWER_POLL_S):
            latest = self._seen.latest
            if latest is not None and shown(*latest):
                self.caller.abandon(call)
                self._node.get_logger().warning(
                    f"the controller's answer to set v{latest[0]} did not come; its realisation shows the set"
                )
                self.version = latest[0]
                return
        result = self.caller.result(call).result
        if not result.successful:
            raise ControllerRefusedError(f"the controller refused the parameters: {result.reason}")
        left = max(self.apply_timeout_s - (time.monotonic() - t0), 0.0)
        version, _ = self._seen.wait(shown, left, "the new controller")
        self.version = version

    # -- experiments ----------------------------------------------------------------------------------------
    def _check(self, tr: Trace, what: str) -> Trace:
        if not tr.ok:
            raise ExperimentAbortedError(f"{what} aborted: {tr.message}")
        if tr.controller_version != self.version:
            raise GraphError(f"{what} ran with controller v{tr.controller_version}, expected v{self.version}")
        return tr

    def run_experiment(self, *, experiment_id: int, kind: str, u_aux_m: FloatArray | None = None) -> Trace:
        """One experiment; its trace carries :data:`EXPERIMENT_SIGNALS` only (the rest NaN)."""
        what = f"experiment {experiment_id} ({kind})"
        self._go_on(what)
        req = RunExperiment.Request(
            experiment_id=experiment_id, kind=kind, controller_version=self.version, signals=list(EXPERIMENT_SIGNALS)
        )
        if u_aux_m is not None:
            req.u_aux_m = convert.to_array(u_aux_m)
        self.experiment_ids.append(experiment_id)
        resp = self.caller.call(self._run, req, self.timeout_s, peer=self.orchestrator, resend=True)
        convert.add_published(self.published, resp)
        if not resp.success:
            raise ExperimentAbortedError(resp.message if resp.message.startswith(what) else f"{what}: {resp.message}")
        try:
            trace = convert.partial_trace_from_msg(resp.trace, EXPERIMENT_SIGNALS)
        except GraphError as exc:
            raise ExperimentAbortedError(f"{what}: {exc}") from None
        return self._check(trace, what)

    def run_ift_triple(self, *, first_experiment_id: int) -> tuple[Trace, Trace, Trace]:
        """The three IFT experiments; their traces carry :data:`IFT_SIGNALS` only (the rest NaN): all the feedback
        update reads, a third of the data of whole traces (the bag still gets whole ones on ``/stage/trace``)."""
        self._go_on(f"IFT experiments {first_experiment_id}..{first_experiment_id + 2}")
        req = RunIftTriple.Request(
            first_experiment_id=first_experiment_id, controller_version=self.version, signals=list(IFT_SIGNALS)
        )
        self.experiment_ids.extend(range(first_experiment_id, first_experiment_id + 3))
        resp = self.caller.call(self._triple, req, 3 * self.timeout_s, peer=self.orchestrator, resend=True)
        convert.add_published(self.published, resp)
        if not resp.success:
            raise ExperimentAbortedError(
                f"IFT experiments {first_experiment_id}..{first_experiment_id + 2}: {resp.message}"
            )
        try:
            i, ii, iii = (
                convert.partial_trace_from_msg(m, IFT_SIGNALS) for m in (resp.trace_i, resp.trace_ii, resp.trace_iii)
            )
        except GraphError as exc:
            raise ExperimentAbortedError(f"IFT experiments {first_experiment_id}..: {exc}") from None
        return self._check(i, "experiment I"), self._check(ii, "experiment II"), self._check(iii, "experiment III")

    def identify_frf(self, *, experiment_id: int) -> FrequencyResponse:
        self._go_on(f"FRF experiment {experiment_id}")
        req = IdentifyFrf.Request(experiment_id=experiment_id, controller_version=self.version)
        self.experiment_ids.append(experiment_id)
        resp = self.caller.call(self._frf, req, self.timeout_s, peer=self.orchestrator, resend=True)
        convert.add_published(self.published, resp)
        if not resp.success:
            raise ExperimentAbortedError(f"FRF experiment {experiment_id}: {resp.message}")
        self.last_frf = convert.frf_from_msg(resp.frf)
        return self.last_frf

# mypy: disallow-untyped-calls=False
"""The ``/tuner`` node: the ``/tuner/tune`` service runs the core's campaign against the graph.

``/tuner/tune`` (``ift_ros_msgs/srv/Tune``) runs :func:`ift_ros.core.campaign.run_campaign` with a
:class:`~ift_ros.ros.ros_executor.RosExecutor` (experiments from ``/orchestrator``, parameters applied to
``/controller``), publishes ``/tuner/progress`` after every iteration and once at the end (``done`` or
``failed``), and answers when the campaign ends. One campaign at a time: a request while one runs is answered
``success: false`` at once. The campaign runs in a worker thread; the node's executor keeps serving its other callbacks
(parameters, the clients' answers, the busy answer) meanwhile.

The tuner knows the scenario only through :func:`~ift_ros.ros.tuner_view.tuner_view`: trajectory, controller
structure, tuning settings. Experiment ids continue across campaigns (the first starts at the scenario's
``first_experiment_id``), so every experiment of the node's life has its own disturbance realisation.
"""

from __future__ import annotations

import dataclasses
import itertools
import threading
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from ift_ros_msgs.msg import CampaignInfo, TuningProgress
from ift_ros_msgs.srv import StartBag, StopBag, Tune
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node

from ift_ros.core.campaign import CampaignSettings, rho_of, run_campaign
from ift_ros.core.controllers import FEEDBACK_RHO_NAMES, FEEDFORWARD_RHO_NAMES, ControllerParams
from ift_ros.core.ift import SensitivityBound
from ift_ros.core.records import campaign_to_dict, to_yaml, trajectory_to_dict
from ift_ros.core.safety import check_controller
from ift_ros.core.tuning import MODES, CampaignResult, TuningStep
from ift_ros.errors import IftRosError, InvalidParameterError, UnsafeControllerError
from ift_ros.ros import convert
from ift_ros.ros.common import LATCHED, STREAM, call, now_stamp, run_nodes, threaded
from ift_ros.ros.errors import GraphError
from ift_ros.ros.ros_executor import RosExecutor
from ift_ros.ros.tuner_view import TunerView, tuner_view


def campaign_settings(base: CampaignSettings, req: Tune.Request, *, first_experiment_id: int) -> CampaignSettings:
    """The scenario's tuning settings with the request's overrides; validated by the core.

    Raises
    ------
    InvalidParameterError
        Naming the request field (``mode``, ``iterations``, ``sb_db``, ``epsilon_db``, ``alpha_m2``, ``gamma0``).
    """
    if req.mode not in MODES:
        raise InvalidParameterError("mode", req.mode, f"must be one of {MODES}")
    fb = dataclasses.replace(
        base.feedback,
        bound=SensitivityBound(float(req.sb_db)),
        epsilon_db=float(req.epsilon_db),
        alpha_m2=float(req.alpha_m2),
        gamma0=float(req.gamma0),
        constrained=bool(req.constrained),
    )
    return dataclasses.replace(
        base, mode=str(req.mode), iterations=int(req.iterations), feedback=fb, first_experiment_id=first_experiment_id
    )


def with_rho(params: ControllerParams, mode: str, rho: Sequence[float]) -> ControllerParams:
    """``params`` with the tuned vector of ``mode`` replaced by ``rho`` (``initial_parameters``).

    Raises
    ------
    InvalidParameterError
        If ``rho`` has the wrong length or makes an invalid controller.
    """
    try:
        if mode == "feedback":
            return params.with_feedback(rho)
        if mode == "feedforward":
            return params.with_feedforward(rho)
        return params.with_ripple_theta(rho)
    except InvalidParameterError as exc:
        raise InvalidParameterError("initial_parameters", list(rho), str(exc)) from None


class TunerNode(Node):
    """The tuner as a node (see the module docstring)."""

    def __init__(self, node_name: str = "tuner", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        d = ParameterDescriptor
        scenario = self.declare_parameter(
            "scenario",
            "wafer_stage",
            d(
                description="scenario file or shipped name (trajectory, controller structure, tuning settings)",
                read_only=True,
            ),
        ).value
        self.declare_parameter(
            "timeout_s",
            120.0,
            d(
                description="bound of one experiment or FRF call, s",
                floating_point_range=[FloatingPointRange(from_value=0.1, to_value=86400.0, step=0.0)],
            ),
        )
        self.declare_parameter(
            "apply_timeout_s",
            10.0,
            d(
                description="bound of one parameter set on /controller plus the wait for its realisation, s",
                floating_point_range=[FloatingPointRange(from_value=0.1, to_value=3600.0, step=0.0)],
            ),
        )
        self.declare_parameter(
            "first_experiment_id",
            -1,
            d(
                description="id of the first campaign's first experiment; -1 = the scenario's",
                read_only=True,
                integer_range=[IntegerRange(from_value=-1, to_value=2**62, step=1)],
            ),
        )
        self.declare_parameter(
            "record",
            True,
            d(description="record every campaign into a bag through /recorder (when it runs)"),
        )
        self.declare_parameter(
            "recorder_timeout_s",
            10.0,
            d(
                description="bound of a /recorder/start or /recorder/stop call, s",
                floating_point_range=[FloatingPointRange(from_value=0.1, to_value=600.0, step=0.0)],
            ),
        )
        self._view: TunerView = tuner_view(scenario)
        first = int(self.get_parameter("first_experiment_id").value)
        self._next_id = first if first >= 0 else self._view.campaign.first_experiment_id
        self._busy = threading.Lock()
        self._campaign: str = ""
        self._count = itertools.count(1)
        group = ReentrantCallbackGroup()  # the campaign's answers must not wait for the tune task awaiting it
        self.executor_adapter = RosExecutor(
            self,
            self._view.trajectory,
            callback_group=group,
            timeout_s=float(self.get_parameter("timeout_s").value),
            apply_timeout_s=float(self.get_parameter("apply_timeout_s").value),
        )
        self._progress = self.create_publisher(TuningProgress, "~/progress", STREAM)
        self._info = self.create_publisher(CampaignInfo, "~/campaign", LATCHED)
        self._bag_start = self.create_client(StartBag, "/recorder/start", callback_group=group)
        self._bag_stop = self.create_client(StopBag, "/recorder/stop", callback_group=group)
        self.create_service(Tune, "~/tune", threaded(self, self._on_tune), callback_group=group)
        self.get_logger().info(
            f"scenario {self._view.name}: trajectory {self._view.trajectory.name} "
            f"({self._view.trajectory.duration_s:g} s), next experiment id {self._next_id}"
        )

    @property
    def next_experiment_id(self) -> int:
        return self._next_id

    # -- the service ----------------------------------------------------------------------------------------
    def _on_tune(self, req: Tune.Request, resp: Tune.Response) -> Tune.Response:
        if not self._busy.acquire(blocking=False):
            resp.success = False
            resp.message = f"busy: campaign {self._campaign} is running; one campaign at a time, try again when it ends"
            return resp
        try:
            return self._tune(req, resp)
        finally:
            self._busy.release()

    def _tune(self, req: Tune.Request, resp: Tune.Response) -> Tune.Response:
        campaign_id = f"{self._view.name}-{next(self._count):03d}-{time.strftime('%Y%m%dT%H%M%S')}"
        self._campaign = resp.campaign_id = campaign_id
        mode = str(req.mode)
        ex = self.executor_adapter
        ex.timeout_s = float(self.get_parameter("timeout_s").value)
        ex.apply_timeout_s = float(self.get_parameter("apply_timeout_s").value)
        t0 = time.perf_counter()
        ids_before = len(ex.experiment_ids)
        try:
            settings = campaign_settings(self._view.campaign, req, first_experiment_id=self._next_id)
            self.get_logger().info(
                f"campaign {campaign_id}: {settings.mode} x{settings.iterations}, first experiment {self._next_id}"
            )
            bag = self._start_bag(campaign_id)
        except IftRosError as exc:
            return self._failed(resp, campaign_id, mode, req, str(exc))
        try:
            try:
                if len(req.initial_parameters):
                    self._apply_initial(settings, convert.from_array(req.initial_parameters).tolist())
                    settings = dataclasses.replace(settings, first_experiment_id=self._next_id)
                self._publish_info(campaign_id, settings, bag)

                def on_step(step: TuningStep) -> None:
                    self._publish(campaign_id, mode, settings.iterations, step, "running", step.note, bag=bag)

                result = run_campaign(ex, settings, on_step=on_step)
            except IftRosError as exc:
                return self._failed(resp, campaign_id, mode, req, str(exc), bag=bag)
            except Exception as exc:  # no request may kill the node
                self.get_logger().error(f"campaign {campaign_id}: internal error: {exc!r}")
                return self._failed(resp, campaign_id, mode, req, f"internal error: {exc!r}", bag=bag)
            finally:
                used = ex.experiment_ids[ids_before:]
                if used:
                    self._next_id = max(self._next_id, max(used) + 1)
            self._fill(resp, result)
            resp.message = (
                f"{result.stopped}: {len(result.steps)} iterations in {time.perf_counter() - t0:.2f} s, "
                f"final {dict(zip(resp.parameter_names, np.round(resp.final_parameters, 6).tolist(), strict=True))}"
            )
            self._publish(
                campaign_id, mode, settings.iterations, None, "done", resp.message, iteration=len(result.steps), bag=bag
            )
            self.get_logger().info(f"campaign {campaign_id} {resp.message}")
            return resp
        finally:
            self._stop_bag(resp, bag)

    def _apply_initial(self, settings: CampaignSettings, rho: list[float]) -> None:
        """Apply ``initial_parameters``; in feedback mode only if the FRF measured with the controller in force
        says they are stable and (constrained) within the bound, so an unsafe controller never runs."""
        ex = self.executor_adapter
        start = with_rho(ex.current_controller(), settings.mode, rho)
        fb = settings.feedback
        if settings.mode == "feedback":
            frf = ex.identify_frf(experiment_id=self._next_id)
            self._next_id += 1
            verdict = check_controller(start, frf, bound=fb.bound if fb.constrained else None, epsilon_db=fb.epsilon_db)
            if not verdict.safe:
                raise UnsafeControllerError(
                    f"initial_parameters {rho} refused on the FRF measured with the controller in force: "
                    f"{verdict.reason}; nothing applied"
                )
        ex.apply_controller(start)

    # -- recording -------------------------------------------------------------------------------------------
    def _start_bag(self, campaign_id: str) -> str:
        """Open the campaign's bag through /recorder; returns its path, or "" when not recording."""
        if not bool(self.get_parameter("record").value):
            return ""
        if not self._bag_start.service_is_ready():
            self.get_logger().warning("no /recorder: this campaign is not recorded")
            return ""
        timeout = float(self.get_parameter("recorder_timeout_s").value)
        try:
            ans = call(self._bag_start, StartBag.Request(name=campaign_id), timeout)
        except GraphError as exc:
            self.get_logger().warning(f"recorder did not start a bag: {exc}; this campaign is not recorded")
            return ""
        if not ans.success:
            raise GraphError(f"the recorder refused to start a bag: {ans.message}")
        self.get_logger().info(f"campaign {campaign_id}: recording into {ans.bag_path}")
        return str(ans.bag_path)

    def _stop_bag(self, resp: Tune.Response, bag: str) -> None:
        if not bag:
            return
        try:
            ans = call(self._bag_stop, StopBag.Request(), float(self.get_parameter("recorder_timeout_s").value))
        except GraphError as exc:
            resp.message += f"; bag {bag} not closed: {exc}"
            return
        resp.bag_path = str(ans.bag_path)
        resp.bag_messages = int(ans.total_messages)
        counts = ", ".join(f"{t}: {c}" for t, c in zip(ans.topics, ans.message_counts, strict=True))
        resp.message += f"; bag {ans.bag_path} ({ans.total_messages} messages: {counts})"
        self.get_logger().info(f"bag {ans.bag_path}: {ans.message}")

    def _publish_info(self, campaign_id: str, settings: CampaignSettings, bag: str) -> None:
        self._info.publish(
            CampaignInfo(
                stamp=now_stamp(self),
                campaign_id=campaign_id,
                mode=settings.mode,
                settings_yaml=to_yaml(campaign_to_dict(settings)),
                trajectory_yaml=to_yaml(trajectory_to_dict(self._view.trajectory)),
                initial=convert.params_to_msg(self.executor_adapter.current_controller()),
                first_experiment_id=int(settings.first_experiment_id),
                bag_path=bag,
            )
        )

    def _fill(self, resp: Tune.Response, result: CampaignResult) -> None:
        resp.success = True
        default = {"feedback": FEEDBACK_RHO_NAMES, "feedforward": FEEDFORWARD_RHO_NAMES}.get(result.mode, ())
        resp.parameter_names = list(result.parameter_names or default)
        resp.final_parameters = convert.to_array(rho_of(result.final, result.mode))
        resp.history = [convert.step_to_record(s) for s in result.steps]
        resp.final_cost_e = float(result.final_cost_e)

    def _failed(
        self, resp: Tune.Response, campaign_id: str, mode: str, req: Tune.Request, message: str, *, bag: str = ""
    ) -> Tune.Response:
        resp.success, resp.message = False, message
        self.get_logger().warning(f"campaign {campaign_id} failed: {message}")
        self._publish(campaign_id, mode, int(req.iterations), None, "failed", message, bag=bag)
        return resp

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


def main(args: Sequence[str] | None = None) -> int:
    """Run the ``/tuner`` node until Ctrl-C or SIGTERM."""
    return run_nodes([TunerNode], args)


if __name__ == "__main__":
    raise SystemExit(main())

"""The ``/orchestrator`` node: the one node that sequences experiments on the stage.

Services (each forwards to ``/stage/run_experiment`` or ``/stage/run_experiments``; one sequence at a time):

* ``/orchestrator/run_experiment`` (``RunExperiment``): one experiment (nominal, feedforward, ripple, final...).
* ``/orchestrator/run_ift_triple`` (``RunIftTriple``): paper 1's experiments I, II (``u_aux = e_I``) and III, the
  experiments of :func:`ift_ros.core.emulate.rig.ift_triple`, in one batch to ``/stage/run_experiments``: the stage
  runs the three back to back and takes II's auxiliary input from I's error itself.
* ``/orchestrator/identify_frf`` (``IdentifyFrf``): the standstill excitation experiment
  (:func:`ift_ros.core.identify.frf.excitation`), the plant FRF estimated from its trace
  (:func:`ift_ros.core.identify.frf.estimate_plant_frf`), returned and published latched on ``/orchestrator/frf`` (the
  controller's safety gate judges manual changes on it).

Requests are checked before anything runs (durations, amplitudes, experiment ids; the answer names the field and
its range). A stage that dies during an experiment is noticed within about a second
(:class:`~ift_ros.ros.runtime.Peer`), one that hangs after ``timeout_s``; either way the request fails and the
orchestrator keeps serving. A stage that is gone when an experiment is asked for (the launcher restarting it) is
waited for, up to ``peer_restart_wait_s``. The stage's answers are taken by the waiting worker itself
(:class:`~ift_ros.ros.runtime.Caller`); a late one is asked for again with the same ``call_id``, and a request
repeated by the tuner is answered once (:class:`~ift_ros.ros.runtime.CallMemo`).

Every request to the stage carries the scenario's reference by its parameters (``trajectory``; a
``RunExperiment`` request that names one keeps it). Before the experiments of every request the
orchestrator reads the contract version the stage states (``contract_version``, :mod:`ift_ros.ros.contract`)
and refuses every experiment on a stage it cannot drive, naming both versions: a stage of another major version,
and a stage that states none or ``1.0`` (a 1.0 stage cannot read a 1.1 request:
:data:`~ift_ros.ros.contract.OLDEST_DRIVEN`).
"""

from __future__ import annotations

import threading
from collections.abc import Generator, Sequence
from typing import Any

from ift_ros_msgs.msg import Frf
from ift_ros_msgs.srv import IdentifyFrf, RunExperiment, RunExperiments, RunIftTriple
from rcl_interfaces.srv import GetParameters
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node

from ift_ros.core.emulate.rig import plan_frf
from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.errors import ExperimentAbortedError, IftRosError, InvalidParameterError
from ift_ros.ros import convert
from ift_ros.ros.nodes.health import orchestrator_health
from ift_ros.ros.nodes.options import FrfRequestLimits, OrchestratorOptions
from ift_ros.ros.nodes.stage_client import StageClient
from ift_ros.ros.nodes.tuner_view import orchestrator_view
from ift_ros.ros.runtime import (
    LATCHED,
    Caller,
    CallMemo,
    Diagnostics,
    Peer,
    PendingCall,
    ServoThread,
    announce_alive,
    declare_restart_wait,
    now_stamp,
    run_nodes,
    stepped,
    threaded,
)
from ift_ros.ros.runtime.options import declare_options

MAX_EXPERIMENT_ID = 2**64 - 1
FRF_SIGNALS = ("y_m", "u_fb_n", "u_ff_n")
"""What the FRF estimate needs from the stage besides the excitation
(:class:`~ift_ros.core.emulate.rig.FrfPlan`)."""


class OrchestratorNode(Node):
    """Sequences experiments on ``/stage`` (see the module docstring)."""

    def __init__(self, node_name: str = "orchestrator", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self._options = declare_options(self, OrchestratorOptions)
        self._view = orchestrator_view(self._options.current.scenario)
        frf = self._view.frf
        self._frf_limits = declare_options(
            self,
            FrfRequestLimits,
            defaults={"max_frf_duration_s": max(60.0, frf.duration_s), "max_frf_amplitude_m": 10.0 * frf.amplitude_m},
        )
        self._sequence = threading.Lock()
        group = ReentrantCallbackGroup()  # the heartbeats must not wait for a service task
        self._caller = Caller(self)
        declare_restart_wait(self, self._caller)
        self._stage = self._caller.client(RunExperiment, "stage/run_experiment")
        self._stage_batch = self._caller.client(RunExperiments, "stage/run_experiments")
        self._stage_params = self._caller.client(GetParameters, "stage/get_parameters")
        reference = convert.reference_to_msg(self._view.reference)
        # the stage's beats are heard in a thread of their own: the executor thread waits for the stage's short
        # experiments itself (stepped)
        self._peers = ServoThread(self, suffix="peers")
        self._stage_peer = Peer(self._peers.node, "stage")
        self._stage_fqn = self._peers.node.resolve_service_name("stage")  # the stage node's name, namespace and all
        self._peers.start()
        self._stage_client = StageClient(
            self._caller,
            run=self._stage,
            batch=self._stage_batch,
            params=self._stage_params,
            peer=self._stage_peer,
            reference=reference,
            timeout_s=lambda: self.timeout_s,
            logger=self.get_logger(),
        )
        self._frf_pub = self.create_publisher(Frf, "~/frf", LATCHED)
        self.create_service(
            RunExperiment,
            "~/run_experiment",
            stepped(
                self,
                self._caller,
                self._on_run_experiment,
                lock=self._sequence,
                inline=self.may_wait_inline,
                memo=CallMemo(self),
            ),
            callback_group=group,
        )
        self.create_service(
            RunIftTriple,
            "~/run_ift_triple",
            stepped(
                self,
                self._caller,
                self._on_run_ift_triple,
                lock=self._sequence,
                inline=self.may_wait_inline,
                check=self._check_ift_triple,
                memo=CallMemo(self),
            ),
            callback_group=group,
        )
        self.create_service(
            IdentifyFrf,
            "~/identify_frf",
            threaded(self, self._on_identify_frf, memo=CallMemo(self)),
            callback_group=group,
        )
        self._alive = announce_alive(self)
        self.diagnostics = Diagnostics(self, lambda: orchestrator_health(self))
        self.get_logger().info(f"scenario {self._view.name}: FRF {self._view.frf}")

    def may_wait_inline(self) -> bool:
        """Whether a stepped handler may wait for the stage's answers in the executor thread: the stage beats and
        has settled, and this node's executor does not spin it too (one process, one executor: the stage could not
        answer while this thread waits, and every call would wait out the inline bound first)."""
        executor = self.executor
        if executor is not None and any(n.get_fully_qualified_name() == self._stage_fqn for n in executor.get_nodes()):
            return False
        return self._stage_peer.ready()

    @property
    def timeout_s(self) -> float:
        return self._options.current.timeout_s

    # -- the stage ------------------------------------------------------------------------------------------
    def identify_frf(
        self,
        *,
        experiment_id: int,
        duration_s: float = 0.0,
        amplitude_m: float = 0.0,
        controller_version: int = 0,
        published: dict[str, int] | None = None,
    ) -> FrequencyResponse:
        """The FRF experiment of :meth:`ift_ros.core.emulate.rig.InProcessRig.identify_frf`, on the stage.

        What the stage published for it is added to ``published`` (topic -> messages) when given.

        Raises
        ------
        InvalidParameterError
            For a duration or amplitude out of range (nothing runs).
        ExperimentAbortedError
            When the stage refuses or aborts the experiment.
        """
        plan = plan_frf(
            self._view.frf,
            experiment_id=experiment_id,
            ts_s=self._view.ts_s,
            duration_s=duration_s,
            amplitude_m=amplitude_m,
            max_duration_s=self._frf_limits.current.max_frf_duration_s,
            max_amplitude_m=self._frf_limits.current.max_frf_amplitude_m,
        )
        self._stage_client.drive()
        # The stage makes the excitation from these numbers (a 20 s one is 1.6 MB: sending it took ~20 ms more
        # here), and only what the estimate uses comes back (4.8 of 16 MB): the stage still publishes the whole
        # trace on /stage/trace for a recorder.
        call = self._stage_client.send(
            experiment_id=experiment_id,
            kind="frf",
            duration_s=plan.duration_s,
            reference=False,
            controller_version=controller_version,
            signals=FRF_SIGNALS,
            excitation_rms_m=plan.rms_m,
            excitation_f_max_hz=plan.f_max_hz,
        )
        d = plan.excitation()  # the same signal, for the estimate, made while the stage runs the experiment
        resp = self._stage_client.answer(call)
        if published is not None:
            convert.add_published(published, resp)
        try:
            got = convert.signals_from_msg(resp.trace, FRF_SIGNALS)
        except IftRosError as exc:
            raise ExperimentAbortedError(f"FRF experiment {experiment_id}: {exc}") from None
        return plan.estimate(d, got["u_fb_n"] + got["u_ff_n"], got["y_m"], ts_s=float(resp.trace.ts_s))

    def destroy_node(self) -> None:
        self._peers.destroy()
        super().destroy_node()

    # -- services -------------------------------------------------------------------------------------------
    def _on_run_experiment(
        self, req: RunExperiment.Request, resp: RunExperiment.Response
    ) -> Generator[PendingCall, None, RunExperiment.Response]:
        try:
            yield from self._stage_client.contract()
            call = self._stage_client.send(
                experiment_id=int(req.experiment_id),
                kind=str(req.kind),
                u_aux_m=convert.from_array(req.u_aux_m) if len(req.u_aux_m) else None,
                duration_s=float(req.duration_s),
                reference=bool(req.reference),
                controller_version=int(req.controller_version),
                signals=tuple(req.signals),
                trajectory=req.trajectory,
            )
            yield call
            return self._stage_client.answer(call)
        except IftRosError as exc:
            resp.success, resp.message = False, str(exc)
            return resp

    def _check_ift_triple(self, req: RunIftTriple.Request, resp: RunIftTriple.Response) -> RunIftTriple.Response | None:
        """A refusal of a bad triple request (before anything runs), or None."""
        try:
            if int(req.first_experiment_id) > MAX_EXPERIMENT_ID - 2:
                raise InvalidParameterError(
                    "first_experiment_id",
                    int(req.first_experiment_id),
                    f"must be <= {MAX_EXPERIMENT_ID - 2} (ids +1, +2)",
                )
            convert.check_signals(list(req.signals))
        except IftRosError as exc:
            resp.success, resp.message = False, str(exc)
            return resp
        return None

    def _on_run_ift_triple(
        self, req: RunIftTriple.Request, resp: RunIftTriple.Response
    ) -> Generator[PendingCall, None, RunIftTriple.Response]:
        signals = tuple(req.signals)
        try:
            answer = yield from self._stage_client.ift_triple(
                int(req.first_experiment_id), controller_version=int(req.controller_version), signals=signals
            )
        except IftRosError as exc:
            resp.success, resp.message = False, str(exc)
            self.get_logger().warning(f"IFT triple {req.first_experiment_id}: {exc}")
            return resp
        # the stage's trace messages as they came (stamped by the stage, with the signals asked for): converting
        # them to traces and back would cost two copies each
        resp.trace_i, resp.trace_ii, resp.trace_iii = answer.traces
        resp.success, resp.message = True, f"experiments {[int(t.experiment_id) for t in answer.traces]}"
        resp.published_topics, resp.published_counts = answer.published_topics, answer.published_counts
        return resp

    def _on_identify_frf(self, req: IdentifyFrf.Request, resp: IdentifyFrf.Response) -> IdentifyFrf.Response:
        published: dict[str, int] = {}
        with self._sequence:
            try:
                frf = self.identify_frf(
                    experiment_id=int(req.experiment_id),
                    duration_s=float(req.duration_s),
                    amplitude_m=float(req.amplitude_m),
                    controller_version=int(req.controller_version),
                    published=published,
                )
            except IftRosError as exc:
                resp.success, resp.message = False, str(exc)
                self.get_logger().warning(f"FRF {req.experiment_id}: {exc}")
                return resp
        resp.frf = convert.frf_to_msg(frf, stamp=now_stamp(self))
        self._frf_pub.publish(resp.frf)
        convert.count_published(published, self._frf_pub.topic_name)
        convert.set_published(resp, published)
        resp.success, resp.message = True, f"{frf.f_hz.size} points, {frf.f_hz[0]:g}..{frf.f_hz[-1]:g} Hz"
        self.get_logger().info(f"FRF {req.experiment_id}: {resp.message}")
        return resp


def main(args: Sequence[str] | None = None) -> int:
    """Run the ``/orchestrator`` node until Ctrl-C or SIGTERM."""
    return run_nodes([OrchestratorNode], args)


if __name__ == "__main__":
    raise SystemExit(main())

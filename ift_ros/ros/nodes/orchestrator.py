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

from ift_ros_msgs.msg import ExperimentRequest, Frf, Trajectory
from ift_ros_msgs.srv import IdentifyFrf, RunExperiment, RunExperiments, RunIftTriple
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import GetParameters
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node

from ift_ros.core.emulate.rig import plan_frf
from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.model.lti import FloatArray
from ift_ros.errors import ExperimentAbortedError, IftRosError, InvalidParameterError
from ift_ros.ros import convert
from ift_ros.ros.contract import UNSTATED_VERSION, VERSION_PARAMETER, refusal
from ift_ros.ros.nodes.health import orchestrator_health
from ift_ros.ros.nodes.options import FrfRequestLimits, OrchestratorOptions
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


CONTRACT_ASKS = 5
CONTRACT_ASK_S = 2.0
"""How many times the stage's contract version is asked for, and how long each ask waits, s."""
ASKING_AGAIN = "asking again"
"""What the log says when a contract ask got no answer and is made again (a stage deaf or restarting between
experiments: the read is idempotent, so the campaign goes on with the stage that answers)."""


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
        self._reference = convert.reference_to_msg(self._view.reference)
        # the stage's beats are heard in a thread of their own: the executor thread waits for the stage's short
        # experiments itself (stepped)
        self._peers = ServoThread(self, suffix="peers")
        self._stage_peer = Peer(self._peers.node, "stage")
        self._stage_fqn = self._peers.node.resolve_service_name("stage")  # the stage node's name, namespace and all
        self._peers.start()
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
    def _send_stage(
        self,
        *,
        experiment_id: int,
        kind: str,
        u_aux_m: FloatArray | None = None,
        duration_s: float = 0.0,
        reference: bool = True,
        controller_version: int = 0,
        signals: tuple[str, ...] = (),
        excitation_rms_m: float = 0.0,
        excitation_f_max_hz: float = 0.0,
        trajectory: Trajectory | None = None,
    ) -> PendingCall:
        """Send one experiment's request to the stage (``signals``: the trace signals to answer with, ``()``
        every one; ``excitation_*``: the identification excitation the stage makes itself, instead of
        ``u_aux_m``; ``trajectory``: the reference, None the scenario's); its answer is :meth:`_stage_answer`'s.

        Raises
        ------
        ExperimentAbortedError
            When the stage is gone and not back in time, or its service is not discovered.
        """
        req = RunExperiment.Request(
            experiment_id=experiment_id,
            kind=kind,
            duration_s=duration_s,
            reference=reference,
            controller_version=controller_version,
            signals=list(signals),
            excitation_rms_m=excitation_rms_m,
            excitation_f_max_hz=excitation_f_max_hz,
            trajectory=self._reference if trajectory is None or not trajectory.type else trajectory,
        )
        if u_aux_m is not None:
            req.u_aux_m = convert.to_array(u_aux_m)
        return self._call_stage(self._stage, req, self.timeout_s, f"experiment {experiment_id} ({kind})")

    def stage_contract(self) -> Generator[PendingCall, None, str]:
        """The contract version the stage states (``stage/get_parameters``), read afresh for every request: a
        restarted stage may speak another version, and its first beat may reach this node after the request; a
        generator as :meth:`ift_triple` (it yields the call whose answer it needs).

        Raises
        ------
        ExperimentAbortedError
            When this orchestrator cannot drive the stage (the message names both versions), or the stage's
            parameters do not answer.
        """
        what = f"the stage's {VERSION_PARAMETER}"
        for attempt in range(CONTRACT_ASKS):  # a first answer may be lost on its way (an idempotent ask)
            call = self._call_stage(
                self._stage_params,
                GetParameters.Request(names=[VERSION_PARAMETER]),
                CONTRACT_ASK_S,
                what,
                resend=False,
            )
            yield call
            try:
                values = self._caller.result(call).values
                break
            except IftRosError as exc:
                if attempt == CONTRACT_ASKS - 1:
                    raise ExperimentAbortedError(f"{what}: {exc} ({CONTRACT_ASKS} asks)") from None
                self.get_logger().warning(f"{what}: {exc}; {ASKING_AGAIN} ({attempt + 2} of {CONTRACT_ASKS})")
        stated = values[0].string_value if values and values[0].type == ParameterType.PARAMETER_STRING else ""
        version = stated or UNSTATED_VERSION
        why = refusal(version, stated=bool(stated))
        if why:
            raise ExperimentAbortedError(f"stage contract: {why}")
        return version

    def _drive(self) -> None:
        """:meth:`stage_contract`, waited for in this thread."""
        for call in self.stage_contract():
            self._caller.wait(call, float("inf"))

    def _call_stage(
        self, client: Any, request: Any, timeout_s: float, what: str, *, resend: bool = True
    ) -> PendingCall:
        """Send ``request`` to the stage through ``client`` (re-sent while late, waiting for a restarting stage).

        Raises
        ------
        ExperimentAbortedError
            Naming ``what``, when the stage is gone and not back in time, or its service is not discovered.
        """
        try:
            return self._caller.send(
                client,
                request,
                timeout_s,
                discovery_timeout_s=min(self.timeout_s, 10.0),
                peer=self._stage_peer,
                resend=resend,
            )
        except IftRosError as exc:
            raise ExperimentAbortedError(f"{what}: {exc}") from None

    def _stage_answer(self, call: PendingCall) -> RunExperiment.Response:
        """The stage's successful answer to ``call`` (:meth:`_send_stage`).

        Raises
        ------
        ExperimentAbortedError
            When the stage refuses or aborts the experiment (its message says why) or does not answer.
        """
        what = f"experiment {call.request.experiment_id} ({call.request.kind})"
        try:
            resp = self._caller.result(call)
        except IftRosError as exc:
            raise ExperimentAbortedError(f"{what}: {exc}") from None
        if not resp.success:
            raise ExperimentAbortedError(f"{what} failed on the stage: {resp.message}")
        return resp

    def ift_triple(
        self, first_experiment_id: int, *, controller_version: int, signals: tuple[str, ...] = ()
    ) -> Generator[PendingCall, None, RunExperiments.Response]:
        """Paper 1's experiments I, II (``u_aux = e_I``) and III on the stage, ids ``first_experiment_id`` + 0, 1,
        2 as :func:`ift_ros.core.emulate.rig.ift_triple` runs them, in one batch (``/stage/run_experiments``): II's
        ``u_aux_from`` takes I's error on the stage, and no answer travels between them. Returns the stage's
        answer (its three traces in that order, each with ``signals``; ``()``: every signal). A generator that
        yields the call whose answer it needs (:func:`~ift_ros.ros.runtime.stepped`).

        Raises
        ------
        ExperimentAbortedError
            When the stage refuses or aborts one of them (its message names which), or does not answer.
        """
        batch = [
            ExperimentRequest(
                experiment_id=first_experiment_id + k,
                kind=kind,
                controller_version=controller_version,
                signals=list(signals),
                u_aux_from=0 if kind == "ift_II" else -1,
                trajectory=self._reference,
            )
            for k, kind in enumerate(("ift_I", "ift_II", "ift_III"))
        ]
        what = f"IFT experiments {first_experiment_id}..{first_experiment_id + 2}"
        yield from self.stage_contract()
        call = self._call_stage(self._stage_batch, RunExperiments.Request(experiments=batch), 3 * self.timeout_s, what)
        try:
            yield call
            resp = self._caller.result(call)
        except IftRosError as exc:
            raise ExperimentAbortedError(f"{what}: {exc}") from None
        finally:
            self._caller.abandon(call)  # nothing once answered; else a later answer is dropped
        if not resp.success:
            raise ExperimentAbortedError(f"on the stage, {resp.message}")
        if len(resp.traces) != 3:
            raise ExperimentAbortedError(f"{what}: the stage answered {len(resp.traces)} traces, not 3")
        return resp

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
        self._drive()
        # The stage makes the excitation from these numbers (a 20 s one is 1.6 MB: sending it took ~20 ms more
        # here), and only what the estimate uses comes back (4.8 of 16 MB): the stage still publishes the whole
        # trace on /stage/trace for a recorder.
        call = self._send_stage(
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
        resp = self._stage_answer(call)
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
            yield from self.stage_contract()
            call = self._send_stage(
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
            return self._stage_answer(call)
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
            answer = yield from self.ift_triple(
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

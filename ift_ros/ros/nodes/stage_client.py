"""The orchestrator's calls to ``/stage``: one experiment (``stage/run_experiment``), paper 1's triple in one batch
(``stage/run_experiments``) and the contract version the stage states (``stage/get_parameters``), each sent through
the orchestrator's :class:`~ift_ros.ros.runtime.Caller` and judged on its answer.

It has no node of its own: the caller, the three clients, the stage's liveness, the scenario's reference and the
logger are given (:class:`~ift_ros.ros.nodes.orchestrator.OrchestratorNode` makes them). Every failure is an
:class:`~ift_ros.errors.ExperimentAbortedError` that names what was asked.
"""

from __future__ import annotations

from collections.abc import Callable, Generator
from typing import Any

from ift_ros_msgs.msg import ExperimentRequest, Trajectory
from ift_ros_msgs.srv import RunExperiment, RunExperiments
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import GetParameters

from ift_ros.core.model.lti import FloatArray
from ift_ros.errors import ExperimentAbortedError, IftRosError
from ift_ros.ros import convert
from ift_ros.ros.contract import UNSTATED_VERSION, VERSION_PARAMETER, refusal
from ift_ros.ros.runtime import Caller, Peer, PendingCall

CONTRACT_ASKS = 5
CONTRACT_ASK_S = 2.0
"""How many times the stage's contract version is asked for, and how long each ask waits, s."""
ASKING_AGAIN = "asking again"
"""What the log says when a contract ask got no answer and is made again (a stage deaf or restarting between
experiments: the read is idempotent, so the campaign goes on with the stage that answers)."""
TRIPLE_KINDS = ("ift_I", "ift_II", "ift_III")
"""Paper 1's experiments I, II and III, in the order the batch runs them."""


class StageClient:
    """The stage as the orchestrator calls it.

    Parameters
    ----------
    caller : Caller
        Makes the calls and takes their answers in the waiting thread.
    run, batch, params : client
        The stage's ``run_experiment``, ``run_experiments`` and ``get_parameters``.
    peer : Peer
        The stage's liveness (a call to a dead stage fails within about a second).
    reference : Trajectory
        The scenario's reference, sent with every request that names none.
    timeout_s : callable
        The bound of one experiment, s, read at every call (a parameter of the orchestrator).
    logger : logger
        Where a contract ask made again is told.
    """

    def __init__(
        self,
        caller: Caller,
        *,
        run: Any,
        batch: Any,
        params: Any,
        peer: Peer,
        reference: Trajectory,
        timeout_s: Callable[[], float],
        logger: Any,
    ) -> None:
        self._caller, self._run, self._batch, self._params = caller, run, batch, params
        self._peer, self._reference, self._timeout_s, self._logger = peer, reference, timeout_s, logger

    def send(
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
        ``u_aux_m``; ``trajectory``: the reference, None the scenario's); its answer is :meth:`answer`'s.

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
        return self.call(self._run, req, self._timeout_s(), f"experiment {experiment_id} ({kind})")

    def contract(self) -> Generator[PendingCall, None, str]:
        """The contract version the stage states (``stage/get_parameters``), read afresh for every request: a
        restarted stage may speak another version, and its first beat may reach the orchestrator after the
        request; a generator as :meth:`ift_triple` (it yields the call whose answer it needs).

        Raises
        ------
        ExperimentAbortedError
            When the orchestrator cannot drive the stage (the message names both versions), or the stage's
            parameters do not answer.
        """
        what = f"the stage's {VERSION_PARAMETER}"
        for attempt in range(CONTRACT_ASKS):  # a first answer may be lost on its way (an idempotent ask)
            call = self.call(
                self._params,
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
                self._logger.warning(f"{what}: {exc}; {ASKING_AGAIN} ({attempt + 2} of {CONTRACT_ASKS})")
        stated = values[0].string_value if values and values[0].type == ParameterType.PARAMETER_STRING else ""
        version = stated or UNSTATED_VERSION
        why = refusal(version, stated=bool(stated))
        if why:
            raise ExperimentAbortedError(f"stage contract: {why}")
        return version

    def drive(self) -> None:
        """:meth:`contract`, waited for in this thread."""
        for call in self.contract():
            self._caller.wait(call, float("inf"))

    def call(self, client: Any, request: Any, timeout_s: float, what: str, *, resend: bool = True) -> PendingCall:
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
                discovery_timeout_s=min(self._timeout_s(), 10.0),
                peer=self._peer,
                resend=resend,
            )
        except IftRosError as exc:
            raise ExperimentAbortedError(f"{what}: {exc}") from None

    def answer(self, call: PendingCall) -> RunExperiment.Response:
        """The stage's successful answer to ``call`` (:meth:`send`).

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
        yields the call whose answer it needs (:func:`~ift_ros.ros.runtime.stepped`), the contract's first.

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
            for k, kind in enumerate(TRIPLE_KINDS)
        ]
        what = f"IFT experiments {first_experiment_id}..{first_experiment_id + 2}"
        yield from self.contract()
        call = self.call(self._batch, RunExperiments.Request(experiments=batch), 3 * self._timeout_s(), what)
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

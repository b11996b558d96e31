"""The stage's answers to its experiment requests, without ROS: a ``RunExperiment`` request's experiment or a
``RunExperiments`` batch's, run on a :class:`~ift_ros.ros.nodes.stage_runner.StageRunner`, and what each answer
carries.

:class:`ExperimentRunner` reads a request (:mod:`~ift_ros.ros.nodes.stage_request`), runs it, has the trace
published and made into the answer's message (the node's ``answer``), and says how it went: its length, or why it
aborted (and that the stage is now in its safe state), the real-time factor it achieved, the messages published
for it. A batch runs in order, an item's ``u_aux_from`` taking an earlier one's error, and stops at the first
refused or aborted; a bad field anywhere refuses it before any item runs. No rclpy here: a test hands it a
runner and its own ``answer``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from ift_ros.core.emulate.trace import Trace
from ift_ros.errors import IftRosError
from ift_ros.ros.nodes import stage_request
from ift_ros.ros.nodes.stage_request import MAX_BATCH
from ift_ros.ros.nodes.stage_runner import Log, StageRunner

Answer = Callable[[Trace, tuple[str, ...]], tuple[Any, int]]
"""``answer(trace, signals) -> (message, n)``: the trace as the answer carries it (``signals``), and how many
messages publishing the whole trace took (0 or 1)."""


@dataclass(frozen=True)
class Ran:
    """One experiment the stage ran, as its answer needs it."""

    trace: Trace
    msg: Any
    """The trace with the signals asked for (what ``answer`` made)."""
    wall_s: float
    real_time_factor: float
    published: dict[str, int]
    """Messages per topic published for it."""
    outcome: str
    """The answer's message: its length, or why it aborted."""


@dataclass(frozen=True)
class Batch:
    """A ``/stage/run_experiments`` batch as the stage ran it."""

    ran: list[Ran] | None
    """The experiments that ran, in order (None: the batch was refused before any ran)."""
    published: dict[str, int]
    success: bool
    message: str


class ExperimentRunner:
    """A request's experiments on ``stage`` (see the module docstring).

    Parameters
    ----------
    stage : StageRunner
        Runs each experiment.
    answer : callable
        Publishes a trace for its listeners and makes the answer's message (:data:`Answer`).
    topics : tuple of str
        The telemetry topic and the trace topic, as an answer's tally names them.
    log : Log
    """

    def __init__(self, stage: StageRunner, *, answer: Answer, topics: tuple[str, str], log: Log) -> None:
        self._stage, self._answer, self._topics, self._log = stage, answer, topics, log
        self.last_real_time_factor = float("nan")
        self.last_experiment = ""  # for the diagnostics: "id (kind): outcome"

    def experiment(self, req: stage_request.Request, *, u_aux_m: Any = None) -> Ran:
        """Run the experiment ``req`` asks for (``u_aux_m``: its auxiliary input, given here instead of in
        ``req``), publish its whole trace for a listener, and log it; returns what its answer needs.

        Raises
        ------
        IftRosError
            When it is refused (bad request, safe state, no controller realisation in time).
        """
        a = stage_request.asked(req, ts_s=self._stage.testbed.stage.ts_s, u_aux_m=u_aux_m)
        trace, wall, n_telemetry = self._stage.run(
            experiment_id=a.experiment_id,
            kind=a.kind,
            u_aux_m=a.u_aux_m,
            duration_s=a.duration_s,
            reference=a.reference,
            controller_version=a.controller_version,
            trajectory=a.trajectory,
        )
        msg, n_trace = self._answer(trace, a.signals)
        published = {self._topics[0]: n_telemetry, self._topics[1]: n_trace}
        rtf = len(trace) * trace.ts_s / wall if wall > 0 else math.inf
        self.last_real_time_factor = rtf
        if trace.ok:
            outcome = f"{len(trace)} samples"
        elif self._stage.fault:
            outcome = f"aborted: {trace.message}; the stage is in its safe state until /stage/reset"
        else:
            outcome = f"aborted: {trace.message}"
        self.last_experiment = f"{trace.experiment_id} ({trace.kind}): {outcome}"
        self._log.info(
            f"experiment {trace.experiment_id} ({trace.kind}, {self._stage.options().loop_mode}): {len(trace)} "
            f"samples in "
            f"{wall:.3f} s, real-time factor {rtf:.3g}, controller v{trace.controller_version}"
            + ("" if trace.ok else f", ABORTED: {trace.message}")
        )
        return Ran(trace, msg, wall, rtf, published, outcome)

    def batch(self, items: Sequence[stage_request.Request]) -> Batch:
        """A batch's experiments in order, until one is refused or aborts; ``u_aux_from`` takes an earlier one's
        error. A bad field anywhere refuses the whole batch before any runs."""
        if not 1 <= len(items) <= MAX_BATCH:
            return Batch(None, {}, False, f"experiments: {len(items)} given, must be 1..{MAX_BATCH}")
        for k, item in enumerate(items):
            try:
                stage_request.check_item(
                    item,
                    k,
                    max_duration_s=self._stage.options().max_duration_s,
                    ts_s=self._stage.testbed.stage.ts_s,
                    samples=lambda d, t: self._stage.testbed.time_grid(d, t).size,
                )
            except IftRosError as exc:
                message = f"experiment {item.experiment_id} ({item.kind}) refused (batch item {k}): {exc}"
                self._log.warning(message + "; nothing ran")
                return Batch(None, {}, False, message)
        ran: list[Ran] = []
        published: dict[str, int] = {}
        success, message = True, f"{len(items)} experiments"
        for k, item in enumerate(items):
            what = f"experiment {item.experiment_id} ({item.kind})"
            try:
                u_aux = stage_request.batch_u_aux(item, k, [r.trace.e_m for r in ran])
                ran.append(self.experiment(item, u_aux_m=u_aux))
            except IftRosError as exc:
                success, message = False, f"{what} refused: {exc}"
                self._log.warning(message)
                break
            for topic, n in ran[-1].published.items():
                published[topic] = published.get(topic, 0) + n
            if not ran[-1].trace.ok:
                success, message = False, f"{what} {ran[-1].outcome}"
                break
        return Batch(ran, published, success, message)

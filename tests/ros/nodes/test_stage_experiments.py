"""A request's and a batch's experiments without ROS: an ExperimentRunner on a StageRunner, requests built here as
messages, an ``answer`` that records what it was given; the answers' tallies, outcomes and messages written out by
hand, experiment II's input checked against experiment I's error."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from ift_ros_msgs.msg import ExperimentRequest
from ift_ros_msgs.srv import RunExperiment

from ift_ros.core.emulate.trace import TRACE_SIGNALS, Trace
from ift_ros.core.model.controllers import realise
from ift_ros.errors import ExperimentAbortedError
from ift_ros.ros.nodes.health import stage_health
from ift_ros.ros.nodes.stage_experiments import ExperimentRunner
from tests.ros.nodes.test_stage_runner import Rig

pytestmark = pytest.mark.ros

TELEMETRY, TRACE = "/ns/stage/telemetry", "/ns/stage/trace"


class Answers:
    """Makes each answer's "message" (the trace and its signals) and says one trace message went out."""

    def __init__(self, listening: bool = True) -> None:
        self.given: list[tuple[Trace, tuple[str, ...]]] = []
        self.listening = listening

    def __call__(self, trace: Trace, signals: tuple[str, ...]) -> tuple[Any, int]:
        self.given.append((trace, signals))
        return ("msg", trace.experiment_id, signals), int(self.listening)


def _runner(**options: Any) -> tuple[Rig, ExperimentRunner, Answers]:
    rig = Rig(telemetry_batch=50, **options)
    rig.up()
    answers = Answers()
    return rig, ExperimentRunner(rig.runner, answer=answers, topics=(TELEMETRY, TRACE), log=rig.log), answers


def test_an_experiment_answers_with_its_length_its_tally_and_its_real_time_factor() -> None:
    rig, x, answers = _runner()
    req = RunExperiment.Request(experiment_id=7, kind="ift_I", duration_s=0.01, controller_version=1)
    req.signals = ["t_s", "e_m"]
    ran = x.experiment(req)
    assert ran.outcome == "101 samples" and ran.trace.ok and len(ran.trace) == 101
    assert ran.published == {TELEMETRY: 3, TRACE: 1}  # 101 samples in batches of 50: 3; the trace once
    assert list(ran.published) == [TELEMETRY, TRACE]
    assert ran.msg == ("msg", 7, ("t_s", "e_m")) and answers.given[0][0] is ran.trace
    assert ran.real_time_factor == 101 * 1e-4 / ran.wall_s == x.last_real_time_factor
    assert x.last_experiment == "7 (ift_I): 101 samples"
    line = rig.log.lines[-1]
    assert line[0] == "info" and line[1].startswith("experiment 7 (ift_I, embedded): 101 samples in ")
    assert line[1].endswith(", controller v1")


def test_an_aborted_experiment_says_so_and_that_the_stage_is_in_its_safe_state() -> None:
    rig, x, _ = _runner()
    rig.limits = {"following_error_limit_m": 1e-9}
    ran = x.experiment(RunExperiment.Request(experiment_id=3, kind="ift_I", duration_s=0.01))
    assert not ran.trace.ok
    assert ran.outcome == f"aborted: {ran.trace.message}; the stage is in its safe state until /stage/reset"
    assert x.last_experiment == f"3 (ift_I): {ran.outcome}"
    assert rig.log.lines[-1][1].endswith(f", ABORTED: {ran.trace.message}")


def test_a_batch_takes_an_earlier_items_error_and_sums_its_tally() -> None:
    _, x, answers = _runner()
    items = [
        ExperimentRequest(experiment_id=40, kind="ift_I", duration_s=0.01, controller_version=1),
        ExperimentRequest(experiment_id=41, kind="ift_II", duration_s=0.01, u_aux_from=0),
        ExperimentRequest(experiment_id=42, kind="ift_III", duration_s=0.01),
    ]
    batch = x.batch(items)
    assert batch.success and batch.message == "3 experiments" and batch.ran is not None
    first, second, third = (r.trace for r in batch.ran)
    assert [t.experiment_id for t in (first, second, third)] == [40, 41, 42]
    assert second.u_aux_m.tolist() == first.e_m.tolist()  # experiment II's input is I's error
    assert not np.any(third.u_aux_m) and not np.any(first.u_aux_m)
    assert batch.published == {TELEMETRY: 9, TRACE: 3}
    assert [signals for _, signals in answers.given] == [TRACE_SIGNALS] * 3  # none asked: all of them


def test_a_batch_with_a_bad_item_is_refused_before_any_runs() -> None:
    rig, x, _ = _runner()
    good = {"kind": "ift_I", "duration_s": 0.01}
    items = [ExperimentRequest(experiment_id=20, **good), ExperimentRequest(experiment_id=21, **good, u_aux_from=1)]
    batch = x.batch(items)
    assert batch.ran is None and not batch.success and batch.published == {}
    assert batch.message.startswith("experiment 21 (ift_I) refused (batch item 1): ") and "u_aux_from" in batch.message
    assert rig.log.lines[-1] == ("warning", batch.message + "; nothing ran")
    assert rig.runner.testbed.experiments_run == 0
    assert x.batch([]).message == "experiments: 0 given, must be 1..16"
    assert x.batch([ExperimentRequest(experiment_id=k, **good) for k in range(17)]).ran is None


def test_a_batch_stops_at_the_first_aborted_or_refused_item() -> None:
    rig, x, _ = _runner()
    rig.limits = {"following_error_limit_m": 1e-9}
    good = {"kind": "ift_I", "duration_s": 0.01}
    items = [ExperimentRequest(experiment_id=k, **good) for k in (1, 2)]
    batch = x.batch(items)
    assert batch.ran is not None and len(batch.ran) == 1 and not batch.success
    assert batch.message == f"experiment 1 (ift_I) {batch.ran[0].outcome}"
    assert batch.published == {TELEMETRY: batch.ran[0].published[TELEMETRY], TRACE: 1}
    # in the safe state now: the next batch's first item is refused, and it says why
    batch = x.batch(items)
    assert batch.ran == [] and not batch.success and batch.published == {}
    assert batch.message.startswith("experiment 1 (ift_I) refused: the stage is in its safe state")
    assert rig.log.lines[-1] == ("warning", batch.message)


def test_a_refused_experiment_raises_and_leaves_the_last_one_named() -> None:
    rig, x, _ = _runner()
    rig.runner.stopping("inactive")
    with pytest.raises(ExperimentAbortedError, match="the stage is inactive"):
        x.experiment(RunExperiment.Request(experiment_id=1, kind="a", duration_s=0.01))
    assert x.last_experiment == "" and math.isnan(x.last_real_time_factor)
    rig.runner.activate()
    rig.runner.load(realise(rig.runner.testbed.controller), 2)
    assert x.experiment(RunExperiment.Request(experiment_id=1, kind="a", duration_s=0.01)).trace.controller_version == 2


def test_the_stages_health_names_its_safe_state_and_its_last_experiment() -> None:
    rig, x, _ = _runner()
    ok = stage_health(rig.runner, x, "embedded")
    assert (ok.level, ok.message, ok.values["interlock_trips"], ok.values["real_time_factor"]) == (
        "OK",
        "active",
        0,
        "nan",
    )
    rig.limits = {"following_error_limit_m": 1e-9}
    ran = x.experiment(RunExperiment.Request(experiment_id=3, kind="ift_I", duration_s=0.01))
    h = stage_health(rig.runner, x, "lockstep")
    assert (h.level, h.message) == ("ERROR", f"safe state: experiment 3 (ift_I) aborted: {ran.trace.message}")
    assert h.values["last_experiment"] == f"3 (ift_I): {ran.outcome}" and h.values["interlock_trips"] == 1
    assert (h.values["state"], h.values["controller_version"], h.values["loop_mode"]) == ("active", 1, "lockstep")
    rig.runner.reset()
    rig.runner.stopping("inactive")
    assert stage_health(rig.runner, x, "embedded").level == "WARN"

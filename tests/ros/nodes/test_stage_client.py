"""The orchestrator's calls to /stage on stand-ins: the requests it builds (fields written out by hand), the bounds
it gives them, the contract it refuses or asks again for, and the answers it refuses."""

from __future__ import annotations

from collections.abc import Generator
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from ift_ros_msgs.msg import Trace, Trajectory
from ift_ros_msgs.srv import RunExperiment, RunExperiments
from rcl_interfaces.msg import ParameterType, ParameterValue

from ift_ros.errors import ExperimentAbortedError
from ift_ros.ros.errors import GraphError
from ift_ros.ros.nodes.stage_client import StageClient

pytestmark = pytest.mark.ros

RUN, BATCH, PARAMS = "run", "batch", "params"
"""Stand-ins for the three clients: what a call went through."""


class _Caller:
    """Records every send; answers each call with the next of ``answers`` (an exception is raised)."""

    def __init__(self, answers: list[Any]) -> None:
        self.answers = answers
        self.sent: list[dict[str, Any]] = []
        self.abandoned: list[Any] = []

    def send(self, client: Any, request: Any, timeout_s: float, **kwargs: Any) -> Any:
        self.sent.append({"client": client, "request": request, "timeout_s": timeout_s, **kwargs})
        return SimpleNamespace(request=request)

    def result(self, _call: Any) -> Any:
        answer = self.answers.pop(0)
        if isinstance(answer, Exception):
            raise answer
        return answer

    def wait(self, _call: Any, _timeout_s: float) -> bool:
        return True

    def abandon(self, call: Any) -> None:
        self.abandoned.append(call)


class _Logger:
    def __init__(self) -> None:
        self.warnings: list[str] = []

    def warning(self, text: str) -> None:
        self.warnings.append(text)


SCENARIO = Trajectory(type="scan_and_return")


def _client(caller: _Caller, logger: _Logger | None = None, timeout_s: float = 12.0) -> StageClient:
    return StageClient(
        caller,  # type: ignore[arg-type]
        run=RUN,
        batch=BATCH,
        params=PARAMS,
        peer="stage-peer",  # type: ignore[arg-type]
        reference=SCENARIO,
        timeout_s=lambda: timeout_s,
        logger=logger or _Logger(),
    )


def _stated(version: str) -> Any:
    return SimpleNamespace(values=[ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=version)])


def _run(gen: Generator[Any, None, Any]) -> Any:
    """A generator of calls run to its return value (what ``stepped`` does, without waiting)."""
    try:
        while True:
            next(gen)
    except StopIteration as stop:
        return stop.value


def test_one_experiment_is_sent_with_the_scenario_reference_and_the_bounds_of_the_timeout() -> None:
    caller = _Caller([])
    stage = _client(caller, timeout_s=12.0)
    unnamed = Trajectory()  # what a request that names no reference carries
    stage.send(
        experiment_id=4,
        kind="nominal",
        u_aux_m=np.array([0.5, -0.25]),
        duration_s=0.2,
        signals=("y_m",),
        trajectory=unnamed,
    )
    sent = caller.sent[0]
    req = sent["request"]
    assert (sent["client"], sent["timeout_s"], sent["discovery_timeout_s"]) == (RUN, 12.0, 10.0)
    assert (sent["peer"], sent["resend"]) == ("stage-peer", True)
    assert (req.experiment_id, req.kind, req.duration_s, list(req.signals)) == (4, "nominal", 0.2, ["y_m"])
    assert list(req.u_aux_m) == [0.5, -0.25] and req.reference
    assert req.trajectory.type == "scan_and_return"  # none named: the scenario's
    own = Trajectory(type="step")
    _client(caller, timeout_s=3.0).send(experiment_id=5, kind="final", trajectory=own)
    assert caller.sent[1]["request"].trajectory.type == "step"  # a named one is kept
    assert (caller.sent[1]["timeout_s"], caller.sent[1]["discovery_timeout_s"]) == (3.0, 3.0)
    assert len(caller.sent[1]["request"].u_aux_m) == 0


def test_the_contract_is_asked_again_after_a_lost_answer_and_a_stage_of_1_0_is_refused() -> None:
    logger = _Logger()
    caller = _Caller([GraphError("no answer within 2 s"), _stated("1.1")])
    assert _run(_client(caller, logger).contract()) == "1.1"
    assert [s["client"] for s in caller.sent] == [PARAMS, PARAMS]
    assert [(s["timeout_s"], s["resend"]) for s in caller.sent] == [(2.0, False), (2.0, False)]
    assert list(caller.sent[0]["request"].names) == ["contract_version"]
    assert logger.warnings == ["the stage's contract_version: no answer within 2 s; asking again (2 of 5)"]
    unstated = _Caller([SimpleNamespace(values=[ParameterValue(type=ParameterType.PARAMETER_NOT_SET)])])
    with pytest.raises(ExperimentAbortedError, match=r"^stage contract: .*'1\.0'"):
        _run(_client(unstated).contract())


def test_five_lost_contract_answers_abort_the_request() -> None:
    caller = _Caller([GraphError("gone")] * 5)
    logger = _Logger()
    with pytest.raises(ExperimentAbortedError, match=r"^the stage's contract_version: gone \(5 asks\)$"):
        _run(_client(caller, logger).contract())
    assert len(caller.sent) == 5 and len(logger.warnings) == 4
    assert logger.warnings[-1].endswith("asking again (5 of 5)")


def test_the_triple_is_one_batch_of_three_with_ii_fed_from_i_and_three_traces_are_required() -> None:
    traces = [Trace(experiment_id=k) for k in (7, 8, 9)]
    caller = _Caller([_stated("1.1"), RunExperiments.Response(success=True, traces=traces)])
    resp = _run(_client(caller, timeout_s=5.0).ift_triple(7, controller_version=3, signals=("e_m",)))
    assert [int(t.experiment_id) for t in resp.traces] == [7, 8, 9]
    batch = caller.sent[1]
    assert (batch["client"], batch["timeout_s"], batch["resend"]) == (BATCH, 15.0, True)
    got = [
        (e.experiment_id, e.kind, e.controller_version, list(e.signals), e.u_aux_from, e.trajectory.type)
        for e in batch["request"].experiments
    ]
    assert got == [
        (7, "ift_I", 3, ["e_m"], -1, "scan_and_return"),
        (8, "ift_II", 3, ["e_m"], 0, "scan_and_return"),
        (9, "ift_III", 3, ["e_m"], -1, "scan_and_return"),
    ]
    assert len(caller.abandoned) == 1
    short = _Caller([_stated("1.1"), RunExperiments.Response(success=True, traces=traces[:2])])
    with pytest.raises(ExperimentAbortedError, match=r"^IFT experiments 7\.\.9: the stage answered 2 traces, not 3$"):
        _run(_client(short).ift_triple(7, controller_version=3))
    refused = _Caller([_stated("1.1"), RunExperiments.Response(success=False, message="experiment 8 (ift_II): no")])
    with pytest.raises(ExperimentAbortedError, match=r"^on the stage, experiment 8 \(ift_II\): no$"):
        _run(_client(refused).ift_triple(7, controller_version=3))
    assert len(refused.abandoned) == 1  # let go of even when it failed


def test_an_answer_that_failed_on_the_stage_names_the_experiment() -> None:
    ok = RunExperiment.Response(success=True)
    caller = _Caller([ok, RunExperiment.Response(success=False, message="interlock")])
    stage = _client(caller)
    assert stage.answer(stage.send(experiment_id=2, kind="nominal")) is ok
    with pytest.raises(ExperimentAbortedError, match=r"^experiment 3 \(ripple\) failed on the stage: interlock$"):
        stage.answer(stage.send(experiment_id=3, kind="ripple"))

"""An experiment request read and checked without a stage: messages built here, expected values written by hand
(or the excitation's own RMS and band, measured with scipy)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal as sig
from ift_ros_msgs.msg import ExperimentRequest
from ift_ros_msgs.srv import RunExperiment

from ift_ros.errors import InvalidParameterError
from ift_ros.ros.nodes import stage_request

pytestmark = pytest.mark.ros

TS = 1e-4


def _n(duration_s: float | None, _trajectory: object) -> int:
    return 100 if duration_s is None else round(duration_s / TS)


def test_a_request_is_read_into_what_the_stage_runs() -> None:
    req = RunExperiment.Request(experiment_id=7, kind="ift_1", duration_s=0.0, reference=True, controller_version=3)
    req.u_aux_m = [1e-9, 2e-9]
    req.signals = ["t_s", "e_m"]
    a = stage_request.asked(req, ts_s=TS)
    assert (a.experiment_id, a.kind, a.duration_s, a.reference, a.controller_version) == (7, "ift_1", None, True, 3)
    assert a.trajectory is None and a.signals == ("t_s", "e_m")
    assert a.u_aux_m is not None and a.u_aux_m.tolist() == [1e-9, 2e-9]
    given = np.array([5e-9])
    assert stage_request.asked(req, ts_s=TS, u_aux_m=given).u_aux_m is given


def test_the_stage_makes_the_excitation_asked_for_and_refuses_it_beside_a_given_input() -> None:
    req = RunExperiment.Request(experiment_id=21, kind="frf", duration_s=2.0, excitation_rms_m=1e-6)
    req.excitation_f_max_hz = 1000.0
    u = stage_request.asked(req, ts_s=TS).u_aux_m
    assert u is not None and u.size == 20001  # t = 0, ts, ..., 2 s
    assert np.sqrt(np.mean(u**2)) == pytest.approx(1e-6, rel=0.05)
    f, p = sig.welch(u, fs=1.0 / TS, nperseg=2048)
    assert np.sum(p[f > 1500.0]) < 1e-3 * np.sum(p)  # band-limited to f_max
    req.u_aux_m = [0.0] * 20000
    with pytest.raises(InvalidParameterError, match="u_aux_m"):
        stage_request.asked(req, ts_s=TS)


@pytest.mark.parametrize(
    ("kind", "duration_s", "field"), [("", 1.0, "kind"), ("x" * 65, 1.0, "kind"), ("a", -1.0, "duration_s")]
)
def test_a_bad_kind_or_duration_is_refused_by_name(kind: str, duration_s: float, field: str) -> None:
    with pytest.raises(InvalidParameterError, match=field):
        stage_request.check_kind_and_duration(kind, duration_s, 60.0)
    with pytest.raises(InvalidParameterError, match="duration_s"):
        stage_request.check_kind_and_duration("a", 61.0, 60.0)
    stage_request.check_kind_and_duration("a", 60.0, 60.0)


def test_a_batch_item_takes_an_earlier_items_error_and_nothing_else() -> None:
    item = ExperimentRequest(kind="ift_3", u_aux_from=0)
    e0 = np.array([1.0, 2.0])
    assert stage_request.batch_u_aux(item, 1, [e0]) is e0
    assert stage_request.batch_u_aux(ExperimentRequest(kind="a"), 1, [e0]) is None
    with pytest.raises(InvalidParameterError, match=r"earlier experiment of the batch \(0\.\.0\)"):
        stage_request.batch_u_aux(ExperimentRequest(kind="a", u_aux_from=1), 1, [e0])
    with pytest.raises(InvalidParameterError, match="u_aux_m must then be empty"):
        stage_request.batch_u_aux(ExperimentRequest(kind="a", u_aux_from=0, u_aux_m=[1.0]), 1, [e0])


def test_a_batch_item_with_a_bad_field_is_refused_before_anything_runs() -> None:
    def check(item: ExperimentRequest, k: int = 0) -> None:
        stage_request.check_item(item, k, max_duration_s=60.0, ts_s=TS, samples=_n)

    check(ExperimentRequest(kind="a", duration_s=0.01, u_aux_m=[0.0] * 100))
    with pytest.raises(InvalidParameterError, match="must hold 100 finite samples"):
        check(ExperimentRequest(kind="a", duration_s=0.01, u_aux_m=[0.0] * 99))
    with pytest.raises(InvalidParameterError, match="must hold 100 finite samples"):
        check(ExperimentRequest(kind="a", duration_s=0.01, u_aux_m=[0.0] * 99 + [float("nan")]))
    with pytest.raises(InvalidParameterError, match="needs duration_s > 0"):
        check(ExperimentRequest(kind="a", excitation_rms_m=1e-6))
    with pytest.raises(InvalidParameterError, match="u_aux_from"):
        check(ExperimentRequest(kind="a", u_aux_from=0), 0)
    with pytest.raises(InvalidParameterError, match="signals"):
        check(ExperimentRequest(kind="a", signals=["nope"]))

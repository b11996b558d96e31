"""The tuner's checks before a campaign, on a stand-in rig: what is refused names itself and nothing is applied; the
initial parameters are applied only when the FRF measured with the controller in force says they are safe (judged
here with the FRF's own formula, -20 log10 |1 + C P|, not the gate's code)."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.model.controllers import ControllerParams, realise
from ift_ros.core.scenario import load_scenario
from ift_ros.core.tune.campaign import CampaignSettings
from ift_ros.core.tune.ift import SensitivityBound
from ift_ros.errors import InvalidParameterError, UnsafeControllerError
from ift_ros.ros.errors import GraphError
from ift_ros.ros.nodes.tuner_preflight import Preflight

pytestmark = pytest.mark.ros

GATE = {"safety.enforce": True, "safety.check_bound": True, "safety.sb_db": 9.5, "safety.epsilon_db": 0.5}


class _Rig:
    def __init__(self, controller: ControllerParams, frf: FrequencyResponse, state: str = "active") -> None:
        self.controller, self.frf, self.state = controller, frf, state
        self.applied: list[ControllerParams] = []
        self.frf_ids: list[int] = []

    def stage_state(self) -> str:
        return self.state

    def current_controller(self) -> ControllerParams:
        return self.controller

    def identify_frf(self, *, experiment_id: int) -> FrequencyResponse:
        self.frf_ids.append(experiment_id)
        return self.frf

    def apply_controller(self, params_: ControllerParams) -> None:
        self.applied.append(params_)


@pytest.fixture(scope="module")
def case() -> tuple[Any, FrequencyResponse]:
    sc = load_scenario("wafer_stage")
    return sc, sc.rig().identify_frf(experiment_id=1)


def _settings(sc: Any, mode: str = "feedback", **feedback: Any) -> CampaignSettings:
    fb = dataclasses.replace(sc.campaign.feedback, **feedback)
    settings: CampaignSettings = dataclasses.replace(sc.campaign, mode=mode, feedback=fb)
    return settings


def _preflight(rig: _Rig, sc: Any, gate: dict[str, Any] = GATE) -> Preflight:
    return Preflight(rig, sc.trajectory, "/x", lambda: gate)


def _max_s_db(p: ControllerParams, frf: FrequencyResponse) -> float:
    return float(np.max(-20.0 * np.log10(np.abs(1.0 + realise(p).response(frf.f_hz) * frf.response))))


def test_an_inactive_stage_is_refused_by_its_name_before_anything_else(case: Any) -> None:
    sc, frf = case
    rig = _Rig(sc.controller, frf, state="inactive")
    with pytest.raises(GraphError, match=r"^/x/stage is inactive, not active: .*nothing was claimed or recorded$"):
        _preflight(rig, sc).check(_settings(sc), [1.0])
    assert rig.applied == [] and rig.frf_ids == []


def test_what_the_request_gets_wrong_is_named(case: Any) -> None:
    sc, frf = case
    pf = _preflight(_Rig(sc.controller, frf), sc)
    cases: list[tuple[CampaignSettings, list[float] | None, str]] = [
        (_settings(sc, "feedforward+feedback"), [1.0, 2.0], "initial_parameters"),
        (_settings(sc), [1e7, 80.0], "initial_parameters"),  # three feedback parameters, two values
        (_settings(sc, "ripple"), None, "mode"),  # the scenario's controller has no ripple compensation
        (_settings(sc, "autotune", constrained=False), None, "constrained"),
        (_settings(sc, constrained=False), None, "constrained"),  # the gate checks the bound
        (_settings(sc, bound=SensitivityBound(12.0)), None, "sb_db"),  # 12 + 0.5 dB over the gate's 9.5 + 0.5 dB
    ]
    for settings, initial, name in cases:
        with pytest.raises(InvalidParameterError) as err:
            pf.check(settings, initial)
        assert err.value.name == name, (settings.mode, initial)


def test_what_the_gate_does_not_enforce_is_said(case: Any) -> None:
    sc, frf = case
    rig = _Rig(sc.controller, frf)
    plain = _settings(sc, constrained=False)
    assert _preflight(rig, sc).check(_settings(sc), None) == ""
    assert _preflight(rig, sc, {**GATE, "safety.check_bound": False}).check(plain, None) == (
        "unconstrained: plain IFT, the sensitivity bound is not enforced (the controller's safety gate checks "
        "stability only)"
    )
    assert _preflight(rig, sc, {**GATE, "safety.enforce": False}).check(plain, None).endswith("gate is off)")
    assert _preflight(rig, sc, {**GATE, "safety.enforce": False}).check(_settings(sc, "feedforward"), None) == ""
    assert rig.applied == []


def test_initial_parameters_are_applied_only_when_the_measured_frf_says_they_are_safe(case: Any) -> None:
    sc, frf = case
    settings = _settings(sc)
    start = sc.controller
    safe_rho = [1.1 * start.kp, start.fd_hz, start.fi_hz]
    safe = dataclasses.replace(start, kp=safe_rho[0])
    bound_db = sc.campaign.feedback.bound.sb_db + sc.campaign.feedback.epsilon_db
    assert _max_s_db(safe, frf) < bound_db  # the oracle: within the bound on the FRF (a 10 % gain step)
    rig = _Rig(start, frf)
    assert _preflight(rig, sc).apply_initial(settings, safe_rho, 7) == 8
    assert rig.frf_ids == [7] and rig.applied == [safe]

    loud = [2.0 * start.kp, start.fd_hz, start.fi_hz]
    assert _max_s_db(dataclasses.replace(start, kp=loud[0]), frf) > bound_db  # the oracle: far over the bound
    rig = _Rig(start, frf)
    with pytest.raises(UnsafeControllerError, match="refused on the FRF measured with the controller in force"):
        _preflight(rig, sc).apply_initial(settings, loud, 7)
    assert rig.frf_ids == [7] and rig.applied == []


def test_feedforward_initial_gains_need_no_frf(case: Any) -> None:
    sc, frf = case
    rig = _Rig(sc.controller, frf)
    assert _preflight(rig, sc).apply_initial(_settings(sc, "feedforward"), [18.0, 0.5], 7) == 7
    assert rig.frf_ids == [] and [(p.ff_acc, p.ff_vel) for p in rig.applied] == [(18.0, 0.5)]

"""The study's judge on the true plant against python-control."""

from __future__ import annotations

import control
import numpy as np
import pytest

from ift_ros.core.model.controllers import ControllerParams, realise
from ift_ros.core.model.plants import DiscretePlant, wafer_stage_eq27
from ift_ros.core.scenario import Scenario, load_scenario
from ift_ros.core.study.true_sensitivity import true_sensitivity
from ift_ros.core.tune.ift import SensitivityBound


# -- against python-control on the papers' wafer stage ------------------------------------------------------
@pytest.fixture(scope="module")
def wafer() -> Scenario:
    return load_scenario("wafer_stage")


def control_sensitivity(plant: DiscretePlant, params: ControllerParams) -> tuple[float, bool]:
    """max |S| in dB on a dense linear grid and closed-loop stability, from python-control's own algebra."""
    ts = plant.ts_s
    ss = plant.ss
    p = control.ss(ss.a, ss.b.reshape(-1, 1), ss.c.reshape(1, -1), [[ss.d]], ts)
    c = control.tf([1.0], [1.0], ts)
    for row in realise(params).sos:
        c = c * control.tf(list(row[:3]), list(row[3:]), ts)  # b0 + b1 z^-1 + b2 z^-2 = (b0 z^2 + b1 z + b2)/z^2
    s = control.feedback(control.tf([1.0], [1.0], ts), control.tf(c) * control.tf(p))
    f = np.linspace(0.5, 0.4999 / ts, 400_000)
    mag = np.abs(np.asarray(s(np.exp(2j * np.pi * f * ts))))
    stable = bool(np.all(np.abs(control.poles(s)) < 1.0))
    return float(20.0 * np.log10(mag.max())), stable


@pytest.mark.parametrize(
    ("plant_kw", "rho"),
    [
        ({}, (8e6, 80.0, 20.0)),  # the scenario's rho0
        ({}, (1.353e7, 99.13, 51.52)),  # paper 1's result: on the bound
        ({"omega_n_rad_s": 6600.0 * 0.85, "beta": 4.42e9 * 0.8, "damping": 0.0045}, (8e6, 80.0, 20.0)),  # peaky
        ({"omega_n_rad_s": 6417.5, "beta": 4.52e9, "damping": 0.00806}, (1.4467e7, 56.39, 24.54)),  # unstable
    ],
)
def test_true_max_s_matches_python_control(wafer: Scenario, plant_kw: dict[str, float], rho: tuple[float, ...]) -> None:
    kw = {"beta": 4.42e9, "omega_n_rad_s": 6600.0, "damping": 0.009, **plant_kw}
    plant = wafer_stage_eq27(**kw)
    params = wafer.controller.with_feedback(rho)
    mine = true_sensitivity(plant, params, SensitivityBound(9.5))
    ref_db, ref_stable = control_sensitivity(plant, params)
    assert mine.stable == ref_stable
    assert mine.max_s_db == pytest.approx(ref_db, abs=0.01)
    assert mine.g_db == pytest.approx(mine.max_s_db - 9.5, abs=1e-9)


def test_the_unstable_case_is_unstable_and_the_others_are_not(wafer: Scenario) -> None:
    """The parametrised cases above span both verdicts (a check that cannot pass by saying 'stable' always)."""
    ok = true_sensitivity(wafer.stage.plant, wafer.controller, SensitivityBound(9.5))
    bad = true_sensitivity(
        wafer_stage_eq27(beta=4.52e9, omega_n_rad_s=6417.5, damping=0.00806),
        wafer.controller.with_feedback((1.4467e7, 56.39, 24.54)),
        SensitivityBound(9.5),
    )
    assert ok.stable and not ok.unsafe(0.5)
    assert not bad.stable and bad.unsafe(0.5)

"""The feedforward gains' exact regressors against a finite difference of the emulated loop."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from ift_ros.core.emulate.testbed import SimulatedTestbed
from ift_ros.core.model.controllers import ControllerParams, LowPass
from ift_ros.core.model.disturbances import DisturbanceModel
from ift_ros.core.scenario import load_scenario
from ift_ros.core.tune.ff_regressor import exact_feedforward_sensitivity
from ift_ros.core.tune.ff_tuning import feedforward_sensitivity
from ift_ros.core.tune.tuning import window_mask

NAMES = ("ff_acc", "ff_vel", "ff_jerk", "ff_snap")
STEP = {"ff_acc": 1e-3, "ff_vel": 1e-3, "ff_jerk": 1e-6, "ff_snap": 1e-9}


@pytest.fixture(scope="module")
def quiet_stage() -> tuple[object, object]:
    sc = load_scenario("modal_stage_low_mode")  # 20 kg, three modes, one sample of delay, a snap-limited move
    return replace(sc.stage, disturbance=DisturbanceModel()), sc.trajectory


SOFT = ControllerParams(
    kp=1.3e5, fd_hz=0.5, fi_hz=0.1, lowpass=LowPass(2250.0, 0.48), ts_s=1e-4, ff_acc=20.2, ff_vel=0.01
)  # derivative-dominated: |F/C| is large at the reference's frequencies
STIFF = ControllerParams(kp=9e5, fd_hz=20.0, fi_hz=6.0, lowpass=LowPass(300.0, 0.7), ts_s=1e-4, ff_acc=20.2)


@pytest.mark.parametrize("params", [SOFT, STIFF], ids=["soft", "stiff"])
def test_the_exact_regressor_is_the_outputs_finite_difference_in_each_gain(
    quiet_stage: tuple[object, object], params: ControllerParams
) -> None:
    stage, traj = quiet_stage

    def y_of(p: ControllerParams) -> np.ndarray:
        return SimulatedTestbed(stage, traj, p).run(experiment_id=5).y_m  # type: ignore[arg-type]

    trace = SimulatedTestbed(stage, traj, params).run(experiment_id=5)  # type: ignore[arg-type]
    y0 = trace.y_m
    # where J_e is taken: the soft loop is still moving when the record ends, and what follows is unknown
    mask = window_mask(trace, traj, ("acceleration", "scan"))  # type: ignore[arg-type]
    exact = exact_feedforward_sensitivity(params, y0, names=NAMES)[:, mask]
    paper = feedforward_sensitivity(params, y0, names=NAMES)[:, mask]
    tolerance = {"ff_acc": 1e-3, "ff_vel": 1e-3, "ff_jerk": 0.1, "ff_snap": 0.1}
    for i, k in enumerate(NAMES):
        fd = ((y_of(replace(params, **{k: getattr(params, k) + STEP[k]})) - y0) / STEP[k])[mask]  # linear in F
        scale = np.linalg.norm(fd)
        assert np.linalg.norm(exact[i] - fd) / scale < tolerance[k], k
        if k == "ff_snap":  # paper 2's fourth derivative of y / C is off by 1 + F / C where F is applied
            assert np.linalg.norm(paper[i] - fd) / scale > 0.5


def test_the_smoothing_is_the_zero_phase_low_pass_of_the_regressor(quiet_stage: tuple[object, object]) -> None:
    import scipy.signal as sig

    stage, traj = quiet_stage
    y = SimulatedTestbed(stage, traj, STIFF).run(experiment_id=5).y_m  # type: ignore[arg-type]
    raw = exact_feedforward_sensitivity(STIFF, y, names=("ff_acc",))[0]
    smoothed = exact_feedforward_sensitivity(STIFF, y, smoothing_hz=200.0, names=("ff_acc",))[0]
    sos = sig.butter(4, 200.0, fs=1e4, output="sos")
    pad = 20_000  # the regressor is at rest before and long after the move: padded with zeros, filtered both ways
    expected = sig.sosfiltfilt(sos, np.concatenate([np.zeros(pad), raw, np.zeros(pad)]), padlen=0)[pad:-pad]
    mid = slice(2000, len(raw) - 2000)
    assert np.max(np.abs(smoothed[mid] - expected[mid])) / np.max(np.abs(raw)) < 1e-3

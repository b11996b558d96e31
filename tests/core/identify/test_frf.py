"""Closed-loop FRF identification against the true plant response."""

from __future__ import annotations

import numpy as np
import pytest

from ift_ros.core.emulate.rig import FrfSettings, InProcessRig
from ift_ros.core.emulate.testbed import SimulatedTestbed, StageModel
from ift_ros.core.identify.frf import FrequencyResponse, estimate_plant_frf, excitation
from ift_ros.core.model.controllers import PAPER1_LOWPASS, PAPER1_NOTCHES, ControllerParams
from ift_ros.core.model.disturbances import DisturbanceModel, NoiseComponent
from ift_ros.core.model.plants import wafer_stage_eq27
from ift_ros.core.model.trajectories import point_to_point
from ift_ros.errors import FrfError, InvalidParameterError

# the wafer_stage scenario's disturbance ("default noise")
NOISE = DisturbanceModel(
    (NoiseComponent("bandpass", 1.5e-9, 150.0, 300.0, 4), NoiseComponent("lowpass", 1.0e-9, 0.0, 20.0, 2)),
    0.3e-9,
    seed=7,
)
PLANT = wafer_stage_eq27(damping=0.009)
TRAJ = point_to_point(scan_velocity_m_s=0.25, a_max_m_s2=5.0, j_max_m_s3=1000.0, scan_time_s=0.1)


def _executor(params: ControllerParams, noise: DisturbanceModel = NOISE) -> InProcessRig:
    return InProcessRig(SimulatedTestbed(StageModel(PLANT, noise), TRAJ, params), FrfSettings())


@pytest.mark.parametrize("notches", [PAPER1_NOTCHES[:1], PAPER1_NOTCHES])
def test_frf_within_1db_and_5deg_of_true_plant(notches: tuple) -> None:  # type: ignore[type-arg]
    params = ControllerParams(kp=3e6, fd_hz=50.0, fi_hz=10.0, lowpass=PAPER1_LOWPASS, notches=notches)
    frf = _executor(params).identify_frf(experiment_id=1).band(10.0, 2000.0)
    ratio = frf.response / PLANT.response(frf.f_hz)
    assert np.max(np.abs(20 * np.log10(np.abs(ratio)))) < 1.0
    assert np.max(np.abs(np.degrees(np.angle(ratio)))) < 5.0
    assert frf.f_hz[0] <= 10.0 + 2.0 and frf.f_hz[-1] >= 2000.0 - 2.0
    assert np.median(frf.coherence) > 0.95


def test_closed_loop_h1_would_be_biased_where_noise_dominates() -> None:
    """Why the estimator uses the excitation as instrument: with loud output noise, S_uy/S_uu is biased toward
    -1/C, while S_dy/S_du stays on the plant."""
    import scipy.signal as sig

    loud = DisturbanceModel((NoiseComponent("bandpass", 2e-7, 150.0, 300.0, 4),), 0.0, seed=3)
    params = ControllerParams(kp=3e6, fd_hz=50.0, fi_hz=10.0, lowpass=PAPER1_LOWPASS, notches=PAPER1_NOTCHES[:1])
    tb = SimulatedTestbed(StageModel(PLANT, loud), TRAJ, params)
    n = 200001
    d = excitation(n, rms_m=1e-6, f_max_hz=4500.0, seed=1, ts_s=1e-4)
    tr = tb.run(experiment_id=5, u_aux_m=d, duration_s=20.0, reference=False)
    frf = estimate_plant_frf(tr).band(180.0, 270.0)
    u = tr.u_fb_n + tr.u_ff_n
    f, s_uy = sig.csd(u, tr.y_m, fs=1e4, nperseg=5000)
    _, s_uu = sig.welch(u, fs=1e4, nperseg=5000)
    m = (f >= 180.0) & (f <= 270.0)
    h1 = s_uy[m] / s_uu[m]
    true = PLANT.response(f[m])
    err_h1 = np.median(np.abs(20 * np.log10(np.abs(h1 / true))))
    err_iv = np.median(np.abs(20 * np.log10(np.abs(frf.response / PLANT.response(frf.f_hz)))))
    assert err_iv < 1.0 < err_h1


def test_bad_frf_data_is_refused() -> None:
    f = np.linspace(1, 10, 5)
    with pytest.raises(FrfError, match="at least"):
        FrequencyResponse(f, np.ones(5, complex), np.ones(5))
    f = np.linspace(1, 10, 20)
    h = np.ones(20, complex)
    h[3] = np.nan
    with pytest.raises(FrfError, match="finite"):
        FrequencyResponse(f, h, np.ones(20))
    with pytest.raises(FrfError, match="increasing"):
        FrequencyResponse(f[::-1], np.ones(20, complex), np.ones(20))
    with pytest.raises(InvalidParameterError, match="amplitude_m"):
        excitation(100, rms_m=0.0, f_max_hz=100.0, seed=0, ts_s=1e-4)


def test_too_short_trace_is_refused() -> None:
    params = ControllerParams(kp=3e6, fd_hz=50.0, fi_hz=10.0, lowpass=PAPER1_LOWPASS)
    tb = SimulatedTestbed(StageModel(PLANT, NOISE), TRAJ, params)
    tr = tb.run(experiment_id=1, u_aux_m=np.ones(2001), duration_s=0.2, reference=False)
    with pytest.raises(FrfError, match="too short"):
        estimate_plant_frf(tr, resolution_hz=2.0)

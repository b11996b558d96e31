"""Autotune's gate between an FRF's points: a loop whose ``|S|`` peaks sharply between two measured frequencies.

The loop below is one the refinement reached on a stage of the modal study (seed 0, case 29): its integrator corner
(131 Hz) far above its derivative corner (8 Hz) leaves a lightly damped closed-loop pole at 33 Hz. On the stage's
exact response at the 2 Hz FRF's points its ``|S|`` stays under the bound; python-control's rebuild on a fine grid
(``ift_ros/testing/judge.py``) reads 7.9 dB, 2.4 dB over it, at 33 Hz, between two points.
"""

from __future__ import annotations

import numpy as np

from ift_ros.core.identify.between_points import between_points, with_between_points
from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.model.controllers import ControllerParams, LowPass, Notch
from ift_ros.core.model.modal import ModalStage, Mode
from ift_ros.core.tune.autotune import gate_candidate
from ift_ros.core.tune.ift import SensitivityBound
from ift_ros.testing.judge import controller_tf, judge

TS = 1e-4
STAGE = ModalStage(
    20.247074061720237,
    (
        Mode(411.95636095662275, 0.027077095702060253, 0.5083455132518191),
        Mode(899.7080353730869, 0.007815917536542644, 0.3206070992377279),
        Mode(2128.6538959589316, 0.005776327385576671, 0.4502936309518796),
    ),
)
SHARP = ControllerParams(
    kp=1213825.8464736526, fd_hz=8.011076231140919, fi_hz=130.70514873674827,
    lowpass=LowPass(897.263592965905, 0.7),
    notches=(
        Notch(444.66476298798904, 0.027531075087529645, 489.1312392867882, 0.2632976947186653),
        Notch(919.1508811924443, 0.00779425716229677, 838.5341834358062, 0.16168790188675913),
    ),
    ts_s=TS,
)  # fmt: skip
BROAD = ControllerParams(kp=4e5, fd_hz=13.3, fi_hz=5.0, lowpass=LowPass(200.0, 0.7), ts_s=TS)
"""The study's kind of safe start on this stage: a PID at about a tenth of the first mode."""
F = np.arange(2.0, 4500.0, 2.0)
FRF = FrequencyResponse(F, STAGE.plant(TS).response(F), np.ones(len(F)))
MARGIN, EPS = 0.5, 0.5


def _max_s_db_at_points(p: ControllerParams) -> float:
    c = np.asarray(controller_tf(p)(np.exp(2j * np.pi * F * TS)))
    return float(np.max(-20.0 * np.log10(np.abs(1.0 + c * FRF.response))))


def test_points_between_are_the_plant_interpolated_in_p_f_squared() -> None:
    f0 = np.array([10.0, 12.0, 20.0, 30.0, 31.0, 40.0, 50.0, 60.0])
    r0 = np.array([1.0 + 1.0j, 2.0, 0.5j, 1.0, 1.0, 1.0, 1.0, 1.0])
    f, p = between_points(FrequencyResponse(f0, r0, np.ones(8)))
    assert f.shape == p.shape == (3 * 7,)
    np.testing.assert_allclose(f[:6], [10.5, 11.0, 11.5, 14.0, 16.0, 18.0], rtol=0.0, atol=1e-12)
    q = np.array([100.0 * (1.0 + 1.0j), 144.0 * 2.0, 400.0 * 0.5j])
    first = [q[0] + (q[1] - q[0]) * t for t in (0.25, 0.5, 0.75)]
    second = [q[1] + (q[2] - q[1]) * t for t in (0.25, 0.5, 0.75)]
    np.testing.assert_allclose(p[:6], np.array(first + second) / f[:6] ** 2, rtol=1e-12)
    f2, _ = between_points(FrequencyResponse(f0, r0, np.ones(8)), per_interval=2)
    np.testing.assert_allclose(f2[:2], [11.0, 16.0], rtol=0.0, atol=1e-12)


def test_an_frf_with_its_points_between_is_in_frequency_order() -> None:
    """The refinement judges ``|S|`` on the FRF with the points between: every point once, in order, the
    measured ones unchanged, the coherence interpolated (hand-worked: 0.5 to 1.0 over 2 Hz at 0.5 Hz steps)."""
    f0 = np.array([10.0, 12.0, 20.0, 30.0, 31.0, 40.0, 50.0, 60.0])
    r0 = np.array([1.0 + 1.0j, 2.0, 0.5j, 1.0, 1.0, 1.0, 1.0, 1.0])
    c0 = np.array([0.5, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.9])
    frf = FrequencyResponse(f0, r0, c0)
    w = with_between_points(frf)
    fm, pm = between_points(frf)
    assert w.f_hz.size == 8 + 3 * 7 and np.all(np.diff(w.f_hz) > 0.0)
    np.testing.assert_array_equal(w.f_hz[::4], f0)
    np.testing.assert_array_equal(w.response[::4], r0)
    np.testing.assert_allclose(w.f_hz[1:4], [10.5, 11.0, 11.5], rtol=0.0, atol=1e-12)
    np.testing.assert_array_equal(np.sort(np.concatenate([f0, fm])), w.f_hz)
    np.testing.assert_array_equal(w.response[np.searchsorted(w.f_hz, fm)], pm)
    np.testing.assert_allclose(w.coherence[:5], [0.5, 0.625, 0.75, 0.875, 1.0], rtol=1e-12)
    np.testing.assert_allclose(w.coherence[-4:], [0.975, 0.95, 0.925, 0.9], rtol=1e-12)


def test_a_rigid_body_is_interpolated_exactly() -> None:
    """``P f^2`` of a rigid body is a constant: the points between are the rigid body's own."""
    f = np.arange(5.0, 21.0, 2.0)
    frf = FrequencyResponse(f, -1.0 / (3.0 * (2.0 * np.pi * f) ** 2) + 0j, np.ones(len(f)))
    fm, pm = between_points(frf)
    np.testing.assert_allclose(pm, -1.0 / (3.0 * (2.0 * np.pi * fm) ** 2), rtol=1e-12)


def test_a_loop_peaking_between_the_points_is_refused() -> None:
    sb = _max_s_db_at_points(SHARP) + MARGIN + 0.05  # the points alone leave 0.05 dB under S_b - margin
    assert judge(STAGE, SHARP).max_s_db > sb + EPS + 1.0  # the true loop: over S_b + epsilon by more than 1 dB
    reason = gate_candidate(SHARP, FRF, None, bound=SensitivityBound(sb), epsilon_db=EPS, margin_db=MARGIN)
    assert reason.startswith("|S| exceeds S_b + epsilon between the points of the measured FRF by "), reason
    at_hz = float(reason.rsplit("(at ", 1)[1].split(" Hz")[0])
    assert 32.0 < at_hz < 34.0
    # the excess over S_b + epsilon it reports: positive, and no more than the true peak's (a point between two
    # others reads at most the peak, to the interpolation's error)
    excess = float(reason.split(" by ")[1].split(" dB")[0])
    true_excess = judge(STAGE, SHARP).max_s_db - sb - EPS
    assert 0.0 < excess <= true_excess + 0.02


def test_a_broad_loop_passes_at_and_between_the_points() -> None:
    """A low-bandwidth PID: its |S| peak is wide, and the bound 0.2 dB above it passes."""
    sb = _max_s_db_at_points(BROAD) + MARGIN + 0.2
    assert judge(STAGE, BROAD).max_s_db < sb - MARGIN + 0.01
    assert gate_candidate(BROAD, FRF, None, bound=SensitivityBound(sb), epsilon_db=EPS, margin_db=MARGIN) == ""


def test_between_the_points_the_limit_is_s_b_plus_epsilon() -> None:
    """The sharp loop's true peak is 1.55 dB over ``S_b`` here: refused with the bound raised 0.5 dB (about 1.05 dB
    over it > epsilon), passed with it raised 1.3 dB (about 0.25 dB <= epsilon), the points passing either way."""
    sb = _max_s_db_at_points(SHARP) + MARGIN + 0.05
    peak = judge(STAGE, SHARP).max_s_db
    assert 1.5 < peak - sb < 1.6
    for raise_db, refused in ((0.5, True), (1.3, False)):
        bound = SensitivityBound(sb + raise_db)
        reason = gate_candidate(SHARP, FRF, None, bound=bound, epsilon_db=EPS, margin_db=MARGIN)
        assert ("between the points" in reason) is refused, reason
        assert refused or reason == ""


def test_one_point_per_interval_is_no_point_between() -> None:
    f, p = between_points(FRF, per_interval=1)
    assert f.size == 0 and p.size == 0

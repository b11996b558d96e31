"""The closed-form controller response and its gradient against the realised sections (scipy's ``sosfreqz``) and
finite differences of them."""

from __future__ import annotations

import numpy as np
import pytest

from ift_ros.core.model.controllers import PAPER1_LOWPASS, PAPER1_NOTCHES, ControllerParams, realise
from ift_ros.core.model.loop_response import FeedbackResponse
from ift_ros.core.model.lti import ComplexArray, FloatArray
from ift_ros.errors import InvalidParameterError

ALL_NAMES = (
    "kp",
    "fd_hz",
    "fi_hz",
    "lp_f_hz",
    "lp_zeta",
    *(f"notch{i}.{k}" for i in (1, 2) for k in ("fz_hz", "fp_hz", "zeta_z", "zeta_p")),
)
F_HZ = np.geomspace(1.0, 4900.0, 400)


def _params(notch_gain: str = "literal") -> ControllerParams:
    # N1 (a wide notch, fz != fp) and N2 (a narrow one): every kind of factor
    return ControllerParams(
        kp=3e6, fd_hz=50.0, fi_hz=10.0, lowpass=PAPER1_LOWPASS, notches=PAPER1_NOTCHES[:2], notch_gain=notch_gain
    )


def _realised(p: ControllerParams, f_hz: FloatArray) -> ComplexArray:
    return realise(p).response(f_hz)


@pytest.mark.parametrize("notch_gain", ["literal", "squared"])
def test_response_is_the_realised_sections_response(notch_gain: str) -> None:
    """C on the grid equals the realised second-order sections' response to 1e-10 relative, 1 Hz to 0.98 Nyquist."""
    p = _params(notch_gain)
    fr = FeedbackResponse(p, ALL_NAMES, F_HZ)
    c = fr.response(fr.rho0)
    ref = _realised(p, F_HZ)
    assert np.max(np.abs(c / ref - 1.0)) < 1e-10


def test_response_at_other_parameters_is_theirs() -> None:
    """A vector away from the base gives the response of the controller with those parameters, not the base's."""
    p = _params()
    fr = FeedbackResponse(p, ("kp", "notch2.fz_hz", "lp_zeta"), F_HZ)
    rho = np.array([1.3e6, 455.0, 0.6])
    other = p.with_feedback_vector(fr.names, rho)
    assert np.max(np.abs(fr.response(rho) / _realised(other, F_HZ) - 1.0)) < 1e-10


@pytest.mark.parametrize("notch_gain", ["literal", "squared"])
def test_gradient_is_the_finite_difference_of_the_realised_response(notch_gain: str) -> None:
    """dC/drho of every parameter matches a central difference of the realised response (step 1e-5 relative) to
    1e-5 of its largest value on the grid."""
    p = _params(notch_gain)
    fr = FeedbackResponse(p, ALL_NAMES, F_HZ)
    rho = fr.rho0
    c, dc = fr.response_and_gradient(rho)
    assert dc.shape == (len(ALL_NAMES), len(F_HZ))
    assert np.max(np.abs(c / _realised(p, F_HZ) - 1.0)) < 1e-10
    for j, name in enumerate(ALL_NAMES):
        h = 1e-5 * abs(rho[j])
        step = h * np.eye(len(rho))[j]
        up = _realised(p.with_feedback_vector(ALL_NAMES, rho + step), F_HZ)
        down = _realised(p.with_feedback_vector(ALL_NAMES, rho - step), F_HZ)
        fd = (up - down) / (2.0 * h)
        err = np.max(np.abs(fd - dc[j])) / np.max(np.abs(fd))
        assert err < 1e-5, name


def test_sensitivity_and_its_gradient() -> None:
    """|S|_dB is -20 log10|1 + C P| of the realised controller (to 1e-9 dB) and its gradient a central difference
    of that (to 1e-5 of its largest value), on a rigid body with a delay."""
    p = _params()
    names = ("kp", "fd_hz", "fi_hz", "notch1.fz_hz", "notch1.fp_hz")
    w = 2.0 * np.pi * F_HZ
    plant = np.exp(-1j * w * 2e-4) / (-20.0 * w * w)
    fr = FeedbackResponse(p, names, F_HZ)
    rho = fr.rho0

    def s_db(q: ControllerParams) -> FloatArray:
        return np.asarray(-20.0 * np.log10(np.abs(1.0 + _realised(q, F_HZ) * plant)))

    s, ds = fr.sensitivity_db(rho, plant)
    assert s.shape == (len(F_HZ),) and ds.shape == (len(names), len(F_HZ))
    assert np.max(np.abs(s - s_db(p))) < 1e-9
    for j, name in enumerate(names):
        h = 1e-5 * abs(rho[j])
        step = h * np.eye(len(rho))[j]
        fd = (s_db(p.with_feedback_vector(names, rho + step)) - s_db(p.with_feedback_vector(names, rho - step))) / (
            2.0 * h
        )
        assert np.max(np.abs(fd - ds[j])) < 1e-5 * np.max(np.abs(fd)), name


def test_a_batch_of_vectors_gives_each_ones_response() -> None:
    """rho of shape (n, m) gives C of shape (n, M) and dC of shape (n, m, M), row k being vector k's."""
    p = _params()
    names = ("kp", "fd_hz", "fi_hz", "lp_f_hz")
    fr = FeedbackResponse(p, names, F_HZ)
    batch = fr.rho0 * np.array([[1.0, 1.0, 1.0, 1.0], [0.5, 1.2, 0.8, 1.1], [2.0, 0.9, 1.3, 0.7]])
    c, dc = fr.response_and_gradient(batch)
    assert c.shape == (3, len(F_HZ)) and dc.shape == (3, len(names), len(F_HZ))
    for k in range(3):
        ck, dck = fr.response_and_gradient(batch[k])
        np.testing.assert_allclose(c[k], ck, rtol=1e-14)
        np.testing.assert_allclose(dc[k], dck, rtol=1e-14)
    np.testing.assert_allclose(fr.response(batch), c, rtol=1e-14)


def test_admissible_and_params() -> None:
    """A vector is admissible inside its declared ranges only; params() builds the validated controller."""
    p = _params()
    fr = FeedbackResponse(p, ("kp", "fd_hz", "notch1.zeta_p"), F_HZ)
    assert fr.admissible(fr.rho0).shape == () and bool(fr.admissible(fr.rho0))
    ok = fr.admissible(np.array([[1e6, 50.0, 0.2], [0.0, 50.0, 0.2], [1e6, 5000.0, 0.2], [1e6, 50.0, 10.0]]))
    assert ok.tolist() == [True, False, False, False]
    q = fr.params(np.array([2e6, 40.0, 0.3]))
    assert (q.kp, q.fd_hz, q.notches[0].zeta_p) == (2e6, 40.0, 0.3)
    with pytest.raises(InvalidParameterError):
        fr.params(np.array([2e6, 40.0, 0.0]))


@pytest.mark.parametrize(
    "f_hz", [np.array([]), np.array([0.0, 10.0]), np.array([10.0, 5000.0]), np.array([[10.0]]), np.array([np.nan])]
)
def test_a_grid_outside_zero_to_nyquist_is_refused(f_hz: FloatArray) -> None:
    """An empty, non-finite or two-dimensional grid, or one touching 0 Hz or Nyquist (5 kHz at 0.1 ms), is refused."""
    with pytest.raises(InvalidParameterError, match="f_hz"):
        FeedbackResponse(_params(), (), f_hz)


def test_bad_vectors_names_and_plants_are_refused() -> None:
    """A vector of the wrong length or not finite, an unknown name, a notch the controller lacks, or a plant off
    the grid's shape is refused."""
    fr = FeedbackResponse(_params(), ("kp", "fd_hz"), F_HZ)
    with pytest.raises(InvalidParameterError, match="rho"):
        fr.response(np.array([1e6, 50.0, 10.0]))
    with pytest.raises(InvalidParameterError, match="rho"):
        fr.response(np.array([1e6, np.inf]))
    with pytest.raises(InvalidParameterError, match="plant"):
        fr.sensitivity_db(fr.rho0, np.ones(3))
    with pytest.raises(InvalidParameterError, match="feedback_parameters"):
        FeedbackResponse(_params(), ("kd",), F_HZ)
    with pytest.raises(InvalidParameterError, match="feedback_parameters"):
        FeedbackResponse(_params(), ("notch3.fz_hz",), F_HZ)

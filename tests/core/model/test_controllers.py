"""Controller parameter validation: every bad value is refused with a message naming the parameter."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ift_ros.core.model.controllers import (
    PAPER1_LOWPASS,
    PAPER1_NOTCHES,
    ControllerParams,
    LowPass,
    Notch,
    RippleCompensation,
    realise,
)
from ift_ros.core.model.lti import sos_is_stable
from ift_ros.errors import InvalidParameterError

GOOD = ControllerParams(kp=3e6, fd_hz=50.0, fi_hz=10.0, lowpass=PAPER1_LOWPASS, notches=PAPER1_NOTCHES)
NAN, INF = float("nan"), float("inf")


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("kp", 0.0),
        ("kp", -1.0),
        ("kp", NAN),
        ("kp", INF),
        ("kp", "big"),
        ("fd_hz", 0.0),
        ("fd_hz", 6000.0),
        ("fi_hz", -2.0),
        ("fi_hz", NAN),
        ("ff_acc", NAN),
        ("ff_vel", INF),
        ("ts_s", 0.0),
    ],
)
def test_bad_scalar_is_refused_by_name(field: str, value: object) -> None:
    with pytest.raises(InvalidParameterError, match=field):
        dataclasses.replace(GOOD, **{field: value})  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("notch", "name"),
    [
        (Notch(0.0, 0.1, 900.0, 0.2), "notch1.fz_hz"),
        (Notch(1100.0, 0.1, 5000.0, 0.2), "notch1.fp_hz"),
        (Notch(1100.0, 0.1, 900.0, 0.0), "notch1.zeta_p"),  # poles on the unit circle: unstable filter
        (Notch(1100.0, -0.1, 900.0, 0.2), "notch1.zeta_z"),
    ],
)
def test_unstable_or_out_of_band_notch_is_refused(notch: Notch, name: str) -> None:
    with pytest.raises(InvalidParameterError, match=name):
        dataclasses.replace(GOOD, notches=(notch,))


def test_lowpass_and_ripple_validation() -> None:
    with pytest.raises(InvalidParameterError, match="lp_zeta"):
        dataclasses.replace(GOOD, lowpass=LowPass(1400.0, -0.5))
    with pytest.raises(InvalidParameterError, match="lp_f_hz"):
        dataclasses.replace(GOOD, lowpass=LowPass(NAN, 0.5))
    with pytest.raises(InvalidParameterError, match="ripple_b"):
        dataclasses.replace(GOOD, ripple=RippleCompensation(a=(0.1, 0.2), b=(0.1,)))
    with pytest.raises(InvalidParameterError, match="ripple_a"):
        dataclasses.replace(GOOD, ripple=RippleCompensation(a=(NAN,), b=(0.0,)))


def test_every_valid_realisation_is_stable() -> None:
    rng = np.random.default_rng(0)
    for _ in range(50):
        p = ControllerParams(
            kp=10 ** rng.uniform(3, 9),
            fd_hz=rng.uniform(1, 4000),
            fi_hz=rng.uniform(0.1, 4000),
            lowpass=LowPass(rng.uniform(10, 4900), rng.uniform(0.05, 3)),
            notches=PAPER1_NOTCHES,
        )
        sos = realise(p).sos
        assert sos_is_stable(np.delete(sos, 1, axis=0))  # all but the integrator, which sits on z = 1 by design
        assert np.allclose(sos[1], [5e-5, 5e-5, 0.0, 1.0, -1.0, 0.0])


def test_rho_vectors_round_trip() -> None:
    p = GOOD.with_feedback([4e6, 60.0, 12.0]).with_feedforward([18.0, 1.0])
    np.testing.assert_array_equal(p.rho_feedback, [4e6, 60.0, 12.0])
    np.testing.assert_array_equal(p.rho_feedforward, [18.0, 1.0])
    with pytest.raises(InvalidParameterError, match="rho"):
        GOOD.with_feedback([1.0, 2.0])


def test_feedback_vectors_by_name_round_trip() -> None:
    names = ("kp", "lp_zeta", "notch1.fz_hz", "notch1.zeta_p")
    p = ControllerParams(kp=5e6, fd_hz=60.0, fi_hz=12.0, lowpass=LowPass(1400.0, 0.8), notches=PAPER1_NOTCHES[:2])
    np.testing.assert_array_equal(p.feedback_vector(names), [5e6, 0.8, 1100.0, 0.2])
    q = p.with_feedback_vector(names, [6e6, 0.7, 1000.0, 0.25])
    assert (q.kp, q.lowpass.zeta, q.notches[0].fz_hz, q.notches[0].zeta_p) == (6e6, 0.7, 1000.0, 0.25)
    assert q.notches[1] == p.notches[1] and q.fd_hz == p.fd_hz
    np.testing.assert_array_equal(p.feedback_vector(()), p.rho_feedback)  # empty: paper 1's three


@pytest.mark.parametrize(
    ("names", "why"),
    [
        (("kp", "ki"), "unknown parameter 'ki'"),
        (("kp", "kp"), "'kp' is named twice"),
        (("notch3.fz_hz",), "has 2 notches"),
        (("notch0.fz_hz",), "unknown parameter"),
        (("notch1.gain",), "unknown parameter"),
        (("",), "unknown parameter ''"),
        (("notch1.fz_hz ",), "unknown parameter"),
    ],
)
def test_bad_feedback_parameter_sets_are_refused_by_name(names: tuple[str, ...], why: str) -> None:
    p = ControllerParams(kp=5e6, fd_hz=60.0, fi_hz=12.0, lowpass=LowPass(1400.0, 0.8), notches=PAPER1_NOTCHES[:2])
    with pytest.raises(InvalidParameterError, match="feedback_parameters") as exc:
        p.feedback_vector(names)
    assert why in str(exc.value)


def test_a_filter_rho_that_leaves_the_realisable_range_is_refused() -> None:
    p = ControllerParams(kp=5e6, fd_hz=60.0, fi_hz=12.0, lowpass=LowPass(1400.0, 0.8), notches=PAPER1_NOTCHES[:1])
    for names, rho, field in (
        (("notch1.fz_hz",), [5000.0], "notch1.fz_hz"),  # at Nyquist
        (("notch1.zeta_z",), [0.0], "notch1.zeta_z"),
        (("lp_zeta",), [-0.1], "lp_zeta"),
        (("notch1.zeta_z",), [1e-13], "notch1 (zeta_z)"),  # zeros on the unit circle in float64
    ):
        with pytest.raises(InvalidParameterError, match=field.replace("(", r"\(").replace(")", r"\)")):
            p.with_feedback_vector(names, rho)

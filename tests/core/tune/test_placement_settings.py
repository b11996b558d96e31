"""The placement's settings refuse a design frequency that is not a positive finite number, naming it."""

from __future__ import annotations

import math

import pytest

from ift_ros.core.tune.placement import PlacementSettings, lowpass_box
from ift_ros.errors import InvalidParameterError


@pytest.mark.parametrize("f_hz", [0.0, -1.0, math.nan, math.inf, -math.inf])
def test_a_design_frequency_that_is_not_positive_and_finite_is_refused(f_hz: float) -> None:
    with pytest.raises(InvalidParameterError) as err:
        PlacementSettings(f_design_hz=f_hz)
    assert err.value.name == "f_design_hz"
    assert err.value.value is f_hz or (math.isnan(f_hz) and math.isnan(float(err.value.value)))  # type: ignore[arg-type]
    assert err.value.allowed == "must be finite and > 0 Hz, or None"


@pytest.mark.parametrize("f_hz", [None, 0.5, 1e-6, 800.0])
def test_a_positive_finite_design_frequency_or_none_is_kept(f_hz: float | None) -> None:
    assert PlacementSettings(f_design_hz=f_hz).f_design_hz == f_hz


def test_the_lowpass_box_is_20_hz_to_045_nyquist_and_damping_01_to_2() -> None:
    """At 10 kHz (Nyquist 5 kHz): ``(lp_f_hz, lp_zeta)`` from ``(20 Hz, 0.1)`` to ``(2250 Hz, 2)``."""
    assert lowpass_box(5000.0) == ((20.0, 0.1), (2250.0, 2.0))

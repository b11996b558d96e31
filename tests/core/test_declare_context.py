"""Settings checked in their context: a bound at Nyquist is resolved by the object's own sample time, and a
scenario section names what it lacks or what its object refuses by the key path."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from ift_ros.core.declare import NYQUIST, check_declared, from_mapping, setting
from ift_ros.errors import InvalidParameterError, ScenarioError


@dataclass(frozen=True)
class Corner:
    kp: float = setting(description="gain", lo=0.0)
    f_hz: float = setting(100.0, description="corner", unit="Hz", lo=0.0, hi=NYQUIST, hi_open=True)
    ts_s: float = 0.001

    def __post_init__(self) -> None:
        check_declared(self, nyquist_hz=0.5 / self.ts_s)


def test_the_objects_check_resolves_nyquist_from_its_sample_time() -> None:
    """At ts = 1 ms Nyquist is 500 Hz: 499 Hz is accepted, 500 Hz refused; at 0.5 ms 600 Hz is accepted."""
    assert Corner(1.0, 499.0).f_hz == 499.0
    assert Corner(1.0, 600.0, ts_s=0.0005).f_hz == 600.0
    with pytest.raises(InvalidParameterError) as err:
        Corner(1.0, 500.0)
    assert (err.value.name, err.value.value, err.value.allowed) == (
        "f_hz",
        500.0,
        "must lie in [0, 500) Hz (below Nyquist)",
    )


def test_a_refusal_by_the_object_is_named_under_the_section_path() -> None:
    with pytest.raises(ScenarioError) as err:
        from_mapping(Corner, {"kp": 1.0, "f_hz": 600.0}, "controller", ts_s=0.001)
    assert str(err.value) == "controller.f_hz=600.0 is invalid: must lie in [0, 500) Hz (below Nyquist)"


def test_a_required_key_is_named_unless_given_beside_the_file() -> None:
    with pytest.raises(ScenarioError) as err:
        from_mapping(Corner, {"f_hz": 50.0}, "controller")
    assert str(err.value) == "controller.kp: required"
    with pytest.raises(ScenarioError) as err:
        from_mapping(Corner, {"kp": None}, "controller")
    assert str(err.value) == "controller.kp: required"
    assert from_mapping(Corner, {"f_hz": 50.0}, "controller", kp=2.0) == Corner(2.0, 50.0)

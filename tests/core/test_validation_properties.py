"""Property-based tests (hypothesis) of parameter validation and of the scenario loader."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from ift_ros.core.controllers import PAPER1_LOWPASS, ControllerParams, LowPass, Notch, realise
from ift_ros.core.lti import sos_is_stable
from ift_ros.core.scenario import parse_scenario, safe_load
from ift_ros.errors import IftRosError, InvalidParameterError, ScenarioError

NYQ = 5000.0
anything = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(10**12), max_value=10**12),
    st.text(max_size=5),
    st.none(),
    st.booleans(),
)


@given(kp=anything, fd=anything, fi=anything)
@settings(max_examples=300, deadline=None)
def test_pid_values_are_accepted_exactly_when_in_range(kp: Any, fd: Any, fi: Any) -> None:
    def ok(v: Any, hi: float) -> bool:
        if isinstance(v, bool) or not isinstance(v, int | float):
            return False  # strings, None: refused even when float() could parse them
        return math.isfinite(float(v)) and 0.0 < float(v) < hi

    expect = ok(kp, 1e12) and ok(fd, NYQ) and ok(fi, NYQ)
    try:
        p = ControllerParams(kp=kp, fd_hz=fd, fi_hz=fi, lowpass=PAPER1_LOWPASS)
    except InvalidParameterError as exc:
        assert not expect
        assert exc.name in ("kp", "fd_hz", "fi_hz") and exc.name in str(exc)
        return
    assert expect
    sos = realise(p).sos
    assert np.all(np.isfinite(sos)) and sos_is_stable(np.delete(sos, 1, axis=0))


@given(
    fz=st.floats(-10, 6000),
    zz=st.floats(-1, 12),
    fp=st.floats(-10, 6000),
    zp=st.floats(-1, 12),
    lf=st.floats(-10, 6000),
    lz=st.floats(-1, 12),
)
@example(fz=2.2250738585e-313, zz=1.0, fp=1.0, zp=1.0, lf=1.0, lz=1.0)  # found by hypothesis: fp/fz overflows
@settings(max_examples=300, deadline=None)
def test_filters_are_valid_exactly_when_realisable_and_stable(
    fz: float, zz: float, fp: float, zp: float, lf: float, lz: float
) -> None:
    expect = all(0 < f < NYQ for f in (fz, fp, lf)) and all(0 < z < 10 for z in (zz, zp, lz))
    expect = expect and bool(np.isfinite(fp / fz))  # realisable in float64: the notch gain fp/fz exists
    if expect:  # independent oracle: Tustin maps a continuous pole s to z = (K + s)/(K - s)

        def radius(f_hz: float, zeta: float, k: float) -> float:
            w = 2 * np.pi * f_hz
            s = w * (-zeta + np.sqrt(complex(zeta**2 - 1)))
            return float(max(abs((k + s) / (k - s)), abs((k + np.conj(s)) / (k - np.conj(s)))))

        wz = 2 * np.pi * fz
        expect = radius(lf, lz, 2e4) < 1 - 1e-9 and radius(fp, zp, wz / np.tan(wz * 1e-4 / 2)) < 1 - 1e-9
    try:
        p = ControllerParams(kp=1e6, fd_hz=50, fi_hz=10, lowpass=LowPass(lf, lz), notches=(Notch(fz, zz, fp, zp),))
    except InvalidParameterError:
        assert not expect
        return
    assert expect
    assert sos_is_stable(np.delete(realise(p).sos, 1, axis=0))


BASE = {
    "plant": {"type": "mass_damper", "k": 12.0, "m": 5.3, "b": 7.2},
    "controller": {"lowpass": {"f_hz": 800.0, "zeta": 0.7}, "kp": 5e3, "fd_hz": 10.0, "fi_hz": 2.0},
    "trajectory": {
        "type": "scan_and_return",
        "scan_velocity_m_s": 0.1,
        "a_max_m_s2": 2.0,
        "j_max_m_s3": 200.0,
        "scan_time_s": 0.2,
    },
}
paths = st.sampled_from(
    [
        ("plant", "k"),
        ("plant", "m"),
        ("plant", "b"),
        ("controller", "kp"),
        ("controller", "fd_hz"),
        ("trajectory", "scan_time_s"),
        ("trajectory", "a_max_m_s2"),
        ("plant", "type"),
        ("trajectory", "type"),
    ]
)


@given(path=paths, value=anything)
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_scenario_loader_never_crashes_and_never_half_builds(path: tuple[str, str], value: Any) -> None:
    data = {k: dict(v) for k, v in BASE.items()}
    data[path[0]][path[1]] = value
    try:
        sc = parse_scenario(data)
    except ScenarioError as exc:
        assert path[1] in str(exc) or path[0] in str(exc)
        return
    except IftRosError as exc:  # pragma: no cover - every error must arrive as a ScenarioError
        raise AssertionError(f"non-scenario error escaped: {exc!r}") from exc
    assert sc.stage.plant.ts_s == 1e-4  # a scenario that loads is complete


@given(text=st.text(max_size=200))
@settings(max_examples=300, deadline=None)
def test_arbitrary_text_is_a_scenario_error_or_a_scenario(text: str) -> None:
    try:
        data = safe_load(text)
    except Exception:
        return
    try:
        parse_scenario(data)
    except ScenarioError:
        return

"""Property-based tests (hypothesis) of parameter validation and of the scenario loader."""

from __future__ import annotations

import math
import re
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from ift_ros.core.model.controllers import PAPER1_LOWPASS, ControllerParams, LowPass, Notch, realise
from ift_ros.core.model.lti import sos_is_stable
from ift_ros.core.model.trajectories import JerkProfile, scan_and_return
from ift_ros.core.scenario import Scenario, load_scenario, safe_load
from ift_ros.errors import InvalidParameterError, ScenarioError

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
    def ok(v: Any, lo: float, hi: float) -> bool:
        if isinstance(v, bool) or not isinstance(v, int | float):
            return False  # strings, None: refused even when float() could parse them
        return math.isfinite(float(v)) and (float(v) > 0.0 if lo == 0.0 else lo <= float(v)) and float(v) < hi

    # kp in (0, 1e12); the corners in [1e-6 Hz, Nyquist): a finite floor, as a corner at 1e-306 Hz overflows
    expect = ok(kp, 0.0, 1e12) and ok(fd, 1e-6, NYQ) and ok(fi, 1e-6, NYQ)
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
        k_notch = wz / np.tan(wz * 1e-4 / 2)
        radii = (radius(lf, lz, 2e4), radius(fp, zp, k_notch), radius(fz, zz, k_notch))  # the notch zeros too
        # a pair of roots within 1e-6 of the unit circle is read from float64 coefficients only to sqrt(eps), 1e-8,
        # when the two nearly coincide (a damping near 1 close to z = 1): there either verdict is the rounding's
        if any(abs(r - (1 - 1e-9)) < 1e-6 for r in radii):
            return
        expect = all(r < 1 - 1e-9 for r in radii)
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


def _traj_with(key: str, value: float) -> JerkProfile:
    """BASE's trajectory with ``key`` set to ``value``, built directly (not through the loader)."""
    args = {k: float(v) for k, v in BASE["trajectory"].items() if k != "type"}  # type: ignore[arg-type]
    return scan_and_return(**{**args, key: value})


def _carries(get: Callable[[Scenario], float]) -> Callable[[Scenario, str, float], bool]:
    return lambda sc, key, value: get(sc) == value


def _trajectory_carries(sc: Scenario, key: str, value: float) -> bool:
    return sc.trajectory == _traj_with(key, value)


# (section, key) -> (the values accepted, a sub-range inside them where acceptance is certain, does a built scenario
# carry the value). Values accepted on their own but refused in combination (an
# acceleration of 1e-300 m/s^2 makes a move longer than 10000 s) are not generated as "certain".
NUMERIC: dict[tuple[str, str], tuple[Callable[[float], bool], tuple[float, float], Any]] = {
    ("plant", "k"): (lambda v: v > 0, (1e-3, 1e9), _carries(lambda sc: sc.stage.plant.description["k"])),  # type: ignore[arg-type, return-value]
    ("plant", "m"): (lambda v: v > 0, (1e-3, 1e9), _carries(lambda sc: sc.stage.plant.description["m"])),  # type: ignore[arg-type, return-value]
    ("plant", "b"): (lambda v: v >= 0, (0.0, 1e9), _carries(lambda sc: sc.stage.plant.description["b"])),  # type: ignore[arg-type, return-value]
    ("controller", "kp"): (lambda v: 0 < v < 1e12, (1e-3, 1e11), _carries(lambda sc: sc.controller.kp)),
    ("controller", "fd_hz"): (lambda v: 1e-6 <= v < NYQ, (0.1, 4999.0), _carries(lambda sc: sc.controller.fd_hz)),
    ("controller", "fi_hz"): (lambda v: 1e-6 <= v < NYQ, (1e-3, 4999.0), _carries(lambda sc: sc.controller.fi_hz)),
    ("trajectory", "scan_time_s"): (lambda v: v > 0, (1e-3, 100.0), _trajectory_carries),
    ("trajectory", "a_max_m_s2"): (lambda v: v > 0, (1e-2, 1e6), _trajectory_carries),
    ("trajectory", "j_max_m_s3"): (lambda v: v > 0, (1e-1, 1e8), _trajectory_carries),
}
not_a_number = st.one_of(
    st.text(max_size=8),
    st.none(),
    st.booleans(),
    st.lists(st.integers(0, 9), max_size=2),
    st.dictionaries(st.sampled_from(["a", "k"]), st.integers(0, 9), max_size=1),
)


@st.composite
def mutated(draw: st.DrawFn) -> tuple[tuple[str, str], Any]:
    """One numeric key of BASE with a value that is certainly valid, out of range, or not a number."""
    path = draw(st.sampled_from(sorted(NUMERIC)))
    valid, (lo, hi), _ = NUMERIC[path]
    inside = st.floats(lo, hi) | st.integers(max(1, math.ceil(lo)), math.floor(hi))
    outside = st.floats(allow_nan=True, allow_infinity=True).filter(lambda v: not valid(v))
    return path, draw(
        st.one_of(inside, outside, st.integers(-(10**15), 0).filter(lambda v: not valid(v)), not_a_number)
    )


def _load_text(text: str, directory: Path) -> Scenario:
    """The file loader on ``text``: what a user's scenario file goes through."""
    path = directory / "scenario.yaml"
    path.write_text(text)
    return load_scenario(path)


def test_scenario_values_are_accepted_exactly_when_valid_and_refusals_name_the_key(tmp_path: Path) -> None:
    """A valid scenario file with one value mutated: loaded when the value is valid (and the scenario carries that
    value), refused with a ScenarioError naming the key otherwise; never another exception."""
    seen = Counter[str]()

    @given(case=mutated())
    @settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
    def check(case: tuple[tuple[str, str], Any]) -> None:
        (section, key), value = case
        data = {k: dict(v) for k, v in BASE.items()}
        data[section][key] = value
        text = yaml.safe_dump(data)
        loaded = safe_load(text)[section][key]  # the value as the loader reads it back (e.g. '1e3' is a number)
        valid, _, carries = NUMERIC[(section, key)]
        number = not isinstance(loaded, bool) and isinstance(loaded, int | float)
        try:
            sc = _load_text(text, tmp_path)
        except ScenarioError as exc:
            assert type(exc) is ScenarioError
            assert not (number and valid(float(loaded))), f"{section}.{key}={loaded!r} refused: {exc}"
            msg = str(exc)
            names = f"{section}.{key}:" if not number else f"{key}="
            assert names in msg, msg  # a non-number by its path, an out-of-range number by name=value
            seen["refused"] += 1
            return
        assert number and valid(float(loaded)), f"{section}.{key}={loaded!r} was accepted"
        assert carries(sc, key, float(loaded)), f"the scenario does not carry {section}.{key}={loaded!r}"
        seen["loaded"] += 1

    check()
    print(dict(seen))
    assert seen["loaded"] >= 50 and seen["refused"] >= 100, seen  # both outcomes are exercised, not only one


YAML_SCALARS = [".nan", "-.inf", ".inf", "1e3", "1.0e-3", "0x1F", "0o17", "~", "null", "yes", "on", "[1, 2]", "{k: 1}"]
YAML_SCALARS += ["!!python/name:os.system", "!!float 3", "!!str 3", "&a 1", "*a", "'12'", "12 # comment", "- 1"]
scalar_text = st.one_of(
    st.text(max_size=20),
    st.sampled_from(YAML_SCALARS),
    st.from_regex(r"[-+]?[0-9]{0,4}\.?[0-9]{1,4}([eE][-+]?[0-9]{1,3})?", fullmatch=True),
)
TEMPLATE = """plant:
  type: mass_damper
  k: {k}
  m: {m}
  b: 7.2
controller:
  lowpass: {{f_hz: 800.0, zeta: 0.7}}
  kp: {kp}
  fd_hz: 10.0
  fi_hz: 2.0
trajectory:
  type: scan_and_return
  scan_velocity_m_s: 0.1
  a_max_m_s2: 2.0
  j_max_m_s3: 200.0
  scan_time_s: {scan_time_s}
"""
TEXT_KEYS = {"k": "plant", "m": "plant", "kp": "controller", "scan_time_s": "trajectory"}
TEXT_DEFAULTS = {"k": "12.0", "m": "5.3", "kp": "5000.0", "scan_time_s": "0.2"}


def test_arbitrary_text_in_a_scenario_file_is_a_scenario_error_or_a_scenario(tmp_path: Path) -> None:
    """Arbitrary text where a value belongs in a scenario file: the loader returns a scenario or raises a
    ScenarioError (not YAML, a wrong type, out of range); when the text read as a value of the right key, the error
    names that key. Most examples reach the scenario validators (YAML that parses)."""
    seen = Counter[str]()

    @given(key=st.sampled_from(sorted(TEXT_KEYS)), text=scalar_text)
    @settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
    def check(key: str, text: str) -> None:
        doc = TEMPLATE.format(**{**TEXT_DEFAULTS, key: text})
        try:
            data = safe_load(doc)
        except yaml.YAMLError:
            data = None
        try:
            sc = _load_text(doc, tmp_path)
        except ScenarioError as exc:
            assert type(exc) is ScenarioError
            if data is None:
                assert "not valid YAML" in str(exc), str(exc)
                seen["not yaml"] += 1
                return
            seen["refused"] += 1
            section = TEXT_KEYS[key]
            same_shape = isinstance(data, dict) and set(data) == set(BASE) and set(data[section]) == set(BASE[section])
            if same_shape:  # the text was read as this key's value: the error is about this key
                assert re.search(rf"\b{key}\b", str(exc)), str(exc)
                seen["refused, naming the key"] += 1
            return
        assert data is not None, "a file that is not YAML loaded"
        value = data[TEXT_KEYS[key]][key]
        assert not isinstance(value, bool) and isinstance(value, int | float)
        assert {
            "k": lambda: sc.stage.plant.description["k"],
            "m": lambda: sc.stage.plant.description["m"],
            "kp": lambda: sc.controller.kp,
            "scan_time_s": lambda: sc.trajectory.durations_s[4],
        }[key]() == value
        seen["loaded"] += 1

    check()
    print(dict(seen))
    assert seen["refused, naming the key"] >= 150 and seen["loaded"] >= 20 and seen["not yaml"] >= 5, seen

"""Modal plants: the discrete response against python-control's own ZOH of the same transfer function, the
rigid-body line, the phase flip of a non-collocated mode, and the scenario section."""

from __future__ import annotations

import control
import numpy as np
import pytest

from ift_ros.core.model.modal import ModalStage, Mode, parse_modal_stage
from ift_ros.core.scenario import load_scenario, parse_scenario, safe_load
from ift_ros.errors import InvalidParameterError, ScenarioError

TS = 1e-4
STAGE = ModalStage(
    mass_kg=15.0,
    modes=(Mode(700.0, 0.02, 0.4), Mode(1800.0, 0.01, 0.3, collocated=False)),
    viscous_n_s_m=20.0,
    delay_s=2e-4,
)


def _reference_response(st: ModalStage, f_hz: np.ndarray) -> np.ndarray:
    """python-control: each term written out here, ZOH-discretised (the hold is linear, so the sum's image is the
    sum of the images), summed at ``z``, times ``z^-delay``."""
    s = control.tf("s")
    terms = [1.0 / (st.mass_kg * s**2 + st.viscous_n_s_m * s)]
    for md in st.modes:
        w = 2 * np.pi * md.f_hz
        terms.append((1 if md.collocated else -1) * md.gain / (st.mass_kg * (s**2 + 2 * md.damping * w * s + w**2)))
    z = np.exp(1j * 2 * np.pi * f_hz * TS)
    total = sum(np.asarray(control.c2d(g, TS, "zoh")(z)) for g in terms)
    return np.asarray(np.asarray(total) * z ** (-round(st.delay_s / TS)))


def test_discrete_response_matches_python_control_zoh() -> None:
    f = np.geomspace(2.0, 4900.0, 400)
    ours = STAGE.plant(TS).response(f)
    ref = _reference_response(STAGE, f)
    # python-control discretises 1/(m s^2 + c s) through polynomials whose coefficients nearly cancel near
    # Nyquist (5e-5 relative there, 3e-7 at 2 Hz): the tolerance covers that, a wrong sign or gain is O(1)
    assert np.max(np.abs(ours - ref) / np.abs(ref)) < 2e-4


def test_rigid_body_line_and_resonance_peak() -> None:
    st = ModalStage(mass_kg=20.0, modes=(Mode(640.0, 0.02, 0.5),))
    p = st.plant(TS)
    f = np.array([5.0])
    assert abs(p.response(f)[0]) * 20.0 * (2 * np.pi * 5.0) ** 2 == pytest.approx(1.0, rel=2e-3)
    # at the resonance the mode's term dominates: |g / (m 2 zeta w^2 j)| against the rigid body's 1/(m w^2)
    fr = np.array([640.0])
    ratio = abs(p.response(fr)[0]) * 20.0 * (2 * np.pi * 640.0) ** 2
    assert ratio == pytest.approx(np.hypot(1.0, 0.5 / (2 * 0.02)), rel=0.02)


def test_non_collocated_mode_flips_the_phase() -> None:
    f = np.array([500.0, 1500.0])
    col = ModalStage(10.0, (Mode(1000.0, 0.01, 0.4, True),)).plant(TS).response(f)
    non = ModalStage(10.0, (Mode(1000.0, 0.01, 0.4, False),)).plant(TS).response(f)
    zoh_lag = np.exp(-1j * np.pi * f * TS)  # the hold's half sample
    ph_col = np.degrees(np.angle(col / zoh_lag))
    ph_non = np.degrees(np.angle(non / zoh_lag))
    assert abs(abs(ph_col[0]) - 180.0) < 1.0 and abs(abs(ph_non[0]) - 180.0) < 1.0
    # between resonance (1000 Hz) and anti-resonance (1000/sqrt(0.6) = 1291 Hz) the non-collocated mode turns
    # the rigid body's -180 deg to about 0; above both, it is back at -180. The collocated one's anti-resonance
    # (1000/sqrt(1.4) = 845 Hz) comes first, so at 1150 Hz it is at -180 again.
    f_mid = np.array([1150.0])
    lag = np.exp(-1j * np.pi * f_mid * TS)
    mid = ModalStage(10.0, (Mode(1000.0, 0.01, 0.4, False),)).plant(TS).response(f_mid) / lag
    mid_col = ModalStage(10.0, (Mode(1000.0, 0.01, 0.4, True),)).plant(TS).response(f_mid) / lag
    assert abs(np.degrees(np.angle(mid))[0]) < 20.0
    assert abs(abs(np.degrees(np.angle(mid_col))[0]) - 180.0) < 5.0
    assert abs(abs(ph_col[1]) - 180.0) < 5.0 and abs(abs(ph_non[1]) - 180.0) < 5.0


@pytest.mark.parametrize(
    ("field", "value"),
    [("mass_kg", 0.0), ("viscous_n_s_m", -1.0), ("delay_s", 1.5e-4), ("delay_s", -1e-4)],
)
def test_bad_stage_is_refused(field: str, value: float) -> None:
    import dataclasses

    with pytest.raises(InvalidParameterError, match=field):
        dataclasses.replace(STAGE, **{field: value}).plant(TS)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("mode", "field"),
    [(Mode(4600.0, 0.01, 0.1), "f_hz"), (Mode(500.0, 0.0, 0.1), "damping"), (Mode(500.0, 0.01, -1.0), "gain")],
)
def test_bad_mode_is_refused(mode: Mode, field: str) -> None:
    with pytest.raises(InvalidParameterError, match=rf"modes\[0\]\.{field}"):
        ModalStage(10.0, (mode,)).plant(TS)


def test_scenario_section_parses_and_names_bad_keys() -> None:
    st = parse_modal_stage(safe_load("{type: modal, mass_kg: 3.0, modes: [{f_hz: 900, damping: 0.02, gain: 0.1}]}"))
    assert st == ModalStage(3.0, (Mode(900.0, 0.02, 0.1, True),))
    with pytest.raises(ScenarioError, match=r"plant\.modes\[0\]: unknown key\(s\) \['q'\]"):
        parse_modal_stage(safe_load("{type: modal, mass_kg: 3, modes: [{f_hz: 9, damping: .1, gain: 1, q: 1}]}"))
    with pytest.raises(ScenarioError, match=r"collocated: expected true or false"):
        bad = "{type: modal, mass_kg: 3, modes: [{f_hz: 9, damping: .1, gain: 1, collocated: 1}]}"
        parse_modal_stage(safe_load(bad))
    with pytest.raises(ScenarioError, match=r"plant\.mass_kg: required"):
        parse_modal_stage(safe_load("{type: modal}"))
    text = """
plant: {type: modal, mass_kg: 2.0, modes: [{f_hz: 800, damping: 0.02, gain: 0.2}], delay_s: 3.0e-5}
controller: {lowpass: {f_hz: 800, zeta: 0.7}, kp: 5.0e3, fd_hz: 10, fi_hz: 2}
trajectory: {type: scan_and_return, scan_velocity_m_s: 0.1, a_max_m_s2: 2, j_max_m_s3: 200, scan_time_s: 0.2}
"""
    with pytest.raises(ScenarioError, match="delay_s"):
        parse_scenario(safe_load(text))


@pytest.mark.parametrize("name", ["modal_stage_low_mode", "modal_stage_noncollocated"])
def test_shipped_modal_stage_starts_safe_and_unnotched(name: str) -> None:
    sc = load_scenario(name)
    assert sc.controller.notches == ()
    # judged with python-control alone: the controller as a continuous PID x LP, Tustin-discretised
    p = sc.controller
    s = control.tf("s")
    wd, wi, wl = 2 * np.pi * p.fd_hz, 2 * np.pi * p.fi_hz, 2 * np.pi * p.lowpass.f_hz
    c = p.kp * wl**2 / wd * (s**2 + wd * s + wd * wi) / (s * (s**2 + 2 * p.lowpass.zeta * wl * s + wl**2))
    cd = control.c2d(c, TS, "tustin")
    f = np.geomspace(1.0, 4990.0, 20000)
    z = np.exp(1j * 2 * np.pi * f * TS)
    s_db = -20 * np.log10(np.abs(1 + cd(z) * sc.stage.plant.response(f)))
    assert np.max(s_db) < 6.0 - 1.0  # well inside S_b = 6 dB
    ss = sc.stage.plant.ss
    loop = control.feedback(control.ss(ss.a, ss.b[:, None], ss.c[None, :], 0.0, TS) * cd, 1)
    assert np.max(np.abs(control.poles(loop))) < 1.0
    assert sc.campaign.feedback.bound.sb_db == 6.0

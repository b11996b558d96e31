"""One declaration per setting: checks, flat names and scenario parsing derived from field metadata."""

from __future__ import annotations

import dataclasses
import math

import pytest

from ift_ros.core.declare import NYQUIST, Setting, flat_declared, flat_values, from_flat, from_mapping
from ift_ros.core.model.controllers import PAPER1_LOWPASS, PAPER1_NOTCHES, ControllerParams, RippleCompensation
from ift_ros.core.tune.campaign import CampaignSettings
from ift_ros.core.tune.ift import FeedbackSettings, SensitivityBound
from ift_ros.errors import InvalidParameterError, ScenarioError


@pytest.mark.parametrize(
    ("setting", "value", "ok"),
    [
        (Setting("x", lo=0.0, hi=20.0), 0.0, True),
        (Setting("x", lo=0.0, hi=20.0), 20.0, True),
        (Setting("x", lo=0.0, hi=20.0, lo_open=True), 0.0, False),
        (Setting("x", lo=0.0, hi=20.0, hi_open=True), 20.0, False),
        (Setting("x", lo=0.0, hi=20.0), math.nan, False),
        (Setting("x", lo=0.0), math.inf, False),
        (Setting("x", lo=0.0, lo_open=True, allow_inf=True), math.inf, True),
        (Setting("x", lo=0.0, hi=NYQUIST, hi_open=True), 4999.0, True),
        (Setting("x", lo=0.0, hi=NYQUIST, hi_open=True), 5000.0, False),
        (Setting("x"), True, False),
        (Setting("x"), "1", False),
    ],
)
def test_a_double_is_checked_against_its_declared_range(setting: Setting, value: object, ok: bool) -> None:
    s = dataclasses.replace(setting, kind="double")
    if ok:
        assert s.check("x", value, nyquist_hz=5000.0) == value
    else:
        with pytest.raises(InvalidParameterError) as err:
            s.check("x", value, nyquist_hz=5000.0)
        assert err.value.name == "x"


def test_the_rule_reads_as_written() -> None:
    eps = dataclasses.replace(Setting("accepted violation", unit="dB", lo=0.0, hi=20.0), kind="double")
    assert eps.allowed() == "must lie in [0, 20] dB"
    assert eps.text() == "accepted violation, dB, in [0, 20]"
    fd = Setting("corner", unit="Hz", lo=0.0, hi=NYQUIST, lo_open=True, hi_open=True)
    assert fd.allowed(5000.0) == "must lie in (0, 5000) Hz (below Nyquist)"


def test_the_controllers_flat_names_are_its_ros_parameters_in_order() -> None:
    names = [f.name for f in flat_declared(ControllerParams)]
    assert names == [
        "kp",
        "fd_hz",
        "fi_hz",
        "lp_f_hz",
        "lp_zeta",
        "notch_fz_hz",
        "notch_zeta_z",
        "notch_fp_hz",
        "notch_zeta_p",
        "ff_acc",
        "ff_vel",
        "ff_snap",
        "ff_jerk",
        "ripple_enabled",
        "ripple_kc",
        "ripple_w0_rad_per_m",
        "ripple_a",
        "ripple_b",
        "ripple_gamma0",
        "ripple_gamma1",
    ]


def test_flat_values_round_trip_a_controller() -> None:
    ripple = RippleCompensation(kc=2.0, w0_rad_per_m=100.0, a=(0.1, 0.2), b=(0.3, 0.4), gamma0=0.5, gamma1=0.6)
    p = ControllerParams(8e6, 80.0, 20.0, PAPER1_LOWPASS, PAPER1_NOTCHES[:2], ff_acc=18.5, ripple=ripple)
    values = flat_values(p)
    assert values["notch_fz_hz"] == [1100.0, 430.0] and values["ripple_enabled"] is True
    assert from_flat(ControllerParams, values, ts_s=p.ts_s, notch_gain=p.notch_gain) == p
    off = flat_values(dataclasses.replace(p, ripple=None))
    assert off["ripple_enabled"] is False and off["ripple_kc"] == 1.0 and off["ripple_a"] == []  # declared defaults


def test_flat_arrays_of_one_group_must_agree_in_length() -> None:
    p = ControllerParams(8e6, 80.0, 20.0, PAPER1_LOWPASS, PAPER1_NOTCHES[:2])
    values = {**flat_values(p), "notch_zeta_p": [0.2]}
    with pytest.raises(InvalidParameterError) as err:
        from_flat(ControllerParams, values, ts_s=p.ts_s)
    assert err.value.name == "notch_zeta_p" and "one entry per notch" in err.value.allowed


def test_a_scenario_section_is_parsed_strictly_from_the_declaration() -> None:
    fb = from_mapping(
        FeedbackSettings,
        {"sb_db": 7.5, "epsilon_db": 0.3},
        "tuning.feedback",
        parsers={"bound": SensitivityBound.parse},
    )
    assert fb.bound == SensitivityBound(7.5) and fb.epsilon_db == 0.3 and fb.alpha_m2 == 1e-17  # the declared default
    with pytest.raises(ScenarioError, match=r"tuning\.feedback: unknown key\(s\) \['sb'\]"):
        from_mapping(FeedbackSettings, {"sb": 7.5}, "tuning.feedback")
    with pytest.raises(ScenarioError, match=r"tuning\.feedback\.epsilon_db=25\.0 is invalid: must lie in \[0, 20\]"):
        from_mapping(FeedbackSettings, {"epsilon_db": 25.0}, "tuning.feedback")
    with pytest.raises(ScenarioError, match=r"tuning\.feedback\.gamma0: expected a number, got 'x'"):
        from_mapping(FeedbackSettings, {"gamma0": "x"}, "tuning.feedback")


def test_campaign_settings_flatten_with_sections() -> None:
    names = [f.name for f in flat_declared(CampaignSettings)]
    assert names[:4] == ["mode", "iterations", "feedback.sb_db", "feedback.epsilon_db"]
    assert "feedforward.gamma" in names and "ripple.ridge" in names
    s = CampaignSettings()
    assert from_flat(CampaignSettings, flat_values(s)) == s

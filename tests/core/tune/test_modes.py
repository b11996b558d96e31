"""The campaign mode: one type, every list of choices derived from it."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from ift_ros.core.tune.campaign import CampaignSettings
from ift_ros.core.tune.modes import CAMPAIGN_MODES, GATED_MODES, SINGLE_MODES, CampaignMode
from ift_ros.errors import InvalidParameterError

TUNE_SRV = Path(__file__).resolve().parents[3] / "msgs_spec" / "ift_ros_msgs" / "srv" / "Tune.srv"


def test_the_modes_are_those_the_tune_interface_lists() -> None:
    line = next(x for x in TUNE_SRV.read_text().splitlines() if x.startswith("string mode"))
    listed = re.search(r"tunes: (.*?);", line)
    assert listed is not None, line
    assert tuple(m.strip() for m in listed.group(1).split("|")) == CAMPAIGN_MODES


def test_a_mode_is_its_text() -> None:
    assert CampaignMode("feedforward+feedback") is CampaignMode.COMBINED
    text: str = "autotune"  # what a request or a file carries, compared as the code compares it
    assert text == CampaignMode.AUTOTUNE and f"{CampaignMode.RIPPLE}" == "ripple"
    assert {"feedback": 1}[CampaignMode.FEEDBACK] == 1  # hashes as its text
    assert json.dumps([CampaignMode.FEEDFORWARD]) == '["feedforward"]'
    assert all(type(m) is str for m in (*CAMPAIGN_MODES, *GATED_MODES, *SINGLE_MODES))  # plain values, serialisable


def test_the_gated_modes_are_those_that_change_the_feedback_loop() -> None:
    assert GATED_MODES == ("feedback", "feedforward+feedback", "autotune")
    assert SINGLE_MODES == ("feedback", "feedforward", "ripple")


def test_settings_take_each_mode_and_refuse_another() -> None:
    for m in CampaignMode:
        assert CampaignSettings(mode=m.value).mode == m
    with pytest.raises(InvalidParameterError, match="mode"):
        CampaignSettings(mode="feedback+feedforward")

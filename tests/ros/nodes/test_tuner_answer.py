"""What the tuner answers of a campaign, from hand-built results: the names and final values it reports, and its
message, against values and lines written out here."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ift_ros.core.scenario import load_scenario
from ift_ros.core.tune.precedence import resolve
from ift_ros.core.tune.tuning import CampaignResult, TuningStep
from ift_ros.ros.nodes.tuner_answer import final_parameters, summary, with_promise

SC = load_scenario("wafer_stage")


def _step(i: int, names: tuple[str, ...], rho: list[float], rho_next: list[float]) -> TuningStep:
    z = np.zeros(len(names))
    return TuningStep(i, names, np.array(rho), np.array(rho_next), 0.0, 0.0, z, np.eye(len(names)))


def test_feedback_reports_its_parameters_as_the_final_set_has_them() -> None:
    final = dataclasses.replace(SC.controller, kp=9.0e6, fd_hz=75.0)
    result = CampaignResult("feedback", (), SC.controller, final)
    names, values = final_parameters(result, SC.campaign)
    assert names == ["kp", "fd_hz", "fi_hz"]
    assert list(values) == [9.0e6, 75.0, SC.controller.fi_hz]


def test_a_combined_campaign_reports_its_parts_in_order_with_their_last_values() -> None:
    steps = (
        _step(0, ("ff_acc", "ff_vel"), [18.0, 0.0], [18.5, 0.25]),
        _step(1, ("kp",), [8.0e6], [8.5e6]),
    )
    result = CampaignResult("feedforward+feedback", steps, SC.controller, SC.controller)
    settings = dataclasses.replace(SC.campaign, mode="feedforward+feedback")
    names, values = final_parameters(result, settings)
    assert names == ["ff_acc", "ff_vel", "kp"] and list(values) == [18.5, 0.25, 8.5e6]


def test_autotune_reports_what_it_refined_of_its_final_set() -> None:
    final = SC.controller
    assert len(final.notches) == 1
    result = CampaignResult("autotune", (), final, final)
    names, values = final_parameters(result, dataclasses.replace(SC.campaign, mode="autotune"))
    notch = final.notches[0]
    assert names == ["kp", "fd_hz", "fi_hz", "notch1.fz_hz", "notch1.fp_hz"]
    assert list(values) == [final.kp, final.fd_hz, final.fi_hz, notch.fz_hz, notch.fp_hz]


def test_the_message_says_how_it_stopped_the_final_values_and_the_note() -> None:
    result = CampaignResult("feedback", (_step(0, ("kp",), [1.0], [2.0]),), SC.controller, SC.controller)
    kw = {"elapsed_s": 1.234, "notch_gain": "literal", "autotune": None}
    got = summary(result, ["kp"], [1.23456789], mode="feedback", note="unconstrained", **kw)  # type: ignore[arg-type]
    assert got == (
        "completed: 1 iterations in 1.23 s, final {'kp': 1.234568}; eq. (30) notch gain read literal; unconstrained"
    )
    got = summary(result, ["ff_acc"], [18.5], mode="feedforward", note="", **kw)  # type: ignore[arg-type]
    assert got == "completed: 1 iterations in 1.23 s, final {'ff_acc': 18.5}"


@pytest.mark.parametrize(("mode", "gated"), [("feedback", True), ("autotune", True), ("feedforward", False)])
def test_a_gated_campaign_names_the_settings_it_promises(mode: str, gated: bool) -> None:
    resolved = resolve(SC.campaign, SC.campaign_keys, request={"mode": mode})
    got = with_promise(resolved, "note")
    if not gated:
        assert got == "note"
        return
    assert got.startswith("feedback.sb_db 9.5 dB (scenario), feedback.epsilon_db 0.5 (scenario), ")
    assert got.endswith("; note") and ("placement.margin_db" in got) == (mode == "autotune")
    assert with_promise(resolved, "") == got.removesuffix("; note")

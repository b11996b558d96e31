"""The tuner's campaign topics on stand-in publishers: the fields of each message against values written out here,
the action's feedback for running progress only, and every message counted on its own topic for the bag."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from builtin_interfaces.msg import Time

from ift_ros.core.records import from_yaml
from ift_ros.core.scenario import load_scenario
from ift_ros.core.tune.tuning import TuningStep
from ift_ros.ros.nodes.campaign_feed import CampaignFeed

pytestmark = pytest.mark.ros


def _feed() -> tuple[CampaignFeed, dict[str, list[Any]], list[str]]:
    sent: dict[str, list[Any]] = {"progress": [], "campaign": [], "sensitivity": []}
    counted: list[str] = []

    def pub(name: str) -> Any:
        return SimpleNamespace(topic_name=f"/x/tuner/{name}", publish=sent[name].append)

    feed = CampaignFeed(
        progress=pub("progress"),
        info=pub("campaign"),
        sensitivity=pub("sensitivity"),
        stamp=lambda: Time(sec=12, nanosec=34),
        count=counted.append,
    )
    return feed, sent, counted


def test_progress_carries_the_step_and_only_running_progress_is_feedback() -> None:
    feed, sent, counted = _feed()
    feedback: list[Any] = []
    feed.feedback = feedback.append
    step = TuningStep(2, ("kp",), np.array([8e6]), np.array([9e6]), 1e-12, 2e-12, np.zeros(1), np.eye(1), note="ok")
    feed.progress("c1", "feedback", 10, step, "running", "ok", bag="/bags/c1")
    feed.progress("c1", "feedback", -1, None, "failed", "no stage", iteration=3)
    first, last = sent["progress"]
    assert (first.campaign_id, first.mode, first.iterations_total, first.iteration, first.state) == (
        "c1",
        "feedback",
        10,
        3,
        "running",
    )
    assert (first.bag_path, first.message, list(first.record.parameters_next)) == ("/bags/c1", "ok", [9e6])
    assert (first.stamp.sec, first.stamp.nanosec) == (12, 34)
    assert (last.iterations_total, last.iteration, last.state, last.bag_path) == (0, 3, "failed", "")
    assert feedback == [first]
    assert counted == ["/x/tuner/progress", "/x/tuner/progress"]


def test_the_campaign_info_holds_its_settings_sources_and_starting_controller() -> None:
    sc = load_scenario("wafer_stage")
    feed, sent, counted = _feed()
    feed.info("c1", sc.campaign, {"iterations": "request"}, sc.controller, sc.trajectory, "/bags/c1")
    (m,) = sent["campaign"]
    settings = from_yaml(m.settings_yaml)
    assert (m.campaign_id, m.mode, m.bag_path, m.first_experiment_id) == (
        "c1",
        "feedback",
        "/bags/c1",
        sc.campaign.first_experiment_id,
    )
    assert settings["sources"] == {"iterations": "request"} and settings["iterations"] == sc.campaign.iterations
    assert settings["controller"]["notch_gain"] == "literal"
    assert (m.initial.kp, m.initial.fd_hz, m.initial.fi_hz) == (8.0e6, 80.0, 20.0)  # wafer_stage.yaml's
    assert counted == ["/x/tuner/campaign"] and sent["progress"] == [] and sent["sensitivity"] == []

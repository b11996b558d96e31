"""How many steps a campaign of each mode makes: what the progress and the study's "completed" count against."""

from __future__ import annotations

from ift_ros.core.tune.autotune import AutotuneSettings
from ift_ros.core.tune.campaign import CampaignSettings


def test_an_autotune_campaign_counts_its_feedforward_parts() -> None:
    assert CampaignSettings(mode="autotune", iterations=12).total_iterations == 12 + 4 + 2
    at = AutotuneSettings(feedforward_before=0, feedforward_after=3)
    assert CampaignSettings(mode="autotune", iterations=5, autotune=at).total_iterations == 8


def test_the_other_modes_count_their_parts() -> None:
    assert CampaignSettings(mode="feedback", iterations=7).total_iterations == 7
    assert CampaignSettings(mode="feedforward", iterations=3).total_iterations == 3
    combined = CampaignSettings(mode="feedforward+feedback", iterations=7, feedforward_before=2, feedforward_after=1)
    assert combined.total_iterations == 10

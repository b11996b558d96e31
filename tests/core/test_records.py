"""Campaign settings and trajectories survive the trip through YAML exactly (what a bag stores)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ift_ros.core.records import (
    campaign_from_dict,
    campaign_to_dict,
    from_yaml,
    to_yaml,
    trajectory_from_dict,
    trajectory_to_dict,
)
from ift_ros.core.scenario import load_scenario, shipped_scenarios
from ift_ros.core.tune.ift import SensitivityBound
from ift_ros.errors import ScenarioError


@pytest.mark.parametrize("name", shipped_scenarios())
def test_round_trip(name: str) -> None:
    sc = load_scenario(name)
    assert campaign_from_dict(from_yaml(to_yaml(campaign_to_dict(sc.campaign)))) == sc.campaign
    traj = trajectory_from_dict(from_yaml(to_yaml(trajectory_to_dict(sc.trajectory))))
    assert traj == sc.trajectory
    t = np.linspace(0, sc.trajectory.duration_s, 1001)
    np.testing.assert_array_equal(traj.sample(t).acc_m_s2, sc.trajectory.sample(t).acc_m_s2)


def test_frequency_dependent_bound_round_trips() -> None:
    sc = load_scenario("wafer_stage")
    fb = dataclasses.replace(sc.campaign.feedback, bound=SensitivityBound(((10.0, 6.0), (1000.0, 9.5))))
    s = dataclasses.replace(sc.campaign, feedback=fb)
    assert campaign_from_dict(from_yaml(to_yaml(campaign_to_dict(s)))) == s


def test_autotune_settings_round_trip_and_an_older_record_has_their_defaults() -> None:
    from ift_ros.core.tune.autotune import AutotuneSettings
    from ift_ros.core.tune.placement import PlacementSettings

    sc = load_scenario("modal_stage_low_mode")
    s = dataclasses.replace(
        sc.campaign,
        autotune=dataclasses.replace(sc.campaign.autotune, notch_travel=0.05, tune_notches=False),
        placement=dataclasses.replace(sc.campaign.placement, margin_db=1.25, max_notches=2),
    )
    assert campaign_from_dict(from_yaml(to_yaml(campaign_to_dict(s)))) == s
    older = campaign_to_dict(s)
    del older["autotune"], older["placement"]
    back = campaign_from_dict(older)
    assert back.autotune == AutotuneSettings() and back.placement == PlacementSettings()


def test_garbage_is_refused() -> None:
    with pytest.raises(ScenarioError):
        campaign_from_dict({"mode": "feedback"})
    with pytest.raises(ScenarioError):
        trajectory_from_dict({"name": "x"})
    with pytest.raises(ScenarioError):
        from_yaml("- a list")

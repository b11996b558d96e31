"""What each node may know of a scenario, as separate views, so that the tuner cannot reach the plant.

:func:`tuner_view` returns the trajectory (the tuner knows what it commands), the controller structure and the
tuning settings, and nothing else: no plant, disturbance, ripple or interlock model. The tuner node builds its
executor from this view only; the plant stays in the stage. :func:`orchestrator_view` is the FRF experiment
design the orchestrator needs.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ift_ros.core.emulate.rig import FrfSettings
from ift_ros.core.model.controllers import ControllerParams
from ift_ros.core.model.reference import ReferenceSpec
from ift_ros.core.model.trajectories import JerkProfile
from ift_ros.core.scenario import load_scenario
from ift_ros.core.tune.campaign import CampaignSettings
from ift_ros.core.tune.safety import GateSettings


@dataclass(frozen=True)
class TunerView:
    """The parts of a scenario a tuner may use.

    Attributes
    ----------
    name : str
        Scenario name.
    ts_s : float
        Sample time of the controller, s.
    trajectory : JerkProfile
        The tuning reference.
    controller : ControllerParams
        The scenario's initial controller (its structure: notches, low-pass, ripple harmonics).
    campaign : CampaignSettings
        Tuning settings (the tuner's ``tuning.*`` parameters start from them; a ``Tune`` request overrides some).
    campaign_keys : frozenset of str
        The tuning settings the scenario file sets (the others are the declared defaults).
    """

    name: str
    ts_s: float
    trajectory: JerkProfile
    controller: ControllerParams
    campaign: CampaignSettings
    campaign_keys: frozenset[str] = frozenset()


@dataclass(frozen=True)
class OrchestratorView:
    """The parts of a scenario the orchestrator uses: the FRF experiment design, the sample time (s) and the
    reference by its parameters (what every experiment request carries; None: the stage's own)."""

    name: str
    ts_s: float
    frf: FrfSettings
    reference: ReferenceSpec | None = None


def tuner_view(scenario: str | Path) -> TunerView:
    """Load ``scenario`` (file or shipped name) and keep only what a tuner may know."""
    sc = load_scenario(scenario)
    return TunerView(sc.name, sc.controller.ts_s, sc.trajectory, sc.controller, sc.campaign, sc.campaign_keys)


def orchestrator_view(scenario: str | Path) -> OrchestratorView:
    """Load ``scenario`` and keep the FRF experiment settings."""
    sc = load_scenario(scenario)
    return OrchestratorView(sc.name, sc.stage.ts_s, sc.frf, sc.reference)


def controller_view(scenario: str | Path) -> tuple[ControllerParams, GateSettings]:
    """The scenario's initial controller and its safety gate's settings, for the controller node."""
    sc = load_scenario(scenario)
    return sc.controller, sc.gate

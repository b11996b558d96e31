"""Plain-data (YAML/JSON-able) forms of the campaign's inputs, so a bag can say exactly how it was tuned.

``campaign_to_dict``/``campaign_from_dict`` and ``trajectory_to_dict``/``trajectory_from_dict`` round-trip
exactly (floats are written with ``repr`` precision by the YAML dumper).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import yaml

from ift_ros.core.model.controllers import NOTCH_GAINS, ControllerParams
from ift_ros.core.model.trajectories import JerkProfile, Phase, SnapProfile
from ift_ros.core.tune.autotune import AutotuneSettings
from ift_ros.core.tune.campaign import CampaignSettings
from ift_ros.core.tune.ff_tuning import FeedforwardSettings
from ift_ros.core.tune.ift import FeedbackSettings, SensitivityBound
from ift_ros.core.tune.placement import PlacementSettings
from ift_ros.core.tune.ripple_tuning import RippleSettings
from ift_ros.errors import ScenarioError


def _plain(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: _plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple | list):
        return [_plain(x) for x in obj]
    return obj


def campaign_to_dict(settings: CampaignSettings) -> dict[str, Any]:
    """All tuner settings as plain data."""
    out: dict[str, Any] = _plain(settings)
    sb = settings.feedback.bound.sb_db
    out["feedback"]["bound"] = {"sb_db": [list(p) for p in sb] if isinstance(sb, tuple) else sb}
    return out


def structure_to_dict(params: ControllerParams) -> dict[str, Any]:
    """What a campaign record must say of the controller beyond its parameters: eq. (30)'s reading."""
    return {"notch_gain": params.notch_gain}


def structure_notch_gain(record: dict[str, Any]) -> str:
    """The eq. (30) reading a campaign record's ``controller`` entry (:func:`structure_to_dict`) names; a record
    from before the option has none and used the printed reading, ``"literal"``."""
    controller = record.get("controller")
    gain = controller.get("notch_gain", "literal") if isinstance(controller, dict) else "literal"
    if gain not in NOTCH_GAINS:
        raise ScenarioError(f"not a campaign settings record: controller.notch_gain {gain!r} not in {NOTCH_GAINS}")
    return str(gain)


def _tuplify(v: Any) -> Any:
    return tuple(_tuplify(x) for x in v) if isinstance(v, list) else v


def campaign_from_dict(d: dict[str, Any]) -> CampaignSettings:
    """Inverse of :func:`campaign_to_dict`."""
    try:
        fb = dict(d["feedback"])
        bound = fb.pop("bound")["sb_db"]
        fb = {k: _tuplify(v) for k, v in fb.items()}
        # absent from records written before a notch's frequencies needed asking for: they ran allowed
        fb.setdefault("notch_frequencies", True)
        at = {k: _tuplify(v) for k, v in d.get("autotune", {}).items()}
        if at:  # absent from records written before the exact regressors: paper 2's ran
            at.setdefault("feedforward_regressor", "paper")
        return CampaignSettings(
            mode=d["mode"],
            iterations=int(d["iterations"]),
            first_experiment_id=int(d["first_experiment_id"]),
            feedback=FeedbackSettings(bound=SensitivityBound(_tuplify(bound)), **fb),
            feedforward=FeedforwardSettings(**{k: _tuplify(v) for k, v in d["feedforward"].items()}),
            ripple=RippleSettings(**{k: _tuplify(v) for k, v in d["ripple"].items()}),
            # absent from records written before the combined mode existed: its defaults
            feedforward_before=int(d.get("feedforward_before", 3)),
            feedforward_after=int(d.get("feedforward_after", 2)),
            # absent from records written before autotune existed: its defaults
            autotune=AutotuneSettings(**at),
            placement=PlacementSettings(**{k: _tuplify(v) for k, v in d.get("placement", {}).items()}),
        )
    except (KeyError, TypeError) as exc:
        raise ScenarioError(f"not a campaign settings record: {exc}") from None


def trajectory_to_dict(traj: JerkProfile) -> dict[str, Any]:
    """A trajectory as its segments (constant-jerk; constant-snap with ``snaps_m_s4``) and named phases."""
    out: dict[str, Any] = {
        "name": traj.name,
        "p0_m": traj.p0_m,
        "durations_s": list(traj.durations_s),
        "jerks_m_s3": list(traj.jerks_m_s3),
        "phases": [[p.name, p.t0_s, p.t1_s] for p in traj.phases],
    }
    if isinstance(traj, SnapProfile):
        out["snaps_m_s4"] = list(traj.snaps_m_s4)
    return out


def trajectory_from_dict(d: dict[str, Any]) -> JerkProfile:
    """Inverse of :func:`trajectory_to_dict`."""
    try:
        args = (
            tuple(float(x) for x in d["durations_s"]),
            tuple(float(x) for x in d["jerks_m_s3"]),
            tuple(Phase(str(n), float(a), float(b)) for n, a, b in d["phases"]),
            float(d["p0_m"]),
            str(d["name"]),
        )
        if "snaps_m_s4" in d:
            return SnapProfile(*args, snaps_m_s4=tuple(float(x) for x in d["snaps_m_s4"]))
        return JerkProfile(*args)
    except (KeyError, TypeError, ValueError) as exc:
        raise ScenarioError(f"not a trajectory record: {exc}") from None


def to_yaml(data: dict[str, Any]) -> str:
    return yaml.safe_dump(data, sort_keys=False)


def from_yaml(text: str) -> dict[str, Any]:
    out = yaml.safe_load(text)
    if not isinstance(out, dict):
        raise ScenarioError("record is not a mapping")
    return out

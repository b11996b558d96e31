"""Scenario files: a testbed (plant, disturbances, ripple, cable, interlocks), a controller, a reference and
tuning settings, as YAML. A user writes a new stage without touching code.

Parsing is safe (``yaml.safe_load``: no object construction from tags) and strict: an unknown key, a wrong type or
an out-of-range value is a :class:`~ift_ros.errors.ScenarioError` that names the key path.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from ift_ros.core.declare import declared, from_mapping
from ift_ros.core.emulate.rig import FrfSettings, InProcessRig
from ift_ros.core.emulate.simulate import Interlocks
from ift_ros.core.emulate.testbed import SimulatedTestbed, StageModel
from ift_ros.core.identify.resonances import welch_averages
from ift_ros.core.model.controllers import PRESETS, ControllerParams, feedback_names
from ift_ros.core.model.disturbances import CableForce, DisturbanceModel, ForceRipple, NoiseComponent
from ift_ros.core.model.modal import modal_plant_from_scenario
from ift_ros.core.model.plants import TS_DEFAULT_S, DiscretePlant, from_continuous_tf, mass_damper, wafer_stage_eq27
from ift_ros.core.model.reference import DEFAULTS, REQUIRED, TRAJECTORY_TYPES, ReferenceSpec
from ift_ros.core.model.trajectories import JerkProfile
from ift_ros.core.tune.campaign import CampaignSettings
from ift_ros.core.tune.ift import SensitivityBound
from ift_ros.core.tune.safety import GateSettings
from ift_ros.errors import IftRosError, ScenarioError

MAX_SCENARIO_BYTES = 1 << 20


class _SafeLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that also reads YAML 1.2 floats such as ``4.42e9`` (PyYAML's YAML 1.1 rules
    would read them as strings)."""


_SafeLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
        |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
        |\.[0-9][0-9_]*(?:[eE][-+]?[0-9]+)?
        |[-+]?\.(?:inf|Inf|INF)
        |\.(?:nan|NaN|NAN))$""",
        re.X,
    ),
    list("-+0123456789."),
)


def safe_load(text: str) -> Any:
    """Parse YAML without constructing arbitrary objects (no ``!!python`` tags)."""
    return yaml.load(text, Loader=_SafeLoader)


@dataclass(frozen=True)
class Scenario:
    """A loaded scenario: everything needed to build a testbed and run a campaign."""

    name: str
    description: str
    stage: StageModel
    controller: ControllerParams
    trajectory: JerkProfile
    frf: FrfSettings
    campaign: CampaignSettings
    gate: GateSettings = field(default_factory=GateSettings)
    """The controller's safety gate (section ``safety``)."""
    campaign_keys: frozenset[str] = frozenset()
    """The tuning settings the file sets (dotted keys under ``tuning``); the others are the declared defaults."""
    source: str = ""
    reference: ReferenceSpec | None = None
    """The trajectory by its parameters (what an experiment request carries); None for a scenario built in code
    from a profile alone."""

    def testbed(self) -> SimulatedTestbed:
        """A fresh emulated testbed with the scenario's initial controller."""
        return SimulatedTestbed(self.stage, self.trajectory, self.controller)

    def rig(self) -> InProcessRig:
        return InProcessRig(self.testbed(), self.frf)


def _take(d: Mapping[str, Any], path: str, allowed: set[str]) -> dict[str, Any]:
    if not isinstance(d, Mapping):
        raise ScenarioError(f"{path}: expected a mapping, got {type(d).__name__}")
    unknown = set(d) - allowed
    if unknown:
        raise ScenarioError(f"{path}: unknown key(s) {sorted(unknown)}; allowed: {sorted(allowed)}")
    return dict(d)


def _num(d: Mapping[str, Any], key: str, path: str, default: float | None = None) -> float:
    if key not in d or d[key] is None:
        if default is None:
            raise ScenarioError(f"{path}.{key}: required")
        return default
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ScenarioError(f"{path}.{key}: expected a number, got {v!r}")
    return float(v)


def _floats(d: Mapping[str, Any], key: str, path: str) -> tuple[float, ...]:
    v = d.get(key, [])
    if not isinstance(v, list) or any(isinstance(x, bool) or not isinstance(x, int | float) for x in v):
        raise ScenarioError(f"{path}.{key}: expected a list of numbers, got {v!r}")
    return tuple(float(x) for x in v)


def _fields(cls: type) -> set[str]:
    return {f.name for f in dataclasses.fields(cls)}


def _plant(d: Mapping[str, Any], ts: float) -> DiscretePlant:
    kind = d.get("type") if isinstance(d, Mapping) else None
    if kind == "wafer_stage_eq27":
        d = _take(d, "plant", {"type", "beta", "omega_n_rad_s", "damping"})
        return wafer_stage_eq27(
            beta=_num(d, "beta", "plant", 4.42e9),
            omega_n_rad_s=_num(d, "omega_n_rad_s", "plant", 6.6e3),
            damping=_num(d, "damping", "plant", 0.0),
            ts_s=ts,
        )
    if kind == "mass_damper":
        d = _take(d, "plant", {"type", "k", "m", "b"})
        return mass_damper(k=_num(d, "k", "plant"), m=_num(d, "m", "plant"), b=_num(d, "b", "plant"), ts_s=ts)
    if kind == "transfer_function":
        d = _take(d, "plant", {"type", "num_s", "den_s", "name"})
        return from_continuous_tf(
            list(_floats(d, "num_s", "plant")),
            list(_floats(d, "den_s", "plant")),
            ts_s=ts,
            name=str(d.get("name", "custom")),
        )
    if kind == "modal":
        return modal_plant_from_scenario(d, ts)
    raise ScenarioError(
        f"plant.type: {kind!r} is not one of 'wafer_stage_eq27', 'mass_damper', 'transfer_function', 'modal'"
    )


def _controller(d: Mapping[str, Any], ts: float) -> ControllerParams:
    d = dict(_take(d, "controller", {"preset", "notch_gain"} | {x.key for x in declared(ControllerParams)}))
    preset = d.pop("preset", None)
    if preset is not None and preset not in PRESETS:
        raise ScenarioError(f"controller.preset: {preset!r} is not one of {sorted(PRESETS)}")
    fixed: dict[str, Any] = {"ts_s": ts, "notch_gain": str(d.pop("notch_gain", "literal"))}
    if preset:
        fixed["lowpass"], fixed["notches"] = PRESETS[preset]
    elif "lowpass" not in d:
        raise ScenarioError("controller: needs a preset or a lowpass")
    return from_mapping(ControllerParams, d, "controller", **fixed)  # type: ignore[no-any-return]


def _reference(d: Mapping[str, Any]) -> ReferenceSpec:
    """The reference by its parameters (:class:`~ift_ros.core.model.reference.ReferenceSpec`, a key left out
    taking its default): third order (constant-jerk segments), or fourth order (constant-snap segments,
    :func:`~ift_ros.core.model.trajectories.snap_limited`) when ``s_max_m_s4`` (m/s^4, > 0) is given."""
    kind = d.get("type") if isinstance(d, Mapping) else None
    if kind not in TRAJECTORY_TYPES:
        raise ScenarioError(f"trajectory.type: {kind!r} is not one of 'point_to_point', 'scan_and_return'")
    d = _take(d, "trajectory", {"type", *REQUIRED, *DEFAULTS[kind]})
    if d.get("s_max_m_s4") is not None and not _num(d, "s_max_m_s4", "trajectory") > 0.0:
        raise ScenarioError(f"trajectory.s_max_m_s4: {d['s_max_m_s4']!r} must be finite and > 0")
    numbers = {k: _num(d, k, "trajectory", DEFAULTS[kind].get(k)) for k in (*REQUIRED, *DEFAULTS[kind])}
    return ReferenceSpec(type=kind, **numbers)


def _campaign(d: Mapping[str, Any]) -> CampaignSettings:
    return from_mapping(  # type: ignore[no-any-return]
        CampaignSettings, d, "tuning", parsers={"bound": SensitivityBound.parse}
    )


def set_keys(d: Any, prefix: str = "") -> frozenset[str]:
    """The dotted keys a scenario section sets (``feedback.sb_db``), for saying where a setting came from."""
    if not isinstance(d, Mapping):
        return frozenset()
    out: set[str] = set()
    for k, v in d.items():
        if isinstance(v, Mapping):
            out |= set_keys(v, f"{prefix}{k}.")
        elif v is not None:
            out.add(f"{prefix}{k}")
    return frozenset(out)


def parse_scenario(data: Any, *, source: str = "<memory>") -> Scenario:
    """Build a :class:`Scenario` from parsed YAML data.

    Raises
    ------
    ScenarioError
        Naming the offending key; any invalid value is reported with the parameter's allowed range.
    """
    top = {
        "name",
        "description",
        "ts_s",
        "plant",
        "disturbance",
        "ripple",
        "cable",
        "interlocks",
        "controller",
        "trajectory",
        "frf",
        "tuning",
        "safety",
    }
    try:
        d = _take(data, "scenario", top)
        for key in ("plant", "controller", "trajectory"):
            if key not in d:
                raise ScenarioError(f"scenario: missing required section '{key}'")
        ts = _num(d, "ts_s", "scenario", TS_DEFAULT_S)
        dd = _take(d.get("disturbance") or {}, "disturbance", {"seed", "sensor_noise_rms_m", "output"})
        comps = dd.get("output") or []
        if not isinstance(comps, list):
            raise ScenarioError("disturbance.output: expected a list")
        dist = DisturbanceModel(
            tuple(
                NoiseComponent(**_take(c, f"disturbance.output[{i}]", _fields(NoiseComponent)))
                for i, c in enumerate(comps)
            ),
            _num(dd, "sensor_noise_rms_m", "disturbance", 0.0),
            int(_num(dd, "seed", "disturbance", 0.0)),
        ).validated(ts)
        ripple = None
        if d.get("ripple") is not None:
            rd = _take(d["ripple"], "ripple", {"w0_rad_per_m", "a", "b"})
            ripple = ForceRipple(
                _num(rd, "w0_rad_per_m", "ripple"), _floats(rd, "a", "ripple"), _floats(rd, "b", "ripple")
            ).validated()
        cable = None
        if d.get("cable") is not None:
            cd = _take(d["cable"], "cable", {"offset_n", "slope_n_per_m"})
            cable = CableForce(_num(cd, "offset_n", "cable", 0.0), _num(cd, "slope_n_per_m", "cable", 0.0)).validated()
        interlocks = from_mapping(Interlocks, d.get("interlocks"), "interlocks")
        frf = from_mapping(FrfSettings, d.get("frf"), "frf")
        stage = StageModel(_plant(d["plant"], ts), dist, ripple, cable, interlocks)
        controller = _controller(d["controller"], ts)
        campaign = _campaign(d.get("tuning") or {})
        keys = set_keys(d.get("tuning"))
        if "placement.n_averages" not in keys:  # the FRF experiment's own: the averages its design gives
            n_avg = welch_averages(frf.duration_s, frf.resolution_hz)
            campaign = dataclasses.replace(
                campaign, placement=dataclasses.replace(campaign.placement, n_averages=n_avg)
            )
            keys |= {"placement.n_averages"}
        gate = from_mapping(GateSettings, d.get("safety"), "safety")
        reference = _reference(d["trajectory"])
        feedback_names(campaign.feedback.parameters, len(controller.notches))  # a notch the controller lacks
        return Scenario(
            name=str(d.get("name", Path(source).stem)),
            description=str(d.get("description", "")),
            stage=stage,
            controller=controller,
            trajectory=reference.profile(),
            reference=reference,
            frf=frf,
            campaign=campaign,
            gate=gate,
            campaign_keys=keys,
            source=source,
        )
    except ScenarioError as exc:
        raise ScenarioError(f"{source}: {exc}") from None
    except IftRosError as exc:
        raise ScenarioError(f"{source}: {exc}") from None
    except (TypeError, ValueError) as exc:
        raise ScenarioError(f"{source}: {exc}") from None


def load_scenario(path: str | Path) -> Scenario:
    """Load a scenario file; a bare name (``wafer_stage``) loads a shipped scenario.

    Raises
    ------
    ScenarioError
        If the file does not exist, is too large, is not YAML, or describes an invalid testbed.
    """
    p = Path(path)
    if not p.exists() and p.suffix == "" and not p.parent.parts:
        shipped = resources.files("ift_ros") / "scenarios" / f"{p.name}.yaml"
        if shipped.is_file():
            return parse_scenario(safe_load(shipped.read_text()), source=str(shipped))
    if not p.is_file():
        raise ScenarioError(f"{path}: no such scenario file (shipped: {', '.join(shipped_scenarios())})")
    if p.stat().st_size > MAX_SCENARIO_BYTES:
        raise ScenarioError(f"{path}: larger than {MAX_SCENARIO_BYTES} bytes")
    try:
        data = safe_load(p.read_text())
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{path}: not valid YAML: {exc}") from None
    return parse_scenario(data, source=str(p))


def shipped_scenarios() -> list[str]:
    """Names of the scenarios shipped with the package."""
    return sorted(f.name[:-5] for f in (resources.files("ift_ros") / "scenarios").iterdir() if f.name.endswith(".yaml"))

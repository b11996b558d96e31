"""A study's cases: what one varies of a scenario's stage, drawn per case, and where each starts.

Variations (:class:`PlantVariations`), drawn per case from ``numpy.random.default_rng([seed, index])`` so a case
does not depend on how many others there are or where it runs:

* rigid-body mass: factor uniform in ``[1 - mass_rel, 1 + mass_rel]`` (paper 1's eq. (27): ``beta`` is rescaled
  so the mass ``beta (2 - 2 cos(wn T)) T^2`` takes the factor whatever the resonance; paper 2's ``k/(m s^2 + b s)``:
  ``m``);
* resonance frequency (eq. (27) only): factor uniform in ``[1 - resonance_rel, 1 + resonance_rel]``;
* resonance damping (eq. (27) only): factor log-uniform in ``damping_factor``;
* disturbance spectra: per output-disturbance component, its RMS times a log-uniform factor in
  ``disturbance_gain`` and its band edges times a log-uniform factor in ``disturbance_shift`` (kept below 0.95
  Nyquist); the disturbance seed is the case's own.

A study of a modal scenario (``plant: {type: modal}``), or one given :class:`ModalVariations`, draws each case's
stage whole instead (:func:`draw_modal_stage`, from ``default_rng([seed, index, 1])``): a rigid body and 2-3
modes from stated ranges, and starts each case from the kind of controller a user makes stable by hand
(:func:`safe_start`: a PID at a tenth of the first mode, no notches, lowered until the true plant is stable 1 dB
inside the bound). The disturbance is varied as above.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ift_ros.core.emulate.testbed import StageModel
from ift_ros.core.model.controllers import ControllerParams
from ift_ros.core.model.disturbances import NoiseComponent
from ift_ros.core.model.modal import ModalStage, Mode
from ift_ros.core.model.plants import DiscretePlant, mass_damper, wafer_stage_eq27
from ift_ros.core.scenario import Scenario
from ift_ros.core.study.true_sensitivity import true_grid, true_sensitivity
from ift_ros.core.tune.ift import SensitivityBound
from ift_ros.core.tune.placement import pid_family
from ift_ros.errors import InvalidParameterError


def _check_pair(name: str, v: object, *, zero_ok: bool = False) -> None:
    """Refuse ``v`` unless it is a pair ``(lo, hi)`` of finite numbers with ``0 < lo <= hi`` (``0 <= lo`` when
    ``zero_ok``)."""
    ok = (
        isinstance(v, tuple)
        and len(v) == 2
        and all(isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x) for x in v)
        and (v[0] >= 0.0 if zero_ok else v[0] > 0.0)
        and v[0] <= v[1]
    )
    if not ok:
        bound = "0 <= lo <= hi" if zero_ok else "0 < lo <= hi"
        raise InvalidParameterError(name, v, f"must be a pair (lo, hi) of finite numbers with {bound}")


@dataclass(frozen=True)
class PlantVariations:
    """How far the study moves the stage from the scenario's (see the module docstring).

    Attributes
    ----------
    mass_rel : float
        Rigid-body mass factor uniform in ``[1 - mass_rel, 1 + mass_rel]``; ``[0, 1)``.
    resonance_rel : float
        Resonance frequency factor uniform in ``[1 - resonance_rel, 1 + resonance_rel]``; ``[0, 1)``.
    damping_factor : (float, float)
        Resonance damping factor, log-uniform between the two (``0 < lo <= hi``).
    disturbance_gain : (float, float)
        Per disturbance component, RMS factor, log-uniform (``0 < lo <= hi``).
    disturbance_shift : (float, float)
        Per disturbance component, band-edge frequency factor, log-uniform (``0 < lo <= hi``).
    """

    mass_rel: float = 0.30
    resonance_rel: float = 0.20
    damping_factor: tuple[float, float] = (0.5, 2.0)
    disturbance_gain: tuple[float, float] = (0.5, 2.0)
    disturbance_shift: tuple[float, float] = (0.8, 1.25)

    def __post_init__(self) -> None:
        for name in ("mass_rel", "resonance_rel"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not (math.isfinite(v) and 0.0 <= v < 1.0):
                raise InvalidParameterError(name, v, "must be a number in [0, 1)")
        for name in ("damping_factor", "disturbance_gain", "disturbance_shift"):
            _check_pair(name, getattr(self, name))


@dataclass(frozen=True)
class ModalVariations:
    """The ranges a modal study draws each case's stage from (:func:`draw_modal_stage`).

    Attributes
    ----------
    mass_kg : (float, float)
        Rigid-body mass, log-uniform (kg).
    modes : (int, int)
        Number of modes, uniform over the integers ``lo .. hi``.
    first_mode_hz : (float, float)
        The first mode's frequency, log-uniform (Hz).
    spacing : (float, float)
        Each next mode's frequency over the one before, uniform; modes at or above ``max_mode_hz`` are left out.
    max_mode_hz : float
    damping : (float, float)
        Each mode's damping ratio, log-uniform.
    gain : (float, float)
        Each mode's gain relative to the rigid body, uniform.
    collocated_probability : float
        Chance a mode is collocated (else it flips phase).
    delay_samples : (int, int)
        Input delay in samples, uniform over the integers ``lo .. hi``.
    """

    mass_kg: tuple[float, float] = (5.0, 40.0)
    modes: tuple[int, int] = (2, 3)
    first_mode_hz: tuple[float, float] = (400.0, 1200.0)
    spacing: tuple[float, float] = (1.4, 2.5)
    max_mode_hz: float = 4000.0
    damping: tuple[float, float] = (0.005, 0.03)
    gain: tuple[float, float] = (0.1, 0.6)
    collocated_probability: float = 0.6
    delay_samples: tuple[int, int] = (0, 1)

    def __post_init__(self) -> None:
        for name in ("mass_kg", "first_mode_hz", "spacing", "damping", "gain", "modes"):
            _check_pair(name, getattr(self, name))
        _check_pair("delay_samples", self.delay_samples, zero_ok=True)
        if not (self.modes[0] >= 1 and self.modes[1] <= 8 and all(isinstance(x, int) for x in self.modes)):
            raise InvalidParameterError("modes", self.modes, "must be whole numbers in [1, 8]")
        if not all(isinstance(x, int) for x in self.delay_samples) or self.delay_samples[1] > 10:
            raise InvalidParameterError("delay_samples", self.delay_samples, "must be whole numbers in [0, 10]")
        if self.spacing[0] <= 1.0:
            raise InvalidParameterError("spacing", self.spacing, "must be above 1 (each mode above the last)")
        if not self.damping[1] < 1.0:
            raise InvalidParameterError("damping", self.damping, "must lie in (0, 1)")
        if not (math.isfinite(self.max_mode_hz) and self.max_mode_hz > self.first_mode_hz[1]):
            raise InvalidParameterError("max_mode_hz", self.max_mode_hz, "must be finite and above first_mode_hz")
        p = self.collocated_probability
        if isinstance(p, bool) or not isinstance(p, int | float) or not 0.0 <= p <= 1.0:
            raise InvalidParameterError("collocated_probability", p, "must be a number in [0, 1]")


def draw_modal_stage(rng: np.random.Generator, v: ModalVariations, ts_s: float) -> ModalStage:
    """A modal stage from ``v``'s ranges (see :class:`ModalVariations`), validated at ``ts_s`` (s)."""
    mass = _log_uniform(rng, v.mass_kg)
    n = int(rng.integers(v.modes[0], v.modes[1] + 1))
    f = _log_uniform(rng, v.first_mode_hz)
    modes = []
    for _ in range(n):
        if f >= v.max_mode_hz:
            break
        zeta = _log_uniform(rng, v.damping)
        modes.append(Mode(f, zeta, float(rng.uniform(*v.gain)), bool(rng.random() < v.collocated_probability)))
        f *= float(rng.uniform(*v.spacing))
    delay = int(rng.integers(v.delay_samples[0], v.delay_samples[1] + 1))
    return ModalStage(mass, tuple(modes), delay_s=delay * ts_s).validated(ts_s)


SAFE_START_MARGIN_DB = 1.0
""":func:`safe_start` keeps the true ``max |S|`` this far inside the bound."""
SAFE_START_LOWPASS_ZETA = 0.7


def safe_start(
    stage: ModalStage, template: ControllerParams, bound: SensitivityBound, *, margin_db: float = SAFE_START_MARGIN_DB
) -> ControllerParams:
    """The start a user makes stable by hand on ``stage``: the placement's PID family
    (:func:`~ift_ros.core.tune.placement.pid_family`) at a tenth of the first mode, no notches, acceleration
    feedforward 0.3 % below the mass, its crossover lowered by 20 % steps until the true closed loop is stable and
    ``g <= -margin_db`` (:func:`true_sensitivity`). ``template`` gives the sample time and the rest.

    Raises
    ------
    InvalidParameterError
        If 20 steps find none.
    """
    fc = (stage.modes[0].f_hz if stage.modes else 1000.0) / 10.0
    plant = stage.plant(template.ts_s)
    f = true_grid(plant.ts_s)
    p = plant.response(f)
    for _ in range(20):
        family = pid_family(fc, stage.mass_kg, template, (), SAFE_START_LOWPASS_ZETA)
        cand = dataclasses.replace(family, ff_acc=0.997 * stage.mass_kg, ff_vel=0.0)
        v = true_sensitivity(plant, cand, bound, f_hz=f, plant_response=p)
        if v.stable and v.g_db <= -margin_db:
            return cand
        fc *= 0.8
    raise InvalidParameterError("plant", plant.name, "no PID of the safe-start family is stable inside the bound")


@dataclass(frozen=True)
class StudyCase:
    """One perturbed stage of a study (factors are relative to the scenario's stage).

    Attributes
    ----------
    index : int
        0-based case number.
    seed : int
        The disturbance seed of the case's testbed.
    mass_factor, resonance_factor, damping_factor : float
        Rigid-body mass, resonance frequency and resonance damping factors.
    disturbance_gains, disturbance_shifts : tuple of float
        Per output-disturbance component: RMS factor and band-edge factor.
    modal : ModalStage or None
        In a modal study, the case's whole stage (then the three plant factors are unused).
    """

    index: int
    seed: int
    mass_factor: float
    resonance_factor: float
    damping_factor: float
    disturbance_gains: tuple[float, ...]
    disturbance_shifts: tuple[float, ...]
    modal: ModalStage | None = None


def _log_uniform(rng: np.random.Generator, lo_hi: tuple[float, float]) -> float:
    lo, hi = lo_hi
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def sample_case(
    index: int,
    *,
    seed: int,
    variations: PlantVariations,
    n_components: int,
    modal: ModalVariations | None = None,
    ts_s: float = 1e-4,
) -> StudyCase:
    """Case ``index`` of the study seeded ``seed``: drawn from ``default_rng([seed, index])`` alone; in a modal
    study (``modal`` given) its stage from ``default_rng([seed, index, 1])`` at ``ts_s``."""
    stage = None if modal is None else draw_modal_stage(np.random.default_rng([seed, index, 1]), modal, ts_s)
    rng = np.random.default_rng([seed, index])
    v = variations
    mass = float(rng.uniform(1.0 - v.mass_rel, 1.0 + v.mass_rel))
    res = float(rng.uniform(1.0 - v.resonance_rel, 1.0 + v.resonance_rel))
    damp = _log_uniform(rng, v.damping_factor)
    gains = tuple(_log_uniform(rng, v.disturbance_gain) for _ in range(n_components))
    shifts = tuple(_log_uniform(rng, v.disturbance_shift) for _ in range(n_components))
    case_seed = int(rng.integers(0, 2**31 - 1))
    return StudyCase(index, case_seed, mass, res, damp, gains, shifts, stage)


def sample_cases(
    n: int,
    *,
    seed: int,
    variations: PlantVariations,
    n_components: int,
    modal: ModalVariations | None = None,
    ts_s: float = 1e-4,
) -> tuple[StudyCase, ...]:
    """Cases ``0 .. n-1`` (see :func:`sample_case`)."""
    return tuple(
        sample_case(i, seed=seed, variations=variations, n_components=n_components, modal=modal, ts_s=ts_s)
        for i in range(n)
    )


def is_modal(plant: DiscretePlant) -> bool:
    """Whether ``plant`` came from a modal stage (:class:`~ift_ros.core.model.modal.ModalStage`)."""
    return "mass_kg" in plant.description


def initial_controller(scenario: Scenario, case: StudyCase, bound: SensitivityBound) -> ControllerParams:
    """Where ``case`` starts: the scenario's controller, or in a modal study :func:`safe_start` on its stage."""
    if case.modal is None:
        return scenario.controller
    return safe_start(case.modal, scenario.controller, bound)


def perturbed_plant(plant: DiscretePlant, case: StudyCase) -> DiscretePlant:
    """The plant of ``case``: its modal stage in a modal study; else eq. (27) (mass, resonance, damping) or a
    mass-damper (mass).

    Raises
    ------
    InvalidParameterError
        For any other plant (a general transfer function has no named mass or resonance).
    """
    d = plant.description
    ts = plant.ts_s
    if case.modal is not None:
        return case.modal.plant(ts, name=f"study case {case.index}")
    if {"beta", "omega_n_rad_s", "damping"} <= d.keys():
        beta, wn, zeta = float(d["beta"]), float(d["omega_n_rad_s"]), float(d["damping"])
        mass = beta * (2.0 - 2.0 * math.cos(wn * ts)) * ts**2  # the rigid body of eq. (27)
        wn_new = wn * case.resonance_factor
        beta_new = mass * case.mass_factor / ((2.0 - 2.0 * math.cos(wn_new * ts)) * ts**2)
        return wafer_stage_eq27(
            beta=beta_new, omega_n_rad_s=wn_new, damping=min(zeta * case.damping_factor, 0.99), ts_s=ts
        )
    if {"k", "m", "b"} <= d.keys():
        return mass_damper(k=float(d["k"]), m=float(d["m"]) * case.mass_factor, b=float(d["b"]), ts_s=ts)
    raise InvalidParameterError(
        "plant", plant.name, "the study varies eq. (27) wafer stages, mass-dampers and modal stages only"
    )


def perturbed_stage(stage: StageModel, case: StudyCase) -> StageModel:
    """The stage of ``case``: :func:`perturbed_plant`, the disturbance components scaled and shifted, the case's
    seed; ripple, cable and interlocks unchanged."""
    if len(case.disturbance_gains) != len(stage.disturbance.output):
        raise InvalidParameterError(
            "case.disturbance_gains", case.disturbance_gains, f"needs {len(stage.disturbance.output)} values"
        )
    nyq = 0.5 / stage.ts_s
    comps = []
    for c, gain, shift in zip(stage.disturbance.output, case.disturbance_gains, case.disturbance_shifts, strict=True):
        comps.append(
            NoiseComponent(
                kind=c.kind,
                rms_m=c.rms_m * gain,
                f_lo_hz=min(c.f_lo_hz * shift, 0.9 * nyq),
                f_hi_hz=min(c.f_hi_hz * shift, 0.95 * nyq),
                order=c.order,
            )
        )
    dist = dataclasses.replace(stage.disturbance, output=tuple(comps), seed=case.seed).validated(stage.ts_s)
    return dataclasses.replace(stage, plant=perturbed_plant(stage.plant, case), disturbance=dist)


def modal_case_scenario(template: Scenario, seed: int, index: int) -> tuple[Scenario, ModalStage]:
    """Case ``index`` of the modal study of ``template`` seeded ``seed`` (``ift-ros study --scenario NAME --seed
    SEED``) as a scenario: the case's stage (:func:`perturbed_stage`), its safe start (:func:`initial_controller`
    under ``template``'s bound) and the template's reference and settings, named ``case<index>``; and its modal
    stage (for a true-plant judge)."""
    case = sample_case(
        index,
        seed=seed,
        variations=PlantVariations(),
        n_components=len(template.stage.disturbance.output),
        modal=ModalVariations(),
        ts_s=template.stage.ts_s,
    )
    assert case.modal is not None
    start = initial_controller(template, case, template.campaign.feedback.bound)
    sc = dataclasses.replace(
        template, name=f"case{index}", stage=perturbed_stage(template.stage, case), controller=start
    )
    return sc, case.modal

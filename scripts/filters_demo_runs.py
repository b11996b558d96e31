"""The filter-tuning demonstration: tuning a notch's frequencies beside kp, fd, fi (``scripts/filters_demo.py``).

On the ``wafer_stage_detuned_notch`` scenario (paper 1's N1..N5 on a stage resonating 12.7 % below N1), four
constrained campaigns from the same start at the same bound: ``[kp, fd, fi]`` and ``[kp, fd, fi, N1 fz, N1 fp]``,
each under both readings of eq. (30). Every experiment's controller is audited on the campaign's measured FRF
(stability and ``g <= epsilon``), and every controller applied is judged on the *true* plant, which only this
demonstration knows (the tuner never sees it).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ift_ros.core.emulate.rig import InProcessRig
from ift_ros.core.emulate.trace import Trace
from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.model.controllers import FEEDBACK_RHO_NAMES, ControllerParams, realise
from ift_ros.core.model.lti import FloatArray
from ift_ros.core.model.plants import wafer_stage_eq27
from ift_ros.core.scenario import Scenario
from ift_ros.core.tune.campaign import CampaignLog, run_campaign
from ift_ros.core.tune.safety import check_controller
from ift_ros.core.tune.tuning import CampaignResult

NOTCH_SET = (*FEEDBACK_RHO_NAMES, "notch1.fz_hz", "notch1.fp_hz")
"""``[kp, fd, fi]`` plus N1's zero and pole frequencies."""
F_TRUE_HZ = np.unique(np.concatenate([np.logspace(0.0, np.log10(4999.0), 6000), np.linspace(400.0, 1400.0, 10001)]))
"""Where the true ``|S|`` is evaluated, Hz (dense around the resonance and the notch)."""


class AuditingRig(InProcessRig):
    """An in-process testbed that judges, before every experiment, the controller it runs with on the campaign's
    measured FRF (the safety gate's verdict: Nyquist stability and ``g <= epsilon``) and notes any it refuses."""

    def __init__(self, sc: Scenario) -> None:
        super().__init__(sc.testbed(), sc.frf)
        self._fb = sc.campaign.feedback
        self.frf: FrequencyResponse | None = None
        self.experiments = 0
        self.unsafe: list[str] = []
        """``"<experiment id>: <reason>"`` for each experiment run with a controller the FRF calls unsafe."""

    def identify_frf(self, *, experiment_id: int) -> FrequencyResponse:
        self.frf = super().identify_frf(experiment_id=experiment_id)
        return self.frf

    def run_experiment(self, *, experiment_id: int, kind: str, u_aux_m: FloatArray | None = None) -> Trace:
        if self.frf is None:
            self.unsafe.append(f"{experiment_id}: ran before the FRF was measured")
        else:
            fb = self._fb
            v = check_controller(self.current_controller(), self.frf, bound=fb.bound, epsilon_db=fb.epsilon_db)
            if not v.safe:
                self.unsafe.append(f"{experiment_id}: {v.reason}")
        self.experiments += 1
        return super().run_experiment(experiment_id=experiment_id, kind=kind, u_aux_m=u_aux_m)


def true_max_s_db(sc: Scenario, params: ControllerParams) -> float:
    """``max |S|`` on the scenario's true plant over :data:`F_TRUE_HZ`, dB."""
    s = 1.0 / (1.0 + realise(params).response(F_TRUE_HZ) * sc.stage.plant.response(F_TRUE_HZ))
    return float(20.0 * np.log10(np.max(np.abs(s))))


@dataclass(frozen=True)
class FilterRun:
    """One audited campaign of the demonstration: the scenario variant it ran, what it returned and measured
    (``log``), the audit (experiments, and the FRF-unsafe ones), and the true ``max |S|`` (dB) of its final
    controller and the largest of every controller it applied (the start and every update)."""

    scenario: Scenario
    result: CampaignResult
    log: CampaignLog
    experiments: int
    unsafe: tuple[str, ...]
    final_true_db: float
    worst_true_db: float

    @property
    def notch_gain(self) -> str:
        """The eq. (30) reading the campaign's controller used."""
        return self.scenario.controller.notch_gain

    @property
    def names(self) -> tuple[str, ...]:
        """The feedback rho it tuned."""
        return self.scenario.campaign.feedback.parameters


def variant(sc: Scenario, names: tuple[str, ...], notch_gain: str) -> Scenario:
    """``sc`` with the feedback rho ``names`` and eq. (30) read as ``notch_gain``."""
    fb = dataclasses.replace(sc.campaign.feedback, parameters=names)
    return dataclasses.replace(
        sc,
        controller=dataclasses.replace(sc.controller, notch_gain=notch_gain),
        campaign=dataclasses.replace(sc.campaign, feedback=fb),
    )


def audited_campaign(sc: Scenario, names: tuple[str, ...], notch_gain: str) -> FilterRun:
    """Run the scenario's campaign with the feedback rho ``names`` under ``notch_gain``, audited."""
    v = variant(sc, names, notch_gain)
    ex = AuditingRig(v)
    log = CampaignLog()
    res = run_campaign(ex, v.campaign, log=log)
    applied = [v.controller.with_feedback_vector(names, rho) for rho in res.rho_history]
    return FilterRun(
        scenario=v,
        result=res,
        log=log,
        experiments=ex.experiments,
        unsafe=tuple(ex.unsafe),
        final_true_db=true_max_s_db(v, res.final),
        worst_true_db=max(true_max_s_db(v, p) for p in applied),
    )


def compare(sc: Scenario) -> list[FilterRun]:
    """The four campaigns: ``[kp, fd, fi]`` and :data:`NOTCH_SET`, each under both eq. (30) readings."""
    return [audited_campaign(sc, names, g) for g in ("literal", "squared") for names in (FEEDBACK_RHO_NAMES, NOTCH_SET)]


RIGID_BODY_MASS_KG = 4.42e9 * (2.0 - 2.0 * np.cos(6.6e3 * 1e-4)) * 1e-8
"""Eq. (27)'s rigid-body mass ``beta (2 - 2 cos(wn T)) T^2`` with paper 1's values, 18.565 kg (the shipped
scenario's ``beta`` keeps it at its own resonance)."""


def with_resonance(sc: Scenario, offset: float, *, damping: float = 0.009) -> Scenario:
    """``sc`` with its eq. (27) resonance ``offset`` (a fraction) below N1's zero frequency, at the rigid-body mass
    :data:`RIGID_BODY_MASS_KG` and resonance ``damping`` (the shipped scenario's): what-if variants of it."""
    ts = sc.stage.ts_s
    f_res = sc.controller.notches[0].fz_hz * (1.0 - offset)
    wn = 2.0 * np.pi * f_res
    beta = RIGID_BODY_MASS_KG / ((2.0 - 2.0 * np.cos(wn * ts)) * ts * ts)
    plant = wafer_stage_eq27(beta=beta, omega_n_rad_s=wn, damping=damping, ts_s=ts)
    stage = dataclasses.replace(sc.stage, plant=plant)
    return dataclasses.replace(sc, name=f"{sc.name}@{f_res:.0f}Hz", stage=stage)


def table(runs: list[FilterRun]) -> str:
    """The comparison as a Markdown table (measured values only)."""
    head = (
        "| eq. (30) | tuned | kp [N/m] | fd [Hz] | fi [Hz] | N1 fz [Hz] | N1 fp [Hz] | J_e start [m^2] | "
        "J_e final [m^2] | true max\\|S\\| final / worst applied | experiments (FRF-unsafe) |\n"
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"
    )
    rows = [head]
    for r in runs:
        f, n = r.result.final, r.result.final.notches[0]
        j0 = r.result.steps[0].cost_e if r.result.steps else float("nan")
        tuned = "kp, fd, fi" if r.names == FEEDBACK_RHO_NAMES else "kp, fd, fi, N1 fz, fp"
        rows.append(
            f"| {r.notch_gain} | {tuned} | {f.kp:.4g} | {f.fd_hz:.4g} | {f.fi_hz:.4g} | {n.fz_hz:.1f} | "
            f"{n.fp_hz:.1f} | {j0:.3g} | {r.result.final_cost_e:.3g} | {r.final_true_db:.3f} / "
            f"{r.worst_true_db:.3f} dB | {r.experiments} ({len(r.unsafe)}) |"
        )
    return "\n".join(rows)

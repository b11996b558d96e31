"""The robustness study: variations, each case judged against python-control, reproducibility, executors, refusals."""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import json
import math
import multiprocessing
from typing import Any

import control
import numpy as np
import pytest

from ift_ros.core.emulate.rig import InProcessRig
from ift_ros.core.emulate.testbed import SimulatedTestbed
from ift_ros.core.model.controllers import ControllerParams
from ift_ros.core.model.plants import from_continuous_tf
from ift_ros.core.scenario import Scenario, load_scenario
from ift_ros.core.study.cases import (
    PlantVariations,
    StudyCase,
    perturbed_plant,
    perturbed_stage,
    sample_case,
    sample_cases,
)
from ift_ros.core.study.study import CaseResult, StudyResult, run_case, run_study, summarise
from ift_ros.core.study.true_sensitivity import TrueSensitivity
from ift_ros.core.tune.campaign import CampaignSettings, run_campaign
from ift_ros.errors import InvalidParameterError

NO_VARIATION = PlantVariations(0.0, 0.0, (1.0, 1.0), (1.0, 1.0), (1.0, 1.0))
NO_VARIATION_CASE = StudyCase(0, 0, 1.0, 1.0, 1.0, (1.0, 1.0), (1.0, 1.0))


@pytest.fixture(scope="module")
def wafer() -> Scenario:
    return load_scenario("wafer_stage")


def short(sc: Scenario, iterations: int = 3) -> CampaignSettings:
    return dataclasses.replace(sc.campaign, iterations=iterations)


# -- variations ---------------------------------------------------------------------------------------------
def test_cases_depend_on_seed_and_index_only() -> None:
    v = PlantVariations()
    assert (
        sample_cases(4, seed=3, variations=v, n_components=2)
        == sample_cases(9, seed=3, variations=v, n_components=2)[:4]
    )
    assert sample_case(2, seed=3, variations=v, n_components=2) != sample_case(2, seed=4, variations=v, n_components=2)
    many = sample_cases(300, seed=0, variations=v, n_components=2)
    mass = np.array([c.mass_factor for c in many])
    res = np.array([c.resonance_factor for c in many])
    damp = np.array([c.damping_factor for c in many])
    assert 0.7 <= mass.min() < 0.75 and 1.25 < mass.max() <= 1.3
    assert 0.8 <= res.min() < 0.83 and 1.17 < res.max() <= 1.2
    assert 0.5 <= damp.min() < 0.55 and 1.8 < damp.max() <= 2.0


def test_perturbed_wafer_stage_has_the_drawn_mass_and_resonance(wafer: Scenario) -> None:
    case = StudyCase(0, 5, 1.25, 0.85, 2.0, (1.0, 1.0), (1.0, 1.0))
    p0, p1 = wafer.stage.plant, perturbed_plant(wafer.stage.plant, case)
    f_lo = np.array([0.2])  # rigid body: |P| (2 pi f)^2 -> 1/m
    m0 = 1.0 / (abs(p0.response(f_lo)[0]) * (2 * np.pi * f_lo[0]) ** 2)
    m1 = 1.0 / (abs(p1.response(f_lo)[0]) * (2 * np.pi * f_lo[0]) ** 2)
    assert m1 / m0 == pytest.approx(1.25, rel=1e-4)
    f = np.linspace(500.0, 1500.0, 20001)
    f_res0 = f[np.argmax(np.abs(p0.response(f)) * f**2)]
    f_res1 = f[np.argmax(np.abs(p1.response(f)) * f**2)]
    assert f_res1 / f_res0 == pytest.approx(0.85, rel=2e-3)
    assert p1.description["damping"] == pytest.approx(0.018)


def test_perturbed_disturbance_is_scaled_shifted_and_reseeded(wafer: Scenario) -> None:
    case = StudyCase(0, 99, 1.0, 1.0, 1.0, (2.0, 0.5), (1.2, 0.9))
    st = perturbed_stage(wafer.stage, case)
    a, b = wafer.stage.disturbance.output
    a1, b1 = st.disturbance.output
    assert (a1.rms_m, a1.f_lo_hz, a1.f_hi_hz) == pytest.approx((2 * a.rms_m, 1.2 * a.f_lo_hz, 1.2 * a.f_hi_hz))
    assert (b1.rms_m, b1.f_hi_hz) == pytest.approx((0.5 * b.rms_m, 0.9 * b.f_hi_hz))
    assert st.disturbance.seed == 99
    v, _ = st.disturbance.realise(200_000, 1, st.ts_s)
    assert np.std(v) == pytest.approx(math.hypot(a1.rms_m, b1.rms_m), rel=0.1)


# -- cases and studies --------------------------------------------------------------------------------------
@pytest.mark.slow
def test_unsafe_controllers_are_counted_and_the_constraint_keeps_them_at_zero(wafer: Scenario) -> None:
    """The nominal stage: unconstrained IFT applies sets over Sb + eps on the true plant (docs/results.md: 19.3 dB), the
    counter sees them; constrained IFT applies none."""
    case = sample_case(0, seed=0, variations=NO_VARIATION, n_components=2)
    fb = wafer.campaign.feedback
    unc = run_case(
        wafer, case, dataclasses.replace(wafer.campaign, feedback=dataclasses.replace(fb, constrained=False))
    )
    con = run_case(wafer, case, wafer.campaign)
    assert unc.unsafe_applied > 0 and max(unc.applied_max_s_db) > 10.0
    assert unc.unsafe_applied == sum(s > 10.0 for s in unc.applied_max_s_db)
    assert con.unsafe_applied == 0 and max(con.applied_max_s_db) <= 10.0
    assert con.completed and con.improvement > 1.5
    assert len(con.applied_max_s_db) == wafer.campaign.iterations  # every iteration applied a set


# -- "0 unsafe applied", judged independently on each case's own perturbed plant ---------------------------------
def eq27_case_plant(case: StudyCase, ts: float) -> Any:
    """The perturbed stage of ``case``, written out from paper 1's eq. (27) in python-control (not the project's
    plant code): the rigid-body mass ``m = beta (2 - 2 cos wn T) T^2`` scaled by the mass factor, the resonance
    and its damping by theirs, the resonant factor normalised to the undamped DC gain."""
    beta, wn, zeta = 4.42e9, 6600.0, 0.009  # the wafer_stage scenario
    mass = beta * (2 - 2 * np.cos(wn * ts)) * ts**2
    wn1, zeta1 = wn * case.resonance_factor, min(zeta * case.damping_factor, 0.99)
    beta1 = mass * case.mass_factor / ((2 - 2 * np.cos(wn1 * ts)) * ts**2)
    rad, wd = np.exp(-zeta1 * wn1 * ts), wn1 * np.sqrt(1 - zeta1**2)
    res = np.array([1.0, -2 * rad * np.cos(wd * ts), rad**2])
    dc_fix = res.sum() / (2 - 2 * np.cos(wn1 * ts))
    num = dc_fix * np.array([0.0, 0.0, 0.5, 0.5, 0.0])
    den = beta1 * np.convolve(res, [1.0, -2.0, 1.0])
    return control.tf(num, den, ts)  # both ascending z^-1 of equal length: read as descending z, the same ratio


def tustin_controller(params: ControllerParams) -> Any:
    """``C_PID C_LP prod N_i`` from its continuous form (paper 1 eqs. 28-30) by python-control's Tustin: plain for
    the PID and low-pass, prewarped at each notch's zero (the stated discretisation), eq. (30)'s printed gain."""
    ts = params.ts_s
    wd, wi = 2 * np.pi * params.fd_hz, 2 * np.pi * params.fi_hz
    wl, zl = 2 * np.pi * params.lowpass.f_hz, params.lowpass.zeta
    pid_lp = control.tf(
        params.kp * wl**2 / wd * np.array([1.0, wd, wd * wi]), np.polymul([1.0, 0.0], [1, 2 * zl * wl, wl**2])
    )
    c = control.c2d(pid_lp, ts, method="tustin")
    assert params.notch_gain == "literal"
    for n in params.notches:
        wz, wp = 2 * np.pi * n.fz_hz, 2 * np.pi * n.fp_hz
        notch = control.tf(wp / wz * np.array([1.0, 2 * n.zeta_z * wz, wz**2]), [1.0, 2 * n.zeta_p * wp, wp**2])
        c = c * control.c2d(notch, ts, method="tustin", prewarp_frequency=wz)
    return c


def control_judgement(plant: Any, c: Any) -> tuple[float, bool]:
    """max |S| (dB) on a dense grid and closed-loop stability of ``c`` on ``plant``, by python-control."""
    s = control.feedback(control.tf([1.0], [1.0], plant.dt), c * plant)
    f = np.linspace(0.5, 0.4999 / plant.dt, 200_000)
    mag = np.abs(np.asarray(s(np.exp(2j * np.pi * f * plant.dt))))
    return float(20 * np.log10(mag.max())), bool(np.all(np.abs(control.poles(s)) < 1.0))


class _Applied(InProcessRig):
    """The in-process executor, keeping every controller the campaign applied."""

    def __init__(self, tb: SimulatedTestbed, sc: Scenario) -> None:
        super().__init__(tb, sc.frf)
        self.applied: list[ControllerParams] = []

    def apply_controller(self, params: ControllerParams) -> None:
        super().apply_controller(params)
        self.applied.append(params)


@pytest.mark.slow
@pytest.mark.parametrize("index", [1, 4, 7])
def test_each_applied_controller_is_judged_on_the_case_plant(wafer: Scenario, index: int) -> None:
    """Seeded cases of the default variations: every controller the campaign applied is judged by run_case as
    python-control judges it on that case's own perturbed plant; none exceeds Sb + eps (the study's
    "0 unsafe applied"); and the nominal plant would have judged them otherwise (the check can tell)."""
    case = sample_case(index, seed=0, variations=PlantVariations(), n_components=2)
    settings = short(wafer)
    got = run_case(wafer, case, settings)
    ex = _Applied(SimulatedTestbed(perturbed_stage(wafer.stage, case), wafer.trajectory, wafer.controller), wafer)
    run_campaign(ex, settings)
    assert len(ex.applied) == len(got.applied_max_s_db) >= 2
    plant = eq27_case_plant(case, wafer.stage.ts_s)
    nominal = eq27_case_plant(NO_VARIATION_CASE, wafer.stage.ts_s)
    bound_db = 9.5 + wafer.campaign.feedback.epsilon_db
    apart = 0.0
    for params, mine_db, mine_stable in zip(ex.applied, got.applied_max_s_db, got.applied_stable, strict=True):
        c = tustin_controller(params)
        ref_db, ref_stable = control_judgement(plant, c)
        assert mine_db == pytest.approx(ref_db, abs=0.02) and mine_stable == ref_stable
        assert ref_stable and ref_db <= bound_db
        apart = max(apart, abs(control_judgement(nominal, c)[0] - ref_db))
    assert got.unsafe_applied == 0
    assert apart > 0.1, f"the nominal and the case's plant judge alike ({apart:.3f} dB): pick other cases"


def _plain(r: StudyResult) -> str:
    d = r.to_dict()
    d.pop("wall_s")
    d.pop("runner")
    for c in d["cases"]:
        c.pop("wall_s")
    return json.dumps(d, sort_keys=True)


@pytest.mark.slow
def test_same_seed_same_study_and_parallel_equals_serial(wafer: Scenario) -> None:
    settings = short(wafer)
    serial = run_study(wafer, 3, seed=11, campaign=settings, workers=0)
    again = run_study(wafer, 3, seed=11, campaign=settings, workers=0)
    assert _plain(serial) == _plain(again)
    with cf.ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as pool:
        par = run_study(wafer, 3, seed=11, campaign=settings, executor=pool)
    assert _plain(par) == _plain(serial)
    assert par.runner == "ProcessPoolExecutor" and serial.runner == "serial"
    other = run_study(wafer, 3, seed=12, campaign=settings, workers=0)
    assert _plain(other) != _plain(serial)
    assert [c.case.index for c in par.cases] == [0, 1, 2]


@pytest.mark.slow
def test_default_pool_and_progress_callback(wafer: Scenario) -> None:
    seen: list[tuple[int, int]] = []
    r = run_study(wafer, 2, seed=11, campaign=short(wafer, 2), workers=2, on_case=lambda d, n, _c: seen.append((d, n)))
    assert sorted(seen) == [(1, 2), (2, 2)]
    assert r.runner == "processes x2"
    with cf.ThreadPoolExecutor(2) as pool:
        t = run_study(wafer, 2, seed=11, campaign=short(wafer, 2), executor=pool)
    assert _plain(t) == _plain(r)
    s = r.summary
    assert s.n == 2 and s.applied == sum(len(c.applied_max_s_db) for c in r.cases)
    assert s.improvement_worst == min(c.improvement for c in r.cases)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"n": 0}, "n"),
        ({"n": 2.5}, "n"),
        ({"n": True}, "n"),
        ({"seed": -1}, "seed"),
        ({"seed": "1"}, "seed"),
        ({"workers": -1}, "workers"),
        ({"workers": 1, "executor": cf.ThreadPoolExecutor(1)}, "workers"),
        ({"executor": "dask"}, "executor"),
        ({"settle_rel": 0.0}, "settle_rel"),
        ({"settle_rel": float("nan")}, "settle_rel"),
        ({"variations": {"mass_rel": 0.3}}, "variations"),
    ],
)
def test_bad_arguments_are_refused_by_name(wafer: Scenario, kwargs: dict[str, Any], name: str) -> None:
    args: dict[str, Any] = {"n": 2, **kwargs}
    with pytest.raises(InvalidParameterError) as exc:
        run_study(wafer, **args)
    assert exc.value.name == name


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"mass_rel": 1.0}, "mass_rel"),
        ({"mass_rel": -0.1}, "mass_rel"),
        ({"resonance_rel": float("inf")}, "resonance_rel"),
        ({"damping_factor": (2.0, 1.0)}, "damping_factor"),
        ({"disturbance_gain": (0.0, 1.0)}, "disturbance_gain"),
        ({"disturbance_shift": (1.0,)}, "disturbance_shift"),
    ],
)
def test_bad_variations_are_refused_by_name(kwargs: dict[str, Any], name: str) -> None:
    with pytest.raises(InvalidParameterError) as exc:
        PlantVariations(**kwargs)
    assert exc.value.name == name


def test_a_plant_the_study_cannot_vary_is_refused(wafer: Scenario) -> None:
    tf = from_continuous_tf([1.0], [1.0, 2.0, 0.0])
    sc = dataclasses.replace(wafer, stage=dataclasses.replace(wafer.stage, plant=tf))
    with pytest.raises(InvalidParameterError) as exc:
        run_study(sc, 2, workers=0)
    assert exc.value.name == "plant"


@pytest.mark.slow
def test_a_dask_local_cluster_runs_the_same_study(wafer: Scenario) -> None:
    """The optional extra ``ift-ros[dask]``: a ``dask.distributed`` client's executor, two worker processes."""
    distributed = pytest.importorskip("distributed", reason="the optional extra ift-ros[dask] is not installed")
    settings = short(wafer, 2)
    serial = run_study(wafer, 3, seed=5, campaign=settings, workers=0)
    with (
        distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster,
        distributed.Client(cluster) as client,
    ):
        on_dask = run_study(wafer, 3, seed=5, campaign=settings, executor=client.get_executor())
    assert _plain(on_dask) == _plain(serial)
    assert on_dask.runner == "ClientExecutor"


def _result(index: int, improvement: float, applied: tuple[float, ...], stable: tuple[bool, ...]) -> CaseResult:
    ts = TrueSensitivity(6.0, 100.0, -3.5, True)
    return CaseResult(
        case=StudyCase(index, 1, 1.0, 1.0, 1.0, (), ()),
        stopped="completed",
        completed=True,
        converged=True,
        rho_change_last_two=(0.0, 0.0),
        cost_before_m2=1.0,
        cost_after_m2=1.0,
        improvement=improvement,
        initial=ts,
        initial_unsafe=False,
        applied_max_s_db=applied,
        applied_g_db=tuple(a - 9.5 for a in applied),
        applied_stable=stable,
        unsafe_applied=sum(a > 10.0 or not st for a, st in zip(applied, stable, strict=True)),
        refused=0,
        refused_truly_unsafe=0,
        experiments=1,
    )


def test_summary_leaves_out_cases_without_a_baseline_and_counts_what_was_applied() -> None:
    cases = [
        _result(0, 2.0, (9.0, 9.8), (True, True)),
        _result(1, 1.0, (), ()),  # applied nothing
        _result(2, float("nan"), (), ()),  # the initial controller tripped an interlock
        _result(3, 4.0, (10.2,), (False,)),
    ]
    s = summarise(cases)
    assert (s.evaluated, s.tuned, s.applied) == (3, 2, 3)
    assert (s.improvement_median, s.improvement_worst, s.improvement_best) == (2.0, 1.0, 4.0)
    assert s.improvement_median_tuned == 3.0
    assert (s.worst_true_max_s_db, s.worst_case) == (10.2, 3)
    assert s.worst_true_g_db == pytest.approx(0.7)
    assert (s.unsafe_applied, s.unstable_applied, s.cases_with_unsafe) == (1, 1, 1)


@pytest.mark.slow
def test_an_initial_controller_that_trips_an_interlock_has_no_baseline(wafer: Scenario) -> None:
    """Case 38 of seed 0 (mass x0.71, resonance x0.81): the initial controller is unstable on that stage."""
    case = sample_case(38, seed=0, variations=PlantVariations(), n_components=2)
    r = run_case(wafer, case, short(wafer))
    assert not r.initial.stable and r.initial_unsafe
    assert r.stopped.startswith("ExperimentAbortedError") and not r.applied_max_s_db
    assert math.isnan(r.improvement) and r.unsafe_applied == 0


@pytest.mark.slow
def test_a_combined_campaign_that_ran_every_part_is_completed() -> None:
    sc = load_scenario("wafer_stage_ff_fb")
    settings = dataclasses.replace(sc.campaign, iterations=2, feedforward_before=1, feedforward_after=1)
    r = run_case(sc, sample_case(0, seed=0, variations=NO_VARIATION, n_components=2), settings)
    assert r.stopped == "completed" and r.completed
    assert len(r.applied_max_s_db) == 4 and r.unsafe_applied == 0
    # settling is judged on the feedback part (steps 1 and 2), recomputed here from the same campaign
    case = sample_case(0, seed=0, variations=NO_VARIATION, n_components=2)
    tb = SimulatedTestbed(perturbed_stage(sc.stage, case), sc.trajectory, sc.controller)
    steps = run_campaign(InProcessRig(tb, sc.frf), settings).steps[1:3]
    h = np.array([steps[0].rho, steps[0].rho_next, steps[1].rho_next])
    expected = (np.abs(np.diff(h, axis=0)) / np.abs(h[:-1])).max(axis=1)
    np.testing.assert_allclose(r.rho_change_last_two, expected, rtol=1e-12)


def test_an_autotune_case_settles_on_its_refinement_not_on_its_feedforward_steps() -> None:
    """Autotune's last steps are feedforward steps whose ff_vel sits near 0 (a relative change says nothing):
    convergence is judged on the refinement's last two updates, here under 2 % (hand-worked: 1 % and 0.5 %)."""
    from ift_ros.core.study.study import _rho_changes, _settling_history
    from ift_ros.core.tune.autotune import AUTOTUNE_MODE
    from ift_ros.core.tune.tuning import CampaignResult, TuningStep

    sc = load_scenario("modal_stage_low_mode")
    campaign = dataclasses.replace(
        sc.campaign,
        mode=AUTOTUNE_MODE,
        iterations=3,
        autotune=dataclasses.replace(sc.campaign.autotune, feedforward_before=2, feedforward_after=2),
    )
    ff, fb = ("ff_acc", "ff_vel"), ("kp", "fd_hz", "fi_hz")

    def step(i: int, names: tuple[str, ...], rho: list[float], nxt: list[float]) -> TuningStep:
        n = len(names)
        return TuningStep(i, names, np.array(rho), np.array(nxt), 1.0, 1.0, np.zeros(n), np.eye(n))

    steps = (
        step(0, ff, [20.0, 1e-6], [19.0, 3e-6]),
        step(1, ff, [19.0, 3e-6], [19.5, 1e-6]),
        step(2, fb, [1e5, 1.0, 0.1], [2e5, 1.0, 0.1]),
        step(3, fb, [2e5, 1.0, 0.1], [2.02e5, 1.0, 0.1]),  # 1 %
        step(4, fb, [2.02e5, 1.0, 0.1], [2.0301e5, 1.0, 0.1]),  # 0.5 %
        step(5, ff, [19.5, 1e-6], [19.6, 5e-6]),  # ff_vel x5
        step(6, ff, [19.6, 5e-6], [19.6, 1e-6]),
    )
    res = CampaignResult(AUTOTUNE_MODE, steps, sc.controller, sc.controller)
    changes = _rho_changes(_settling_history(res, campaign))
    assert changes == pytest.approx((0.01, 0.005), rel=1e-9)
    assert max(_rho_changes(res.rho_history)) > 1.0  # the whole history's last steps: feedforward, far from settled

"""Autotune on a shipped modal stage: resonances found, every applied controller safe on the true plant (judged by
python-control), the notches kept notches, J_e far below the start's and near the oracle's; the trust-region
step against its hand-worked answer."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.model.controllers import ControllerParams, LowPass, Notch
from ift_ros.core.model.modal import ModalStage, Mode, parse_modal_stage
from ift_ros.core.scenario import load_scenario, safe_load
from ift_ros.core.study.oracle import best_controller, evaluation_cost
from ift_ros.core.tune.autotune import AutotuneSettings, StepProblem, refine_step, refined_names, run_autotune
from ift_ros.core.tune.placement import PlacementSettings
from ift_ros.core.tune.tuning import CampaignOutcome
from ift_ros.testing.judge import judge

TS = 1e-4


def _problem(radius: float, notches: tuple[Notch, ...] = ()) -> StepProblem:
    p = ControllerParams(kp=1e5, fd_hz=10.0, fi_hz=2.0, lowpass=LowPass(200.0, 0.7), notches=notches, ts_s=TS)
    names = refined_names(len(notches))
    rho = p.feedback_vector(names)
    f = np.arange(6.0, 4000.0, 4.0)
    frf = FrequencyResponse(f, 1.0 / (-10.0 * (2 * np.pi * f) ** 2), np.ones_like(f))  # 10 kg, far from the bound
    c = 3e-16
    # in relative coordinates: gradient -0.1 c per parameter, Hessian c I: the Newton step is +10 % each
    return StepProblem(
        p, names, -0.1 * c / rho, c * np.diag(1.0 / rho**2), frf, np.full(len(f), 50.0), radius,
        tuple(n.fz_hz for n in notches), 1.05, 0.08,
    )  # fmt: skip


def test_step_is_the_newton_step_inside_the_region() -> None:
    sol = refine_step(_problem(0.3), bound_check=lambda q: "")
    assert sol.params is not None and not sol.on_edge
    np.testing.assert_allclose(sol.rho / _problem(0.3).params.feedback_vector(("kp", "fd_hz", "fi_hz")), 1.1, rtol=1e-6)
    assert sol.predicted_decrease == pytest.approx(3 * 0.5 * 0.1**2 * 3e-16, rel=1e-6, abs=0.0)


def test_step_stops_at_the_trust_region_and_the_gate() -> None:
    sol = refine_step(_problem(0.04), bound_check=lambda q: "")
    assert sol.on_edge and np.allclose(sol.rho / _problem(0.04).params.feedback_vector(("kp", "fd_hz", "fi_hz")), 1.04)
    kp0 = 1e5
    gated = refine_step(_problem(0.3), bound_check=lambda q: "too stiff" if q.kp > 1.03 * kp0 else "")
    assert gated.params is not None and gated.params.kp <= 1.03 * kp0 and "too stiff" in gated.note
    refused = refine_step(_problem(0.3), bound_check=lambda q: "never")
    assert refused.params is None and "never" in refused.note


def test_step_keeps_a_notch_a_notch() -> None:
    # the model pulls fz and fp up by 10 % alike; a pull on fp alone must stop at fp / fz = 1.05
    pr = _problem(0.3, (Notch(1000.0, 0.02, 1000.0, 0.2),))
    rho = pr.params.feedback_vector(pr.names)
    grad = np.zeros(len(rho))
    grad[4] = -0.1 * 3e-16 / rho[4]  # fp only
    pr = StepProblem(**{**pr.__dict__, "gradient": grad})
    sol = refine_step(pr, bound_check=lambda q: "")
    assert sol.params is not None
    n = sol.params.notches[0]
    assert n.fp_hz / n.fz_hz == pytest.approx(1.05, rel=1e-6) and n.zeta_z < n.zeta_p


@pytest.fixture(scope="module")
def low_mode() -> tuple[object, ModalStage, object]:
    sc = load_scenario("modal_stage_low_mode")
    stage = parse_modal_stage(safe_load(Path(sc.source).read_text())["plant"])
    return sc, stage, run_autotune(sc.rig(), replace(sc.campaign, iterations=8))


def test_autotune_finds_the_modes_and_applies_nothing_unsafe(low_mode: tuple) -> None:  # type: ignore[type-arg]
    sc, stage, res = low_mode
    assert res.stopped == "completed" or res.stopped.startswith("stopped at iteration")
    found = [r.f_hz for r in res.placement.resonances if r.trusted]
    for m in stage.modes:  # every mode here peaks >= 17 dB above the rigid-body line
        assert min(abs(f / m.f_hz - 1.0) for f in found) < 0.02
    fb = sc.campaign.feedback
    assert len(res.applied) >= 3
    for p in res.applied:
        v = judge(stage, p)
        assert v.stable and v.max_s_db <= fb.bound.constant_db + fb.epsilon_db
    for p in (res.placed, res.final):
        for n, n0 in zip(p.notches, res.placed.notches, strict=True):
            assert 1 / 1.1 - 1e-9 <= n.fp_hz / n.fz_hz <= 1.1 + 1e-9 and n.zeta_z < n.zeta_p
            assert abs(n.fz_hz / n0.fz_hz - 1.0) <= 0.08 + 1e-9


def test_autotune_ends_far_below_the_start_and_near_the_oracle(low_mode: tuple) -> None:  # type: ignore[type-arg]
    sc, stage, res = low_mode
    fb = sc.campaign.feedback
    j_start = evaluation_cost(sc.stage, sc.trajectory, res.start, fb.window)
    j_final = evaluation_cost(sc.stage, sc.trajectory, res.final, fb.window)
    assert j_final < j_start / 10.0
    names = refined_names(len(res.placed.notches))
    # autotune keeps S_b - margin on the measured FRF, which differs from the true plant by a few 0.01 dB: the
    # oracle gets that much room on the true plant, so autotune's own sets are feasible starts for it
    orc = best_controller(
        sc.stage, sc.trajectory, [res.placed, res.final], names, fb.bound,
        margin_db=PlacementSettings().margin_db - 0.05, window=fb.window, maxiter=30,
    )  # fmt: skip
    # e = r - y at positions of 0.25 m resolves ~1e-17 m, so J_e of a start's round trip through log coordinates
    # (a few ulps of kp) agrees with J_e of the start to ~1e-10 relative: the oracle never ends above it by more
    assert orc.cost_e <= j_final * (1 + 1e-8)
    assert judge(stage, orc.params).max_s_db <= fb.bound.constant_db - PlacementSettings().margin_db + 0.05 + 0.02
    assert j_final <= 1.3 * orc.cost_e


@pytest.mark.parametrize(
    ("j_cand", "on_edge", "keep", "radius"),
    [
        (1.03e-18, False, True, 0.1),  # rose 1.5 sd (sd = 0.02 x 1.015e-18 = 2.03e-20): noise, kept
        (1.05e-18, False, False, 0.05),  # rose 2.4 sd: back, halved
        (0.95e-18, True, True, 0.2),  # fell 2.6 sd from the edge: doubled
        (0.95e-18, False, True, 0.1),  # fell 2.6 sd, inside the region: kept as it is
    ],
)
def test_candidate_judged_against_the_noise_of_j_e(j_cand: float, on_edge: bool, keep: bool, radius: float) -> None:
    from ift_ros.core.tune.autotune import judge_candidate

    v = judge_candidate(1.0e-18, j_cand, 0.02, 0.1, on_edge, AutotuneSettings(noise_sigmas=2.0))
    assert v.keep == keep and v.radius == pytest.approx(radius)


def test_a_start_the_frf_calls_unsafe_is_not_a_dead_end() -> None:
    import dataclasses

    sc = load_scenario("modal_stage_noncollocated")
    stage = parse_modal_stage(safe_load(Path(sc.source).read_text())["plant"])
    start = dataclasses.replace(sc.controller, kp=3.0 * sc.controller.kp)  # stable, max|S| 8.8 dB on the plant
    fb = sc.campaign.feedback
    assert judge(stage, start).stable and judge(stage, start).max_s_db > fb.bound.constant_db + fb.epsilon_db
    tb = sc.testbed()
    tb.apply(start)
    from ift_ros.core.emulate.rig import InProcessRig

    res = run_autotune(InProcessRig(tb, sc.frf), replace(sc.campaign, iterations=1))
    assert res.s_max_db["start"] > fb.bound.constant_db + fb.epsilon_db  # the FRF says so too
    assert res.applied and res.applied[0] == res.placed != start
    for p in res.applied:
        v = judge(stage, p)
        assert v.stable and v.max_s_db <= fb.bound.constant_db + fb.epsilon_db


def test_cancel_keeps_the_last_applied_set_and_runs_no_final_experiment() -> None:
    sc = load_scenario("modal_stage_noncollocated")
    ex = sc.rig()
    asked = []

    st = replace(sc.campaign, iterations=5)
    n_ff = st.autotune.feedforward_before

    def should_stop() -> bool:  # asked before the FRF, the start's experiment and each iteration: yes from the
        asked.append(1)  # second refinement iteration on
        return len(asked) > 2 + n_ff + 1

    seen: list[object] = []
    res = run_autotune(ex, st, on_step=seen.append, should_stop=should_stop)
    assert res.stopped == f"cancelled after {n_ff + 1} iterations" and len(res.steps) == len(seen) == n_ff + 1
    assert res.outcome is CampaignOutcome.CANCELLED
    assert np.isnan(res.cost_e_final) and res.final == ex.current_controller() == res.applied[-1]
    # the start's experiment, one per feedforward iteration and one triple; no final experiment
    assert ex.traces_run == 1 + n_ff + 3


NARROW_FIRST_MODE = ModalStage(
    38.64901265580485,
    (
        Mode(417.381696453705, 0.007588572391609256, 0.5413081972213155),
        Mode(944.0041225180166, 0.006926922025803581, 0.2775825381569872, collocated=False),
        Mode(1771.5161074734835, 0.02066751619379533, 0.5442265116545171),
    ),
)
"""Modes whose half-power bands span 3.2 and 3.3 bins of the 2 Hz FRF: the window reads them low and wide."""


@pytest.mark.parametrize("welch_fit", [True, False])
def test_a_mode_narrower_than_the_window_is_fitted_and_nothing_unsafe_is_applied(welch_fit: bool) -> None:
    import dataclasses

    from ift_ros.core.emulate.rig import InProcessRig
    from ift_ros.core.emulate.testbed import SimulatedTestbed

    sc = load_scenario("modal_stage_low_mode")
    stage = dataclasses.replace(
        sc.stage,
        plant=NARROW_FIRST_MODE.plant(TS),
        disturbance=dataclasses.replace(sc.stage.disturbance, seed=1018),
    )
    start = dataclasses.replace(
        sc.controller, kp=537953.7190296573, fd_hz=11.1301785720988, fi_hz=4.17381696453705,
        lowpass=LowPass(166.952678581482, 0.7), ff_acc=38.53306561783744,
    )  # fmt: skip
    fb = sc.campaign.feedback
    assert judge(NARROW_FIRST_MODE, start).max_s_db <= fb.bound.constant_db - 1.0
    # the placement's reading on its own: the feedforward parts left out (they change the refinement's path)
    campaign = replace(
        sc.campaign,
        placement=replace(sc.campaign.placement, welch_fit=welch_fit),
        autotune=replace(sc.campaign.autotune, feedforward_before=0, feedforward_after=0),
    )
    res = run_autotune(InProcessRig(SimulatedTestbed(stage, sc.trajectory, start), sc.frf), campaign)
    true_s_db = [judge(NARROW_FIRST_MODE, p).max_s_db for p in res.applied]
    over = [s for s in true_s_db if s > fb.bound.constant_db + fb.epsilon_db]
    if not welch_fit:  # the failure the fit removes: the notch and |S| judged on the smoothed peak
        assert over
        return
    assert res.applied and not over
    assert res.placement is not None
    fitted = [r for r in res.placement.resonances if r.fit is not None]
    assert len(fitted) == 2
    for r, m in zip(fitted, NARROW_FIRST_MODE.modes[:2], strict=True):
        assert r.f_hz == pytest.approx(m.f_hz, rel=1e-3) and r.damping == pytest.approx(m.damping, rel=0.1)

"""The family oracle: its fast error path against the full simulation, its bound judged by python-control, its search
against a brute-force grid, its determinism, and the least-squares feedforward against the full simulation of the
gains it solves, a Gauss-Newton step from full simulations, the stage's physics, and the normal equations worked by
hand on a rigid mass.

Tolerances: the fast path runs the emulator's own compiled loop on the same inputs, so its ``J_e`` and errors equal
the full simulation's exactly; the least-squares feedforward's errors are a superposition of one run per gain and
one per realisation, equal to a full simulation with the solved feedforward to :data:`LS_ULPS` ulps of the largest
reference position: the rounding of ``e = r - y`` itself, in both (measured at most 10.4 ulps of 0.114 m, 1.4e-16 m,
with two gains or four; with four the error left is 6e-9 m, so that is 1e-8 of it), and their ``J_e`` to
``sqrt(2 J_e)`` times that; ``pytest.approx`` is given ``abs=0`` where it is given ``rel`` (its default absolute
1e-12 would pass any two ``J_e`` of 1e-15 m^2). The bound allows 1e-3 dB between python-control's realisation and
the project's.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from ift_ros.core.emulate.testbed import SimulatedTestbed, StageModel
from ift_ros.core.model.controllers import FEEDFORWARD_NAMES, ControllerParams, LowPass, Notch
from ift_ros.core.model.modal import parse_modal_stage
from ift_ros.core.model.plants import mass_damper
from ift_ros.core.model.trajectories import JerkProfile, point_to_point
from ift_ros.core.scenario import Scenario, load_scenario, safe_load
from ift_ros.core.study.family_oracle import (
    FamilyOracleResult,
    FamilyProblem,
    FamilySpace,
    FastEvaluator,
    family_oracle,
    family_spaces,
    rigid_mass_kg,
)
from ift_ros.core.study.oracle import EVALUATION_IDS, evaluation_cost
from ift_ros.core.study.true_sensitivity import true_grid, true_sensitivity
from ift_ros.core.tune.tuning import window_mask
from ift_ros.errors import InvalidParameterError
from ift_ros.testing.judge import judge

LS_ULPS = 32
"""The superposed errors' tolerance, in ulps of the largest reference position (see the module docstring)."""
BOUND_TOLERANCE_DB = 1e-3
PID_ONLY = FamilySpace(0, tune_lowpass=False, crossover_hz=(30.0, 300.0), fd_hz=(5.0, 200.0), fi_hz=(0.5, 50.0))
"""The tiny problem: kp, fd, fi over a decade or two each, the scenario's low-pass, no filters."""
ONE_ID = EVALUATION_IDS[:1]
ALL_GAINS = ("ff_acc", "ff_vel", "ff_jerk", "ff_snap")
"""Every gain, the default fit on a fourth-order (snap-limited) reference such as the shipped modal stages'."""


@pytest.fixture(scope="module")
def low_mode() -> Scenario:
    return load_scenario("modal_stage_low_mode")


@pytest.fixture(scope="module")
def rounding_m(low_mode: Scenario) -> float:
    """:data:`LS_ULPS` ulps of the largest position of the scenario's reference (m)."""
    r = (
        SimulatedTestbed(low_mode.stage, low_mode.trajectory, low_mode.controller)
        .run(experiment_id=1, kind="oracle")
        .r_m
    )
    return float(LS_ULPS * np.spacing(np.max(np.abs(r))))


def problem_of(sc: Scenario, *, ids: tuple[int, ...] = EVALUATION_IDS, feedforward: str = "kept") -> FamilyProblem:
    fb = sc.campaign.feedback
    return FamilyProblem(
        sc.stage,
        sc.trajectory,
        sc.controller,
        fb.bound,
        sc.campaign.placement.margin_db,
        fb.window,
        ids=ids,
        feedforward=feedforward,
    )


def notched(sc: Scenario) -> ControllerParams:
    """A higher-bandwidth set with a notch on the 640 Hz mode (a member of the family, not any campaign's)."""
    return replace(
        sc.controller,
        kp=4.0e6,
        fd_hz=45.0,
        fi_hz=12.0,
        lowpass=LowPass(900.0, 0.7),
        notches=(Notch(640.0, 0.02, 660.0, 0.2),),
    )


def test_fast_path_equals_the_full_simulation(low_mode: Scenario) -> None:
    sc = low_mode
    window = sc.campaign.feedback.window
    ev = FastEvaluator(sc.stage, sc.trajectory, sc.controller, window)
    for p in (sc.controller, notched(sc)):
        assert ev.cost(p) == evaluation_cost(sc.stage, sc.trajectory, p, window)
        errors = ev.errors(p)
        assert errors is not None
        tb = SimulatedTestbed(sc.stage, sc.trajectory, p)
        for i, e in zip(EVALUATION_IDS, errors, strict=True):
            assert np.array_equal(e, tb.run(experiment_id=i, kind="oracle").e_m)


@pytest.mark.parametrize("names", [None, ("ff_acc", "ff_vel")], ids=["default-all-gains", "two-gains"])
def test_least_squares_feedforward_matches_the_full_simulation(
    low_mode: Scenario, rounding_m: float, names: tuple[str, ...] | None
) -> None:
    """On a stage with a delay and modes, under a fourth-order reference: the superposed errors of the solved gains
    are the full simulation's, for every gain (the default) and for a subset (the others keep the base's values,
    here a non-zero ``ff_jerk``)."""
    sc = low_mode
    window = sc.campaign.feedback.window
    base = sc.controller if names is None else replace(sc.controller, ff_jerk=1.5e-3)
    ev = FastEvaluator(sc.stage, sc.trajectory, base, window, names=names)
    assert ev.names == (ALL_GAINS if names is None else names)
    for p in (sc.controller, notched(sc)):
        fit, errors = ev.least_squares_errors(p)
        assert fit.names == ev.names and all(math.isfinite(v) for v in fit.feedforward)
        q = fit.applied(p)
        assert (q.ff_acc, q.ff_vel) == fit.values[:2]
        assert q.ff_jerk == (fit.values[2] if names is None else 1.5e-3)
        tb = SimulatedTestbed(sc.stage, sc.trajectory, q)
        for i, e in zip(EVALUATION_IDS, errors, strict=True):
            full = tb.run(experiment_id=i, kind="oracle").e_m
            assert np.max(np.abs(e - full)) <= rounding_m
        j_full = evaluation_cost(sc.stage, sc.trajectory, q, window)
        assert fit.cost_e == pytest.approx(j_full, rel=0.0, abs=math.sqrt(2.0 * j_full) * rounding_m)
        assert fit.cost_e <= ev.cost(p)  # the base's feedforward is one of the candidates


def full_errors(stage: StageModel, traj: JerkProfile, p: ControllerParams, window: tuple[str, ...]) -> np.ndarray:
    """The windowed servo error (m) of ``p`` on each evaluation realisation, by full simulation, shape (4, n)."""
    tb = SimulatedTestbed(stage, traj, p)
    out = []
    for i in EVALUATION_IDS:
        tr = tb.run(experiment_id=i, kind="oracle")
        out.append(tr.e_m[window_mask(tr, traj, window)])
    return np.array(out)


def test_least_squares_feedforward_is_stationary_under_a_gauss_newton_step_from_full_simulations(
    low_mode: Scenario,
) -> None:
    """The four gains solved on the delayed modal stage: one Gauss-Newton step of the mean ``J_e``, its Jacobian
    and residual from full simulations only (each gain moved by 1 %, the loop linear in it), would lower ``J_e`` by
    less than 1e-6 of it; from the same gains with ``ff_snap`` zeroed it restores ``ff_snap``."""
    sc = low_mode
    window = sc.campaign.feedback.window
    theta = np.array(FastEvaluator(sc.stage, sc.trajectory, sc.controller, window).least_squares(sc.controller).values)

    def gauss_newton(th: np.ndarray) -> tuple[np.ndarray, float]:
        """The step from ``th`` and the share of ``J_e`` it removes (exact for a loop linear in the gains)."""
        e0 = full_errors(sc.stage, sc.trajectory, sc.controller.with_feedforward_vector(ALL_GAINS, th), window)
        cols = []
        for k in range(len(th)):
            d = np.zeros(len(th))
            d[k] = 0.01 * abs(theta[k])
            moved = sc.controller.with_feedforward_vector(ALL_GAINS, th + d)
            cols.append(((full_errors(sc.stage, sc.trajectory, moved, window) - e0) / d[k]).ravel())
        a = np.column_stack(cols)
        step = np.linalg.lstsq(a, -e0.ravel(), rcond=None)[0]
        return step, float(np.sum((a @ step) ** 2) / np.sum(e0**2))

    assert gauss_newton(theta)[1] < 1e-6
    step, removed = gauss_newton(theta * np.array([1.0, 1.0, 1.0, 0.0]))
    assert removed > 0.5
    assert step[3] == pytest.approx(theta[3], rel=1e-6, abs=0.0)


def test_least_squares_jerk_and_snap_gains_are_the_stages_physics(low_mode: Scenario) -> None:
    """On the 20 kg stage with one sample of delay ``T`` and modes ``(f_i, g_i)``: ``ff_jerk`` is ``m T`` (1 %;
    ``ControllerParams``' reading) and ``ff_snap`` is ``F = m s^2 / (P ZOH)`` expanded to ``s^4``:
    ``-m sum(+-g_i / w_i^2) + m T^2/2 - m Ts^2/24`` (3 %: the next terms of the modes' expansion and the feedback's
    share of the window move it); each gain dropped leaves ``J_e`` at least 3 times higher (measured 5.2 for
    ``ff_snap`` and 680 for ``ff_jerk`` with the notched set)."""
    sc = low_mode
    window = sc.campaign.feedback.window
    m_kg, delay_s, ts_s = 20.0, 1e-4, 1e-4
    modes = ((640.0, 0.5, 1.0), (1530.0, 0.3, 1.0), (2750.0, 0.15, -1.0))  # f_hz, gain, +1 collocated
    compliance = sum(sign * g / (2 * math.pi * f) ** 2 for f, g, sign in modes)
    snap = -m_kg * compliance + m_kg * delay_s**2 / 2 - m_kg * ts_s**2 / 24
    for p in (sc.controller, notched(sc)):
        fit = FastEvaluator(sc.stage, sc.trajectory, sc.controller, window).least_squares(p)
        assert fit.gains["ff_jerk"] == pytest.approx(m_kg * delay_s, rel=0.01, abs=0.0)
        assert fit.gains["ff_snap"] == pytest.approx(snap, rel=0.03, abs=0.0)
        for dropped in ("ff_jerk", "ff_snap"):
            fewer = tuple(n for n in ALL_GAINS if n != dropped)
            base = replace(sc.controller, ff_jerk=0.0, ff_snap=0.0)
            assert FastEvaluator(sc.stage, sc.trajectory, base, window, names=fewer).least_squares(p).cost_e > (
                3.0 * fit.cost_e
            )


def test_least_squares_refuses_snap_on_a_third_order_reference_and_fits_three_gains_by_default() -> None:
    stage = StageModel(mass_damper(k=1.0, m=20.0, b=0.0))
    traj = point_to_point(scan_velocity_m_s=0.25, a_max_m_s2=5.0, j_max_m_s3=1000.0, scan_time_s=0.1, lead_time_s=0.005)
    base = ControllerParams(kp=1e6, fd_hz=20.0, fi_hz=5.0, lowpass=LowPass(300.0, 0.7), ts_s=1e-4)
    assert FastEvaluator(stage, traj, base, ("scan",), (7,)).names == ("ff_acc", "ff_vel", "ff_jerk")
    with pytest.raises(InvalidParameterError, match="ff_snap"):
        FastEvaluator(stage, traj, base, ("scan",), (7,), names=FEEDFORWARD_NAMES)


def test_least_squares_feedforward_on_a_rigid_mass_is_the_normal_equations_solution() -> None:
    """``J(theta) = sum |e_0 + theta_a e_a + theta_v e_v|^2`` is a quadratic; its minimiser, by Cramer's rule on
    ``e_0``, ``e_a``, ``e_v`` taken from three full simulations, is what the oracle's least squares returns; and on
    a rigid mass with no disturbance it is ``ff_acc = m`` to the hold's third-order residual (``j Ts^3 / 12`` a
    sample in position), ``ff_vel`` near 0."""
    m_kg = 20.0
    stage = StageModel(mass_damper(k=1.0, m=m_kg, b=0.0))
    traj = point_to_point(scan_velocity_m_s=0.25, a_max_m_s2=5.0, j_max_m_s3=1000.0, scan_time_s=0.1, lead_time_s=0.005)
    window = ("acceleration", "scan")
    fc = 60.0
    base = ControllerParams(
        kp=m_kg * (2 * math.pi * fc) ** 2 / math.sqrt(10.0),
        fd_hz=fc / 3,
        fi_hz=fc / 8,
        lowpass=LowPass(5 * fc, 0.7),
        ts_s=1e-4,
    )
    ids = (7,)

    def error(ff_acc: float, ff_vel: float) -> np.ndarray:
        tr = SimulatedTestbed(stage, traj, replace(base, ff_acc=ff_acc, ff_vel=ff_vel)).run(experiment_id=7)
        return tr.e_m[window_mask(tr, traj, window)]

    e0 = error(0.0, 0.0)
    ea = error(1.0, 0.0) - e0
    ev_ = error(0.0, 1.0) - e0
    # d/dtheta |e0 + A theta|^2 = 0: [[ea.ea, ea.ev], [ev.ea, ev.ev]] theta = -[ea.e0, ev.e0]
    g11, g12, g22 = ea @ ea, ea @ ev_, ev_ @ ev_
    r1, r2 = -(ea @ e0), -(ev_ @ e0)
    det = g11 * g22 - g12 * g12
    theta_a, theta_v = (r1 * g22 - g12 * r2) / det, (g11 * r2 - g12 * r1) / det

    fit = FastEvaluator(stage, traj, base, window, ids, names=("ff_acc", "ff_vel")).least_squares(base)
    assert fit.ff_acc == pytest.approx(theta_a, rel=1e-9, abs=0.0)  # measured 6e-13
    assert fit.ff_vel == pytest.approx(theta_v, abs=1e-8)  # N s/m; both about 1e-10
    assert fit.ff_acc == pytest.approx(m_kg, rel=1e-4, abs=0.0)  # measured 20.000108 kg
    assert abs(fit.ff_vel) < 1e-6  # N s/m: no damping to compensate
    j_mass = float(error(m_kg, 0.0) @ error(m_kg, 0.0)) / (2 * len(e0))
    assert fit.cost_e <= j_mass  # the analytic F = m a is one candidate


def tiny(seed: int = 0) -> FamilyOracleResult:
    """PID only (kp, fd, fi; the scenario's low-pass), one realisation: a search of seconds."""
    sc = load_scenario("modal_stage_low_mode")
    return family_oracle(
        problem_of(sc, ids=ONE_ID), spaces=(PID_ONLY,), seed=seed, maxiter=6, popsize=5, finishes=1, finish_maxiter=20
    )


@pytest.fixture(scope="module")
def tiny_result() -> FamilyOracleResult:
    return tiny(0)


def test_search_is_no_worse_than_a_brute_force_grid(low_mode: Scenario, tiny_result: FamilyOracleResult) -> None:
    sc = low_mode
    prob = problem_of(sc, ids=ONE_ID)
    ev = FastEvaluator(sc.stage, sc.trajectory, sc.controller, prob.window, ONE_ID)
    mass = rigid_mass_kg(sc.stage.plant)
    bounds = PID_ONLY.bounds(sc.stage.ts_s, prob.notch_ratio_max)
    axes = [np.linspace(lo, hi, 6) for lo, hi in bounds]  # 216 controllers, log-spaced
    f = true_grid(sc.stage.ts_s)
    p = sc.stage.plant.response(f)
    grid_best = math.inf
    for x in np.array(np.meshgrid(*axes)).reshape(3, -1).T:
        q = PID_ONLY.decode(x, sc.controller, mass)
        if q is None:
            continue
        v = true_sensitivity(sc.stage.plant, q, prob.bound, f_hz=f, plant_response=p)
        if v.stable and v.g_db <= -prob.margin_db:
            grid_best = min(grid_best, ev.cost(q))
    assert math.isfinite(grid_best)
    res = tiny_result
    assert res.cost_e <= grid_best
    assert res.cost_e == evaluation_cost(sc.stage, sc.trajectory, res.params, prob.window, ONE_ID)


def test_search_is_deterministic_for_a_seed(tiny_result: FamilyOracleResult) -> None:
    a, b = tiny_result, tiny(0)
    assert a.params == b.params
    assert a.cost_e == b.cost_e
    assert a.best.evaluations == b.best.evaluations


def test_the_oracle_keeps_the_bound_on_the_true_plant_judged_by_python_control(low_mode: Scenario) -> None:
    sc = low_mode
    res = family_oracle(
        problem_of(sc, ids=ONE_ID),
        spaces=(FamilySpace(1),),
        seed=1,
        maxiter=3,
        popsize=4,
        finishes=1,
        finish_maxiter=15,
    )
    stage = parse_modal_stage(safe_load(Path(sc.source).read_text())["plant"])
    limit = sc.campaign.feedback.bound.constant_db - sc.campaign.placement.margin_db
    for s in res.structures:
        v = judge(stage, s.params)
        assert v.stable
        assert v.max_s_db <= limit + BOUND_TOLERANCE_DB
        for n in s.params.notches:  # autotune's structure rules
            assert 1 / 1.1 - 1e-12 <= n.fp_hz / n.fz_hz <= 1.1 + 1e-12
            assert n.zeta_z <= n.zeta_p * (1 + 1e-12)
    assert res.cost_e_kept == res.cost_e  # the same simulation
    assert res.cost_e_least_squares <= res.cost_e_kept


def test_search_with_the_least_squares_feedforward(low_mode: Scenario, rounding_m: float) -> None:
    """The pick carries its least-squares feedforward of every gain (the reference is fourth order), and its
    ``J_e`` is the full simulation's."""
    sc = low_mode
    prob = problem_of(sc, ids=ONE_ID, feedforward="least_squares")
    res = family_oracle(prob, spaces=(PID_ONLY,), maxiter=2, popsize=4, finishes=1, finish_maxiter=10)
    fit = res.feedforward_least_squares
    assert fit is not None and fit.names == ALL_GAINS
    assert res.params.feedforward_vector(ALL_GAINS).tolist() == list(fit.values)
    j_full = evaluation_cost(sc.stage, sc.trajectory, res.params, prob.window, ONE_ID)
    tol = math.sqrt(2.0 * j_full) * rounding_m
    assert res.cost_e == pytest.approx(j_full, rel=0.0, abs=tol)
    assert res.cost_e_least_squares == pytest.approx(j_full, rel=0.0, abs=tol)
    assert res.cost_e <= res.cost_e_kept


def test_a_smaller_structure_embeds_as_the_same_controller(low_mode: Scenario) -> None:
    """A structure with more filters contains one with fewer: the identity filters leave ``J_e`` and ``|S|``."""
    sc = low_mode
    ev = FastEvaluator(sc.stage, sc.trajectory, sc.controller, sc.campaign.feedback.window, ONE_ID)
    mass = rigid_mass_kg(sc.stage.plant)
    small, big = FamilySpace(0), FamilySpace(2)
    x = np.array([math.log(v) for v in (80.0, 30.0, 8.0, 500.0, 0.7)])
    xb = big.embed(x, small, sc.stage.ts_s, 1.1)
    assert xb is not None and len(xb) == 13
    q0, q2 = small.decode(x, sc.controller, mass), big.decode(xb, sc.controller, mass)
    assert q0 is not None and q2 is not None and len(q2.notches) == 2
    assert ev.cost(q2) == pytest.approx(ev.cost(q0), rel=1e-9, abs=0.0)
    assert small.embed(xb, big, sc.stage.ts_s, 1.1) is None


def test_problem_refuses_an_unknown_feedforward_mode(low_mode: Scenario) -> None:
    with pytest.raises(InvalidParameterError, match="feedforward"):
        problem_of(low_mode, feedforward="tuned")


def test_the_named_boxes_and_a_refused_name() -> None:
    wide, fd2 = family_spaces("wide"), family_spaces("fd2")
    assert [s.n_filters for s in wide] == [0, 1, 2] and wide[2] == FamilySpace(2)
    assert fd2[1].fd_hz == (2.0, 2000.0) and fd2[1].filter_hz == (50.0, None) and fd2[1].n_filters == 1
    for small, big in zip(fd2, wide, strict=True):  # the wide box holds the fd2 one
        assert big.fd_hz[0] < small.fd_hz[0] and big.fi_hz[0] < small.fi_hz[0]
        assert big.crossover_hz[0] < small.crossover_hz[0] and big.filter_hz[0] < small.filter_hz[0]
    with pytest.raises(InvalidParameterError, match="box"):
        family_spaces("narrow")

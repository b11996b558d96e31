"""The loop design on an FRF: the problem handed to SLSQP (start, box, constraint, options) pinned by hand, the
objective and constraint it optimises rebuilt with python-control, the walk back along the path, and the numbers
the design reports."""

from __future__ import annotations

import functools
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import pytest
import scipy.optimize as real_opt

from ift_ros.core.identify.frf import FrequencyResponse
from ift_ros.core.identify.rigid_body import fit_rigid_body
from ift_ros.core.model.controllers import ControllerParams, LowPass
from ift_ros.core.model.loop_response import FeedbackResponse
from ift_ros.core.tune import placement
from ift_ros.core.tune.ift import SensitivityBound
from ift_ros.core.tune.placement import PlacementSettings, design_loop
from ift_ros.core.tune.safety import check_controller
from ift_ros.errors import InvalidParameterError
from ift_ros.testing.judge import controller_tf
from tests.core.identify.test_resonances import STAGE, TS

F = np.arange(6.0, 4500.0, 6.0)
FRF = FrequencyResponse(F, STAGE.plant(TS).response(F), np.full(F.shape, 0.999))
START = ControllerParams(kp=8e5, fd_hz=20.0, fi_hz=6.0, lowpass=LowPass(300.0, 0.7), ts_s=TS)
NYQ = 0.5 / TS
BOUND = SensitivityBound(((6.0, 5.5), (4500.0, 7.0)))  # a curve: S_b differs from point to point
SETTINGS = PlacementSettings(margin_db=0.5)
MASS = fit_rigid_body(FRF).mass_kg  # the rigid-body line, tested on its own
F_DESIGN = 702.0  # a point of F: the band is f <= 702 Hz


def _s_db(p: ControllerParams, frf: FrequencyResponse = FRF) -> np.ndarray:
    c = np.asarray(controller_tf(p)(np.exp(1j * 2 * np.pi * frf.f_hz * TS)))
    return np.asarray(-20 * np.log10(np.abs(1 + c * frf.response)))


def _sb(f: np.ndarray) -> np.ndarray:
    """The bound by hand: linear in log f from 5.5 dB at 6 Hz to 7 dB at 4500 Hz."""
    return np.asarray(5.5 + 1.5 * np.log(f / 6.0) / np.log(4500.0 / 6.0))


def _objective(p: ControllerParams) -> float:
    band = F <= F_DESIGN
    w = 1.0 / F[band]
    return float(np.sum(w * _s_db(p)[band]) / np.sum(w))


def _params(x: np.ndarray) -> ControllerParams:
    kp, fd, fi, lp = np.exp(x)
    return ControllerParams(kp=kp, fd_hz=fd, fi_hz=fi, lowpass=LowPass(lp, SETTINGS.lowpass_zeta), ts_s=TS)


@dataclass
class Seen:
    calls: list[tuple[Any, ...]] = field(default_factory=list)
    kw: list[dict[str, Any]] = field(default_factory=list)
    res_x: list[np.ndarray] = field(default_factory=list)


def _record(monkeypatch: pytest.MonkeyPatch, step: Any = None) -> Seen:
    """Stand in for ``scipy.optimize.minimize``: record the problem, solve it for real, and (with ``step``) hand
    back ``step(x0, x_opt)`` as the solution instead."""
    seen = Seen()
    solve = real_opt.minimize

    def minimize(fun: Any, x0: Any, **kw: Any) -> Any:
        seen.calls.append((fun, np.array(x0)))
        seen.kw.append(kw)
        res = solve(fun, x0, **kw)
        if step is not None:
            res.x = step(np.array(x0), np.asarray(res.x))
        seen.res_x.append(np.asarray(res.x))
        return res

    monkeypatch.setattr(real_opt, "minimize", minimize)  # what slsqp_design calls: it imports scipy.optimize
    return seen


def _design(**kw: Any) -> Any:
    return design_loop(FRF, fit_rigid_body(FRF), START, (), BOUND, SETTINGS, f_design_hz=F_DESIGN, **kw)


def test_the_problem_posed_to_slsqp(monkeypatch: pytest.MonkeyPatch) -> None:
    """x0 is the log of a family member on the crossover grid geomspace(5, 0.2 nyq, 60); the box is
    1e-3..1e3 kp, fd 0.5..0.3 nyq, fi 0.1..0.3 nyq, low-pass 20 Hz..0.45 nyq; margin >= 1e-6 dB; SLSQP, 200 its,
    1e-14; the objective's and the constraint's Jacobians those of python-control's rebuild."""
    seen = _record(monkeypatch)
    d = _design()
    assert d is not None
    (fun, x0), kw = seen.calls[0], seen.kw[0]
    fd = float(np.exp(x0[1]))
    fc = 3.0 * fd
    grid = np.geomspace(5.0, 0.2 * NYQ, 60)
    assert np.min(np.abs(grid - fc)) < 1e-9 * fc
    kp = MASS * (2 * np.pi * fc) ** 2 / np.sqrt(10.0)
    np.testing.assert_allclose(np.exp(x0), [kp, fc / 3, fc / 8, min(5 * fc, 0.45 * NYQ)], rtol=1e-9)
    assert kw["method"] == "SLSQP"
    assert kw["options"] == {"maxiter": 200, "ftol": 1e-14}
    b = kw["bounds"]
    np.testing.assert_allclose(np.exp(b.lb), [1e-3 * kp, 0.5, 0.1, 20.0], rtol=1e-9)
    np.testing.assert_allclose(np.exp(b.ub), [1e3 * kp, 0.3 * NYQ, 0.3 * NYQ, 0.45 * NYQ], rtol=1e-9)
    (con,) = kw["constraints"]
    assert con.lb == 1e-6 and con.ub == np.inf
    # The family point passes with its |S| under S_b - margin, and the next crossover on the grid does not.
    p0 = _params(x0)
    assert np.max(_s_db(p0) - (_sb(F) - 0.5)) <= 1e-9
    k = int(np.argmin(np.abs(grid - fc)))
    nxt = grid[k + 1]
    p1 = _params(np.log([MASS * (2 * np.pi * nxt) ** 2 / np.sqrt(10.0), nxt / 3, nxt / 8, min(5 * nxt, 0.45 * NYQ)]))
    assert np.max(_s_db(p1) - (_sb(F) - 0.5)) > 0.0
    # The objective and the constraint at x0, rebuilt with python-control.
    assert fun(x0) == pytest.approx(_objective(p0), abs=1e-6)
    margin = con.fun(x0)
    assert margin.shape == F.shape
    np.testing.assert_allclose(margin, _sb(F) - 0.5 - _s_db(p0), atol=1e-6)
    # Outside the box both are evaluated at the clipped point.
    far_hi = x0 + np.array([20.0, 0.0, 0.0, 0.0])
    clip_hi = np.array([b.ub[0], x0[1], x0[2], x0[3]])
    assert fun(far_hi) == pytest.approx(_objective(_params(clip_hi)), abs=1e-4)
    np.testing.assert_allclose(con.fun(far_hi), _sb(F) - 0.5 - _s_db(_params(clip_hi)), atol=1e-4)
    far_lo = x0 - np.array([20.0, 0.0, 0.0, 0.0])
    clip_lo = np.array([b.lb[0], x0[1], x0[2], x0[3]])
    assert fun(far_lo) == pytest.approx(_objective(_params(clip_lo)), abs=1e-4)
    # The Jacobians handed to SLSQP: central differences of python-control's rebuild (step 1e-3 in log: its
    # polynomial evaluation rounds at ~1e-9 dB, which a smaller step amplifies).
    h = 1e-3
    for j in range(4):
        e = h * np.eye(4)[j]
        up, down = _params(x0 + e), _params(x0 - e)
        d_obj = (_objective(up) - _objective(down)) / (2 * h)
        assert kw["jac"](x0)[j] == pytest.approx(d_obj, rel=3e-5)
        d_margin = -(_s_db(up) - _s_db(down)) / (2 * h)
        np.testing.assert_allclose(con.jac(x0)[:, j], d_margin, rtol=0, atol=3e-5 * np.max(np.abs(d_margin)))
    # A point outside the controller's declared ranges (stood in for: the integral corner above the derivative
    # corner) is 1e3 dB and a constraint violated by 1e3 dB at every frequency.
    bad = np.array([x0[0], b.lb[1], b.ub[2], x0[3]])

    def refusing(self: FeedbackResponse, rho: np.ndarray) -> np.ndarray:
        return np.asarray(rho[2] <= rho[1])

    monkeypatch.setattr(FeedbackResponse, "admissible", refusing)
    assert fun(bad) == 1e3
    np.testing.assert_array_equal(con.fun(bad), np.full(F.shape, -1e3))


def test_the_reported_numbers_are_those_of_the_chosen_loop() -> None:
    """The objective, ``max(|S| - S_b)`` and the crossover (first |C P| < 1) of the chosen loop, by python-control."""
    d = _design()
    assert d is not None
    assert d.objective_db == pytest.approx(_objective(d.params), abs=1e-6)
    assert d.g_db == pytest.approx(float(np.max(_s_db(d.params) - _sb(F))), abs=1e-6)
    c = np.asarray(controller_tf(d.params)(np.exp(1j * 2 * np.pi * F * TS)))
    fc = F[np.nonzero(np.abs(c * FRF.response) < 1.0)[0][0]]
    assert d.crossover_hz == fc
    assert np.max(_s_db(d.params) - (_sb(F) - 0.5)) <= 1e-6


def _passes(x: np.ndarray) -> bool:
    return bool(np.max(_s_db(_params(x)) - (_sb(F) - 0.5)) <= 0.0)


@pytest.mark.parametrize("k", [1.0, 0.5, 2.0, 4.0])
def test_the_design_walks_back_along_the_path_to_the_first_passing_better_point(
    monkeypatch: pytest.MonkeyPatch, k: float
) -> None:
    """SLSQP's answer stood in for by ``x0 + k (x_opt - x0)``; the design takes the first of the full, half and
    quarter steps toward it that passes and lowers the objective (or the family point), judged by python-control."""
    seen = _record(monkeypatch, step=lambda x0, xo: x0 + k * (xo - x0))
    d = _design()
    assert d is not None
    x0, xr = seen.calls[0][1], seen.res_x[0]
    got = np.log([d.params.kp, d.params.fd_hz, d.params.fi_hz, d.params.lowpass.f_hz])
    expected = x0
    for frac in (1.0, 0.5, 0.25):
        x = x0 + frac * (xr - x0)
        try:
            better = _passes(x) and _objective(_params(x)) < _objective(_params(x0))
        except InvalidParameterError:  # a corner below its declared floor: not a controller
            better = False
        if better:
            expected = x
            break
    np.testing.assert_allclose(got, expected, atol=1e-9)


def test_every_loop_is_gated_on_each_frf_with_the_bound_and_epsilon_0_5(monkeypatch: pytest.MonkeyPatch) -> None:
    """The gate sees the bound, ``epsilon_db=0.5`` by default, and both FRFs when a second one is given; the
    constraint covers both FRFs' points against the bound at each."""
    gated: list[tuple[FrequencyResponse, SensitivityBound, float]] = []
    real_check = check_controller

    def check(params: ControllerParams, frf: FrequencyResponse, *, bound: SensitivityBound, epsilon_db: float) -> Any:
        gated.append((frf, bound, epsilon_db))
        return real_check(params, frf, bound=bound, epsilon_db=epsilon_db)

    monkeypatch.setattr(placement, "check_controller", check)
    seen = _record(monkeypatch)
    f2 = F[::2]
    other = FrequencyResponse(f2, FRF.response[::2] * 1.05, FRF.coherence[::2])
    assert _design(also=other) is not None
    assert gated and all(b is BOUND and e == 0.5 for _, b, e in gated)
    assert {id(g) for g, _, _ in gated} == {id(FRF), id(other)}
    x0 = seen.calls[0][1]
    (con,) = seen.kw[0]["constraints"]
    s_all = np.concatenate([_s_db(_params(x0)), _s_db(_params(x0), other)])
    np.testing.assert_allclose(con.fun(x0), np.concatenate([_sb(F), _sb(f2)]) - 0.5 - s_all, atol=1e-6)


@pytest.mark.parametrize("also_same", [False, True])
def test_one_frf_is_judged_once(monkeypatch: pytest.MonkeyPatch, also_same: bool) -> None:
    """Without a second FRF, or with the same one again, the constraint and the gate cover the FRF once."""
    gated: list[FrequencyResponse] = []
    real_check = check_controller

    def check(params: ControllerParams, frf: FrequencyResponse, *, bound: SensitivityBound, epsilon_db: float) -> Any:
        gated.append(frf)
        return real_check(params, frf, bound=bound, epsilon_db=epsilon_db)

    monkeypatch.setattr(placement, "check_controller", check)
    seen = _record(monkeypatch)
    assert (_design(also=FRF) if also_same else _design()) is not None
    (con,) = seen.kw[0]["constraints"]
    assert con.fun(seen.calls[0][1]).shape == F.shape
    assert gated and all(g is FRF for g in gated)


def test_a_design_band_below_the_first_point_is_refused() -> None:
    with pytest.raises(InvalidParameterError) as e:
        design_loop(FRF, fit_rigid_body(FRF), START, (), BOUND, SETTINGS, f_design_hz=5.0)
    assert (e.value.name, e.value.value, e.value.allowed) == (
        "f_design_hz",
        5.0,
        "must lie above the FRF's first point 6 Hz",
    )


def test_no_loop_under_0_db_everywhere() -> None:
    """Under S_b - margin = 0 dB at every frequency no loop exists (Bode's integral): ``None``."""
    rb = fit_rigid_body(FRF)
    assert design_loop(FRF, rb, START, (), SensitivityBound(0.5), SETTINGS, f_design_hz=F_DESIGN) is None


GRID = np.geomspace(5.0, 0.2 * NYQ, 60)


def _family_x(fc: float) -> np.ndarray:
    return np.log([MASS * (2 * np.pi * fc) ** 2 / np.sqrt(10.0), fc / 3, fc / 8, min(5 * fc, 0.45 * NYQ)])


@functools.cache
def _last_passing() -> int:
    """The last grid crossover whose family member keeps |S| under S_b - margin (python-control), scanning up."""
    ok = [k for k, fc in enumerate(GRID) if _passes(_family_x(float(fc)))]
    assert ok and ok == list(range(ok[0], ok[-1] + 1))  # one run of passing crossovers
    return ok[-1]


@pytest.mark.parametrize(("refused", "start_back"), [(1, 0), (5, 6), (4, 0)])
def test_the_crossover_scan_stops_past_1_5_times_the_last_passing_crossover(
    monkeypatch: pytest.MonkeyPatch, refused: int, start_back: int
) -> None:
    """The gate (stood in for) refuses the ``refused`` crossovers just below the last one that passes: a gap of
    one or four steps (x1.094 each, up to x1.43) is crossed, a gap of five (x1.57 > 1.5) ends the scan."""
    top = _last_passing()
    gap = {float(GRID[k]) for k in range(top - refused, top)}
    real_check = check_controller

    def check(params: ControllerParams, frf: FrequencyResponse, *, bound: SensitivityBound, epsilon_db: float) -> Any:
        r = real_check(params, frf, bound=bound, epsilon_db=epsilon_db)
        if any(abs(3.0 * params.fd_hz - g) < 1e-9 * g for g in gap):
            return replace(r, safe=False)
        return r

    monkeypatch.setattr(placement, "check_controller", check)
    seen = _record(monkeypatch)
    assert _design() is not None
    expected = GRID[top - start_back]
    assert 3.0 * np.exp(seen.calls[0][1][1]) == pytest.approx(expected, rel=1e-9)


def test_a_family_member_that_cannot_be_built_is_skipped(monkeypatch: pytest.MonkeyPatch) -> None:
    """A crossover whose member raises is passed over and the scan goes on to the last passing crossover."""
    top = _last_passing()
    real_family = placement.pid_family

    def family(fc_hz: float, *args: Any) -> ControllerParams:
        if fc_hz < GRID[top - 1]:
            raise InvalidParameterError("fc_hz", fc_hz, "stood in for an unbuildable member")
        return real_family(fc_hz, *args)

    monkeypatch.setattr(placement, "pid_family", family)
    seen = _record(monkeypatch)
    assert _design() is not None
    assert 3.0 * np.exp(seen.calls[0][1][1]) == pytest.approx(GRID[top], rel=1e-9)


def test_a_loop_crossing_over_beyond_the_frf_reports_the_frfs_last_point(monkeypatch: pytest.MonkeyPatch) -> None:
    """On an FRF of 6..18 Hz, with the gate stood in for by one that accepts every loop, |C P| > 1 at every point
    (checked by python-control): the crossover reported is the FRF's last point, 18 Hz."""
    fs = np.arange(6.0, 19.0, 1.0)
    short = FrequencyResponse(fs, STAGE.plant(TS).response(fs), np.full(fs.shape, 0.999))
    real_check = check_controller

    def accept(params: ControllerParams, frf: FrequencyResponse, *, bound: SensitivityBound, epsilon_db: float) -> Any:
        return replace(real_check(params, frf, bound=bound, epsilon_db=epsilon_db), safe=True)

    monkeypatch.setattr(placement, "check_controller", accept)
    d = design_loop(short, fit_rigid_body(short), START, (), SensitivityBound(6.0), SETTINGS, f_design_hz=18.0)
    assert d is not None
    c = np.asarray(controller_tf(d.params)(np.exp(1j * 2 * np.pi * fs * TS)))
    assert np.min(np.abs(c * short.response)) > 1.0
    assert d.crossover_hz == 18.0


def _plain_scan(grid: list[float], verdicts: list[bool | None]) -> int | None:
    """The crossover scan member by member, by hand: the last pass before the first refusal past 1.5 x it."""
    best = None
    for k, fc in enumerate(grid):
        if verdicts[k] is None:
            continue
        if verdicts[k]:
            best = k
        elif best is not None and fc > 1.5 * grid[best]:
            break
    return best


def _scan_of(
    grid: list[float], truth: list[bool | None], hints: list[bool | None]
) -> tuple[ControllerParams | None, list[float]]:
    """The scan on members that stand in for the family (the gate's verdict ``truth``), and the crossovers gated."""
    gated: list[float] = []

    def member(fc: float) -> ControllerParams | None:
        return None if truth[grid.index(fc)] is None else replace(START, fd_hz=fc / 3.0)

    def passes(p: ControllerParams) -> bool:
        k = int(np.argmin(np.abs(np.array(grid) - 3.0 * p.fd_hz)))
        gated.append(grid[k])
        return bool(truth[k])

    return placement._crossover_scan(grid, member, passes, lambda first: hints), gated


@pytest.mark.parametrize("seed", range(40))
def test_the_hinted_scan_answers_as_the_member_by_member_scan(seed: int) -> None:
    """Random patterns of passing, refused and unbuildable members, with hints that may pass more members than
    the gate does (never fewer): the scan's answer is the member-by-member scan's."""
    rng = np.random.default_rng(seed)
    n_pass = int(rng.integers(0, 60))
    truth: list[bool | None] = [k < n_pass for k in range(60)]
    for k in rng.choice(60, size=int(rng.integers(0, 12)), replace=False):
        truth[k] = None if rng.random() < 0.3 else bool(rng.random() < 0.2)
    hints = [None if t is None else bool(t or rng.random() < 0.1) for t in truth]
    grid = [float(fc) for fc in GRID]
    got, _ = _scan_of(grid, truth, hints)
    expected = _plain_scan(grid, truth)
    assert (None if got is None else 3.0 * got.fd_hz) == (None if expected is None else pytest.approx(grid[expected]))


@pytest.mark.parametrize("n_pass", [1, 2, 17, 40, 60])
def test_right_hints_gate_one_member_in_four_crossovers(n_pass: int) -> None:
    """Members 0..n_pass-1 pass and the hints say so: the scan gates member 0, every fourth after it (x1.43 < 1.5
    each) and the last passing one, and answers the last passing one."""
    grid = [float(fc) for fc in GRID]
    truth: list[bool | None] = [k < n_pass for k in range(60)]
    got, gated = _scan_of(grid, truth, truth)
    assert got is not None and 3.0 * got.fd_hz == pytest.approx(grid[n_pass - 1])
    assert gated == [grid[k] for k in sorted({*range(0, n_pass - 1, 4), n_pass - 1})]


def test_a_scan_the_hints_stop_at_an_unbuildable_member_goes_on() -> None:
    """Members 0..19 pass, 20..24 cannot be built (the hints call them refused) and 25 passes: the scan does not
    stop at member 24 (an unbuildable member is passed over) and answers member 25."""
    grid = [float(fc) for fc in GRID]
    truth: list[bool | None] = [k < 20 or k == 25 for k in range(60)]
    truth[20:25] = [None] * 5
    hints: list[bool | None] = [bool(t) for t in truth]
    got, _ = _scan_of(grid, truth, hints)
    assert got is not None and 3.0 * got.fd_hz == pytest.approx(grid[25])

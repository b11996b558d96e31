"""Autotune under a bound that is a curve ``S_b(f)``, and what each step reports, against a scripted rig.

The gate, the refinement's limit and each step's ``g_db`` read the bound at the FRF's frequencies; a constant bound
cannot tell that from reading it anywhere. Every expected value is computed here from python-control's controller
(:func:`tests.core.tune.test_autotune_steps._max_s_db`'s arithmetic) and the curve's own log-linear interpolation,
written out with numpy.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from ift_ros.core.identify.between_points import between_points
from ift_ros.core.model.trajectories import JerkProfile, snap_limited
from ift_ros.core.tune import autotune
from ift_ros.core.tune.autotune import AutotuneSettings, gate_candidate, run_autotune
from ift_ros.core.tune.ift import FeedbackSettings, SensitivityBound
from ift_ros.testing.judge import controller_tf
from tests.core.tune.test_autotune_feedforward import ScriptedFeedforward
from tests.core.tune.test_autotune_steps import EPS, HEAVY, MARGIN, PID, SCAN, Scripted, ScriptedRig, _campaign

CURVE = ((10.0, 9.0), (100.0, 6.0), (1000.0, 12.0))
"""A bound that falls from 9 dB at 10 Hz to 6 dB at 100 Hz, then rises to 12 dB at 1 kHz (log-linear between)."""


def curve_db(f_hz: np.ndarray) -> np.ndarray:
    """``CURVE`` interpolated linearly in log10 frequency, held flat beyond its ends."""
    f = np.log10(np.clip(f_hz, CURVE[0][0], CURVE[-1][0]))
    return np.asarray(np.interp(f, np.log10([p[0] for p in CURVE]), [p[1] for p in CURVE]))


def s_db(params: object, f_hz: np.ndarray, p: np.ndarray) -> np.ndarray:
    c = np.asarray(controller_tf(params)(np.exp(2j * np.pi * f_hz * PID.ts_s)))  # type: ignore[arg-type]
    return np.asarray(-20.0 * np.log10(np.abs(1.0 + c * p)))


def _curve_campaign(iterations: int, **kw: object) -> object:
    c = _campaign(iterations, **kw)  # type: ignore[arg-type]
    return replace(c, feedback=replace(c.feedback, bound=SensitivityBound(CURVE)))


def test_the_curve_is_what_the_tests_assume() -> None:
    b = SensitivityBound(CURVE)
    f = np.array([5.0, 10.0, 31.6227766, 100.0, 500.0, 2000.0])
    np.testing.assert_allclose(b.at(f), curve_db(f), rtol=0.0, atol=1e-9)


@pytest.mark.parametrize("over_db", [0.01, -0.01])
def test_the_gate_keeps_the_margin_under_the_curve(over_db: float) -> None:
    """The curve shifted so that max(|S| - (S_b(f) - margin)) is exactly ``over_db``: refused above, passed below."""
    over = float(np.max(s_db(PID, HEAVY.f_hz, HEAVY.response) - (curve_db(HEAVY.f_hz) - MARGIN)))
    shift = over - over_db
    bound = SensitivityBound(tuple((f, v + shift) for f, v in CURVE))
    reason = gate_candidate(PID, HEAVY, None, bound=bound, epsilon_db=10.0, margin_db=MARGIN)
    if over_db > 0:
        assert reason == "|S| exceeds S_b - margin on the measured FRF by 0.010 dB"
    else:
        assert reason == ""


def test_the_refinement_limit_and_each_steps_g_are_read_off_the_curve(monkeypatch: pytest.MonkeyPatch) -> None:
    """The step subproblem's limit is ``S_b(f) - margin`` at the FRF's points and between them; each step's ``g_db`` is
    ``max(|S| - S_b(f))`` of the set it leaves applied."""
    s = Scripted(PID, None)
    monkeypatch.setattr(autotune, "place_controller", s.place)
    monkeypatch.setattr(autotune, "ift_gradient", s.gradient)
    monkeypatch.setattr(autotune, "refine_step", s.step)
    rig = ScriptedRig(HEAVY)
    res = run_autotune(rig, _curve_campaign(2))  # type: ignore[arg-type]
    (pr,) = s.problems
    fm, _ = between_points(HEAVY)
    np.testing.assert_array_equal(pr.frf.f_hz, np.sort(np.concatenate([HEAVY.f_hz, fm])))  # and between them
    np.testing.assert_allclose(pr.limit_db, curve_db(pr.frf.f_hz) - MARGIN, rtol=0.0, atol=1e-9)
    assert len(res.steps) == 2
    for step, params in zip(res.steps, rig.applied[1:] + rig.applied[-1:], strict=True):
        g = float(np.max(s_db(params, HEAVY.f_hz, HEAVY.response) - curve_db(HEAVY.f_hz)))
        assert step.g_db == pytest.approx(g, abs=1e-6)
    assert res.steps[0].g_db != res.steps[1].g_db or rig.applied[1] == rig.applied[-1]


def test_each_step_reports_the_set_it_leaves_applied(monkeypatch: pytest.MonkeyPatch) -> None:
    """With a constant bound the reported ``g_db`` is that of the step applied after the triple (kp x 1.01), not of
    the set the triple measured."""
    s = Scripted(PID, None)
    monkeypatch.setattr(autotune, "place_controller", s.place)
    monkeypatch.setattr(autotune, "ift_gradient", s.gradient)
    monkeypatch.setattr(autotune, "refine_step", s.step)
    rig = ScriptedRig(HEAVY)
    res = run_autotune(rig, _campaign(2))
    sb = 9.5
    stepped = rig.applied[1]
    assert stepped.kp == pytest.approx(1.01e5, rel=1e-12)
    expected = float(np.max(s_db(stepped, HEAVY.f_hz, HEAVY.response))) - sb
    assert res.steps[0].g_db == pytest.approx(expected, abs=1e-6)
    assert res.steps[0].g_db > float(np.max(s_db(PID, HEAVY.f_hz, HEAVY.response))) - sb + 1e-4


class SnapRig(ScriptedRig):
    """The scripted rig on a fourth-order move."""

    @property
    def trajectory(self) -> JerkProfile:
        return snap_limited(JerkProfile((0.1, 0.1, 0.1), (1.0, 0.0, -1.0), phases=(SCAN,)), s_max_m_s4=1000.0)


def test_the_feedforward_parts_tune_the_snap_gain_on_a_fourth_order_move(monkeypatch: pytest.MonkeyPatch) -> None:
    """On a fourth-order move the parts tune ``ff_snap`` too, and paper 2's update is given the rig's move."""
    s = Scripted(PID, None)
    ff = ScriptedFeedforward()
    monkeypatch.setattr(autotune, "place_controller", s.place)
    monkeypatch.setattr(autotune, "ift_gradient", s.gradient)
    monkeypatch.setattr(autotune, "refine_step", s.step)
    seen: list[tuple[JerkProfile, tuple[str, ...]]] = []

    def update(params, trace, trajectory, settings, *, iteration=0):  # type: ignore[no-untyped-def]
        seen.append((trajectory, settings.parameters))
        return ff(params, trace, trajectory, settings, iteration=iteration)

    monkeypatch.setattr(autotune, "feedforward_update", update)
    rig = SnapRig(HEAVY)
    at = AutotuneSettings(feedforward_before=1, feedforward_after=1)
    run_autotune(rig, _campaign(1, autotune_settings=at, feedforward=True))
    assert [names for _, names in seen] == [("ff_acc", "ff_vel", "ff_jerk", "ff_snap")] * 2
    assert all(traj == rig.trajectory for traj, _ in seen)


def test_every_step_reaches_on_step_in_order(monkeypatch: pytest.MonkeyPatch) -> None:
    s = Scripted(PID, None)
    monkeypatch.setattr(autotune, "place_controller", s.place)
    monkeypatch.setattr(autotune, "ift_gradient", s.gradient)
    monkeypatch.setattr(autotune, "refine_step", s.step)
    monkeypatch.setattr(autotune, "feedforward_update", ScriptedFeedforward())
    seen: list[object] = []
    at = AutotuneSettings(feedforward_before=2, feedforward_after=1)
    res = run_autotune(ScriptedRig(HEAVY), _campaign(2, autotune_settings=at, feedforward=True), on_step=seen.append)
    assert seen == list(res.steps) and len(seen) == 5
    assert [str(st.note).split(":")[0] for st in res.steps] == [
        "feedforward", "feedforward", "placed set measured; step", "J_e rose inf sd", "feedforward after the refinement"
    ]  # fmt: skip


def test_a_failed_feedforward_step_is_recorded_whole(monkeypatch: pytest.MonkeyPatch) -> None:
    s = Scripted(PID, None)
    ff = ScriptedFeedforward(fail_at=1)
    monkeypatch.setattr(autotune, "place_controller", s.place)
    monkeypatch.setattr(autotune, "ift_gradient", s.gradient)
    monkeypatch.setattr(autotune, "refine_step", s.step)
    monkeypatch.setattr(autotune, "feedforward_update", ff)
    at = AutotuneSettings(feedforward_before=3, feedforward_after=0)
    res = run_autotune(ScriptedRig(HEAVY), _campaign(1, autotune_settings=at, feedforward=True))
    failed = res.steps[1]
    assert failed.iteration == 1 and failed.accepted is False
    assert failed.cost == failed.cost_e > 0.0
    np.testing.assert_array_equal(failed.gradient, np.zeros(3))
    np.testing.assert_array_equal(failed.hessian, np.zeros((3, 3)))
    assert failed.rho_next is not failed.rho


def test_feedback_settings_hold_the_curve() -> None:
    assert FeedbackSettings(bound=SensitivityBound(CURVE), epsilon_db=EPS).bound.is_curve

"""Autotune's feedforward parts against a scripted rig: where they run in the campaign, what they start from, the
gains they tune, the gate on each of their steps, and how a part ends early.

The placement, the IFT gradient, the step design and paper 2's update are scripted (as in
``test_autotune_steps.py``), so every expected call, id and value is counted by hand.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
import pytest

from ift_ros.core.emulate.trace import Trace
from ift_ros.core.model.controllers import ControllerParams
from ift_ros.core.model.trajectories import JerkProfile, point_to_point, snap_limited
from ift_ros.core.tune import autotune
from ift_ros.core.tune.autotune import AutotuneSettings, feedforward_gains, rho_named, run_autotune
from ift_ros.core.tune.ff_tuning import FeedforwardSettings
from ift_ros.core.tune.tuning import CampaignOutcome, TuningStep
from ift_ros.errors import TuningError
from tests.core.tune.test_autotune_steps import E_M, HEAVY, J_0, PID, Scripted, ScriptedRig, _campaign

FF_GAINS = ("ff_acc", "ff_vel", "ff_jerk")
"""What autotune tunes on the scripted rig's third-order trajectory."""
STEP_KG = 0.5
"""Each scripted feedforward step adds this to ``ff_acc``."""


@dataclass
class ScriptedFeedforward:
    """Paper 2's update, scripted: ``ff_acc += STEP_KG`` (or what ``make`` returns), with every call recorded;
    raises ``error`` from the call numbered ``fail_at`` on."""

    calls: list[tuple[ControllerParams, Trace, FeedforwardSettings, int]] = field(default_factory=list)
    fail_at: int | None = None
    error: Exception = field(default_factory=lambda: TuningError("R is singular on the window"))
    make: object = None

    def __call__(
        self,
        params: ControllerParams,
        trace: Trace,
        trajectory: JerkProfile,
        settings: FeedforwardSettings,
        *,
        iteration: int = 0,
    ) -> tuple[TuningStep, ControllerParams]:
        self.calls.append((params, trace, settings, iteration))
        if self.fail_at is not None and len(self.calls) > self.fail_at:
            raise self.error
        new = params.with_feedforward_vector(("ff_acc",), [params.ff_acc + STEP_KG])
        if callable(self.make):
            new = self.make(params)
        names = settings.parameters
        rho, rho_next = params.feedforward_vector(names), new.feedforward_vector(names)
        g = np.zeros(len(names))
        step = TuningStep(iteration, names, rho, rho_next, 123.0, 123.0, g, np.eye(len(names)), note="scripted step")
        return step, new


@pytest.fixture
def scripted(monkeypatch: pytest.MonkeyPatch) -> tuple[Scripted, ScriptedFeedforward]:
    s = Scripted(PID, None)
    ff = ScriptedFeedforward()
    monkeypatch.setattr(autotune, "place_controller", s.place)
    monkeypatch.setattr(autotune, "ift_gradient", s.gradient)
    monkeypatch.setattr(autotune, "refine_step", s.step)
    monkeypatch.setattr(autotune, "feedforward_update", ff)
    return s, ff


def _settings(before: int, after: int, **kw: float) -> AutotuneSettings:
    return AutotuneSettings(feedforward_before=before, feedforward_after=after, **kw)  # type: ignore[arg-type]


def test_the_parts_run_between_the_placement_and_the_refinement_and_after_it(
    scripted: tuple[Scripted, ScriptedFeedforward],
) -> None:
    """2 feedforward iterations, 2 of the refinement, 1 feedforward: one experiment each for the feedforward, one
    triple each for the refinement, ids in order; the steps numbered on across the parts."""
    _, ff = scripted
    rig = ScriptedRig(HEAVY)
    res = run_autotune(rig, _campaign(2, autotune_settings=_settings(2, 1), feedforward=True))
    assert rig.calls == [
        ("frf", 1), ("autotune_start", 2), ("feedforward", 3), ("feedforward", 4), ("triple", 5), ("triple", 8),
        ("feedforward", 11), ("final", 12),
    ]  # fmt: skip
    assert [s.iteration for s in res.steps] == [0, 1, 2, 3, 4]
    assert [s.parameter_names for s in res.steps] == [FF_GAINS, FF_GAINS, *[res.steps[2].parameter_names] * 2, FF_GAINS]
    assert res.steps[2].parameter_names[:3] == ("kp", "fd_hz", "fi_hz")
    assert [c[3] for c in ff.calls] == [0, 1, 4]
    assert [c[1].experiment_id for c in ff.calls] == [3, 4, 11]
    assert res.outcome is CampaignOutcome.COMPLETED and res.stopped == "completed"


def test_the_acceleration_gain_starts_at_the_frfs_mass_and_each_step_is_applied(
    scripted: tuple[Scripted, ScriptedFeedforward],
) -> None:
    """The start has no feedforward: the placed set carries the placement's rigid-body mass (10 kg) as ``ff_acc``;
    each feedforward step is applied; the refinement starts from the last one and the final part from the best
    set (the refinement's steps scale kp by 1.01)."""
    _, ff = scripted
    rig = ScriptedRig(HEAVY)
    res = run_autotune(rig, _campaign(2, autotune_settings=_settings(2, 1), feedforward=True))
    assert res.placed.ff_acc == 10.0 and res.placed == rig.applied[0]
    assert [c[0].ff_acc for c in ff.calls] == [10.0, 10.5, 11.0]
    assert [p.ff_acc for p in rig.applied] == [10.0, 10.5, 11.0, 11.0, 11.5]
    assert [p.kp for p in rig.applied] == pytest.approx([1e5, 1e5, 1e5, 1.01e5, 1.01e5], rel=1e-12)
    assert ff.calls[2][0] == rig.applied[3]
    assert res.final == rig.applied[-1] and res.final.ff_acc == 11.5


@pytest.mark.parametrize("field_name", ["ff_acc", "ff_vel", "ff_jerk", "ff_snap"])
def test_a_start_with_a_feedforward_keeps_it(scripted: tuple[Scripted, ScriptedFeedforward], field_name: str) -> None:
    """Any gain of the start's feedforward set: the placed set keeps the start's feedforward (the placement keeps
    it) and the parts start from there."""
    s, ff = scripted
    start = replace(PID, **{field_name: 0.25})  # type: ignore[arg-type]
    s.placed = start
    run_autotune(
        ScriptedRig(HEAVY, controller=start), _campaign(1, autotune_settings=_settings(1, 0), feedforward=True)
    )
    assert ff.calls[0][0] == start


def test_without_feedforward_parts_the_placed_set_is_the_placements(
    scripted: tuple[Scripted, ScriptedFeedforward],
) -> None:
    """Both parts 0: no feedforward experiment, the placed set as placed (no mass taken from the FRF), and the
    placed set's ``J_e`` is the mean of the first triple's I and III."""
    _, ff = scripted
    rig = ScriptedRig(HEAVY, triple_errors=[(E_M, 3.0 * E_M)])
    res = run_autotune(rig, _campaign(1, feedforward=True, autotune_settings=_settings(0, 0)))
    assert not ff.calls and res.placed == PID and rig.applied == [PID]
    assert [c[0] for c in rig.calls] == ["frf", "autotune_start", "triple", "final"]
    assert res.cost_e_placed / J_0 == pytest.approx(0.5 * (1.0 + 9.0), rel=1e-12)


@pytest.mark.parametrize(("before", "after"), [(0, 1), (1, 0)])
def test_one_part_alone_takes_the_mass_from_the_frf(
    scripted: tuple[Scripted, ScriptedFeedforward], before: int, after: int
) -> None:
    _, ff = scripted
    res = run_autotune(ScriptedRig(HEAVY), _campaign(1, autotune_settings=_settings(before, after), feedforward=True))
    assert res.placed.ff_acc == 10.0 and ff.calls[0][0].ff_acc == 10.0


def test_the_placed_sets_cost_is_its_first_feedforward_experiment_on_the_window(
    scripted: tuple[Scripted, ScriptedFeedforward],
) -> None:
    """The first feedforward experiment's error is 1 on the phase's first half and 2 on the scan: ``J_e`` on the
    scan window is 4 J_0; each feedforward step's ``cost_e`` is its experiment's ``J_e`` there too."""
    rig = ScriptedRig(HEAVY, errors={"feedforward": np.array([1.0, 1.0, 1.0, 1.0, 2.0, 2.0, 2.0, 2.0]) * E_M})
    res = run_autotune(rig, _campaign(1, autotune_settings=_settings(2, 0), window=("scan",), feedforward=True))
    assert res.cost_e_placed / J_0 == pytest.approx(4.0, rel=1e-12)
    assert [s.cost_e / J_0 for s in res.steps[:2]] == pytest.approx([4.0, 4.0], rel=1e-12)
    assert [s.cost for s in res.steps[:2]] == [123.0, 123.0]  # the update's own cost, as it gave it
    assert [s.note for s in res.steps[:2]] == ["feedforward: scripted step"] * 2


def test_the_parts_use_the_campaigns_feedforward_settings_with_autotunes_gains(
    scripted: tuple[Scripted, ScriptedFeedforward],
) -> None:
    _, ff = scripted
    campaign = _campaign(1, autotune_settings=_settings(1, 1), feedforward=True)
    campaign = replace(campaign, feedforward=FeedforwardSettings(gamma=0.5, smoothing_hz=150.0, levenberg=0.1))
    run_autotune(ScriptedRig(HEAVY), campaign)
    for _, _, st, _ in ff.calls:
        assert st == FeedforwardSettings(
            gamma=0.5, smoothing_hz=150.0, levenberg=0.1, parameters=FF_GAINS, regressor="exact"
        )


def test_a_failed_update_ends_its_part_and_the_campaign_goes_on(
    scripted: tuple[Scripted, ScriptedFeedforward],
) -> None:
    """The second update raises: its step is recorded, not accepted, with the reason; no third feedforward
    experiment; the refinement and the final part run."""
    _, ff = scripted
    ff.fail_at = 1
    rig = ScriptedRig(HEAVY)
    res = run_autotune(rig, _campaign(1, autotune_settings=_settings(3, 1), feedforward=True))
    assert [c[0] for c in rig.calls] == ["frf", "autotune_start", "feedforward", "feedforward", "triple",
                                         "feedforward", "final"]  # fmt: skip
    failed = res.steps[1]
    assert not failed.accepted and failed.parameter_names == FF_GAINS and failed.experiment_ids == (4,)
    assert failed.note == "feedforward: no feedforward step (R is singular on the window); the feedforward part ends"
    np.testing.assert_array_equal(failed.rho, failed.rho_next)
    np.testing.assert_array_equal(failed.rho, [10.5, 0.0, 0.0])
    assert failed.cost_e / J_0 == pytest.approx(1.0, rel=1e-12)
    assert [p.ff_acc for p in rig.applied] == [10.0, 10.5]  # nothing applied for the failed step or after
    assert res.outcome is CampaignOutcome.COMPLETED


def test_a_feedforward_step_the_gate_refuses_is_never_applied(
    scripted: tuple[Scripted, ScriptedFeedforward],
) -> None:
    """A (scripted) update that also moves kp 100x: the gate refuses it on the measured FRF; it is recorded as
    refused with the gate's reason and the part ends."""
    _, ff = scripted
    ff.make = lambda p: replace(p, kp=p.kp * 100.0, ff_acc=p.ff_acc + STEP_KG)
    rig = ScriptedRig(HEAVY)
    res = run_autotune(rig, _campaign(1, autotune_settings=_settings(2, 0), feedforward=True))
    first = res.steps[0]
    assert not first.accepted and first.note.startswith("feedforward: refused: ")
    assert first.note.endswith("; the feedforward part ends")
    assert len(ff.calls) == 1 and all(p.kp == 1e5 for p in rig.applied)
    assert [c[0] for c in rig.calls] == ["frf", "autotune_start", "feedforward", "triple", "final"]


def test_an_update_that_changes_nothing_is_not_gated_or_applied_again(
    scripted: tuple[Scripted, ScriptedFeedforward],
) -> None:
    _, ff = scripted
    ff.make = lambda p: p
    rig = ScriptedRig(HEAVY)
    res = run_autotune(rig, _campaign(1, autotune_settings=_settings(2, 0), feedforward=True))
    assert len(ff.calls) == 2 and rig.applied == [res.placed]
    assert all(s.accepted for s in res.steps[:2])


def test_a_cancel_during_a_part_names_the_iteration(scripted: tuple[Scripted, ScriptedFeedforward]) -> None:
    asked: list[int] = []

    def should_stop() -> bool:  # before the FRF, the start's experiment, the first feedforward: yes at the second
        asked.append(1)
        return len(asked) > 3

    rig = ScriptedRig(HEAVY)
    res = run_autotune(rig, _campaign(2, autotune_settings=_settings(3, 0), feedforward=True), should_stop=should_stop)
    assert res.outcome is CampaignOutcome.CANCELLED and res.stopped == "cancelled after 1 iterations"
    assert math.isnan(res.cost_e_final) and len(res.steps) == 1
    assert [c[0] for c in rig.calls] == ["frf", "autotune_start", "feedforward"]


def test_autotune_tunes_the_snap_gain_only_on_a_fourth_order_reference() -> None:
    third = point_to_point(scan_velocity_m_s=0.1, a_max_m_s2=1.0, j_max_m_s3=10.0, scan_time_s=0.1)
    assert feedforward_gains(third) == ("ff_acc", "ff_vel", "ff_jerk")
    assert feedforward_gains(snap_limited(third, s_max_m_s4=1000.0)) == ("ff_acc", "ff_vel", "ff_jerk", "ff_snap")


def test_rho_named_reads_feedforward_gains_and_feedback_parameters_alike() -> None:
    p = replace(PID, ff_acc=3.0, ff_jerk=2e-3, ff_snap=-1e-7)
    np.testing.assert_array_equal(
        rho_named(p, ("ff_jerk", "kp", "ff_acc", "lp_f_hz", "ff_snap", "ff_vel")), [2e-3, 1e5, 3.0, 200.0, -1e-7, 0.0]
    )
    np.testing.assert_array_equal(rho_named(p, ("ff_snap",)), [-1e-7])
    np.testing.assert_array_equal(rho_named(p, ("fd_hz",)), [10.0])
    assert rho_named(p, ()).shape == (0,)


def test_the_settings_declare_the_parts_with_their_ranges() -> None:
    at = AutotuneSettings()
    assert (at.feedforward_before, at.feedforward_after) == (4, 2)
    for name, bad in (("feedforward_before", -1), ("feedforward_after", 51)):
        with pytest.raises(ValueError, match=name):
            AutotuneSettings(**{name: bad})  # type: ignore[arg-type]
    assert AutotuneSettings(feedforward_before=50, feedforward_after=0).feedforward_before == 50

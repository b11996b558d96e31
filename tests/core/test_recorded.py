"""Re-running a campaign from its record reproduces every decision exactly (the basis of `ift-ros retune`)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ift_ros.core.recorded import RecordedRig, RecordMismatchError
from ift_ros.core.scenario import load_scenario
from ift_ros.core.tune.campaign import CampaignLog, run_campaign


@pytest.mark.parametrize(("name", "mode"), [("wafer_stage", "feedback"), ("mass_damper", "feedforward")])
def test_rerun_from_record_is_bit_identical(name: str, mode: str) -> None:
    sc = load_scenario(name)
    settings = dataclasses.replace(sc.campaign, mode=mode, iterations=4)
    log = CampaignLog()
    live = run_campaign(sc.rig(), settings, log=log)
    traces = {t.experiment_id: t for t in [*log.traces, log.final_trace] if t is not None}
    rec = RecordedRig(sc.trajectory, sc.controller, traces, log.frf)
    again = run_campaign(rec, settings)
    np.testing.assert_array_equal(again.rho_history, live.rho_history)
    assert [s.cost_e for s in again.steps] == [s.cost_e for s in live.steps]
    assert [s.g_next_db for s in again.steps] == pytest.approx([s.g_next_db for s in live.steps], nan_ok=True)
    assert again.final == live.final


def test_a_doctored_record_is_detected() -> None:
    sc = load_scenario("wafer_stage")
    settings = dataclasses.replace(sc.campaign, iterations=2)
    log = CampaignLog()
    run_campaign(sc.rig(), settings, log=log)
    traces = {t.experiment_id: t for t in log.traces}
    ii = next(t for t in log.traces if t.kind == "ift_II")
    traces[ii.experiment_id] = dataclasses.replace(ii, u_aux_m=ii.u_aux_m * 1.001)
    with pytest.raises(RecordMismatchError, match="auxiliary input"):
        run_campaign(RecordedRig(sc.trajectory, sc.controller, traces, log.frf), settings)
    with pytest.raises(RecordMismatchError, match="not in the record"):
        run_campaign(RecordedRig(sc.trajectory, sc.controller, {}, log.frf), settings)

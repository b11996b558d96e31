"""The figures of docs/results.md pinned: what ``scripts/reproduce`` prints for the shipped scenarios and their seeds.

The campaigns are deterministic (seeded disturbances and FRF excitation), so the figures are pinned tightly: a
change to the simulator, the FRF estimate or the tuning mathematics that moves a published figure fails here and
docs/results.md has to be updated with it. Computed the way scripts/reproduce.py computes them.

Beside the rounded figures of docs/results.md, every pinned campaign (ift_ros/testing/pinned.py) is judged against its
full record (``pinned_results.json``, written by ``scripts/pin_results.py``) by the one rule of
:func:`ift_ros.core.study.crosscheck.compare`: the same decisions, the parameters and costs bit for bit or within its
relative tolerance for re-simulated campaigns (another machine's BLAS kernel rounds differently).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ift_ros.core.model.controllers import ControllerParams, realise
from ift_ros.core.scenario import Scenario, load_scenario
from ift_ros.core.study.crosscheck import RESIMULATED_REL_TOLERANCE, compare
from ift_ros.core.tune.campaign import CampaignLog, run_campaign
from ift_ros.core.tune.tuning import CampaignResult, window_mask
from ift_ros.testing.pinned import PINNED, load_pinned

F_TRUE = np.logspace(0, np.log10(4999), 6000)


def true_max_s_db(sc: Scenario, params: ControllerParams) -> float:
    s = 1 / (1 + realise(params).response(F_TRUE) * sc.stage.plant.response(F_TRUE))
    return float(20 * np.log10(np.abs(s).max()))


@pytest.fixture(scope="module")
def paper1() -> tuple[Scenario, CampaignResult, CampaignLog]:
    sc = load_scenario("wafer_stage")
    log = CampaignLog()
    return sc, run_campaign(sc.rig(), sc.campaign, log=log), log


def test_paper1_constrained_feedback(paper1: tuple[Scenario, CampaignResult, CampaignLog]) -> None:
    """Results: after 10 iterations kp 1.353e7 N/m, fd 99.13 Hz, fi 51.52 Hz; J_e 1.03e-17 -> 3.52e-18 m^2 (2.9x);
    max|S| on the true plant 6.00 -> 9.53 dB; largest FRF-predicted g of an applied controller 0.077 dB."""
    sc, res, _ = paper1
    h = res.rho_history
    assert h.shape == (11, 3)
    np.testing.assert_allclose(h[0], [8.0e6, 80.0, 20.0], rtol=0)
    # docs/results.md's four significant figures (gamma0 0.99 instead of 1 gives 1.352e7, 99.09, 51.54) and five
    np.testing.assert_array_equal(
        [f"{h[-1][0]:.4g}", f"{h[-1][1]:.4g}", f"{h[-1][2]:.4g}"], ["1.353e+07", "99.13", "51.52"]
    )
    np.testing.assert_allclose(h[-1], [1.3526e7, 99.128, 51.521], rtol=5e-5)  # measured 1.35257e7, 99.1282, 51.5209
    np.testing.assert_allclose(res.final.rho_feedback, h[-1], rtol=0)
    cost0, cost_final = res.steps[0].cost_e, res.final_cost_e
    assert cost0 == pytest.approx(1.0280e-17, rel=5e-3)
    assert cost_final == pytest.approx(3.5196e-18, rel=5e-3)
    assert cost0 / cost_final == pytest.approx(2.921, rel=5e-3)
    rel = np.abs(np.diff(h, axis=0)) / np.abs(h[:-1])
    np.testing.assert_allclose(rel[-2:].max(axis=1), [0.00912, 0.00088], rtol=0.05)  # 0.91 %, 0.09 %
    assert max(s.g_next_db for s in res.steps) == pytest.approx(0.0769, abs=2e-3)
    assert true_max_s_db(sc, sc.controller) == pytest.approx(6.00, abs=0.01)
    assert true_max_s_db(sc, res.final) == pytest.approx(9.53, abs=0.01)


def test_paper1_unconstrained_feedback_exceeds_the_bound() -> None:
    """Results: the unconstrained IFT from the same rho0 drives max|S| on the true plant to 19.3 dB."""
    sc = load_scenario("wafer_stage")
    fb = dataclasses.replace(sc.campaign.feedback, constrained=False)
    res = run_campaign(sc.rig(), dataclasses.replace(sc.campaign, feedback=fb))
    worst = max(true_max_s_db(sc, sc.controller.with_feedback(r)) for r in res.rho_history)
    assert worst == pytest.approx(19.32, abs=0.05)


def test_frf_error_against_the_true_plant(paper1: tuple[Scenario, CampaignResult, CampaignLog]) -> None:
    """Results: measured FRF vs the true plant, 10 Hz - 2 kHz: 0.24 dB, 1.5 deg."""
    sc, _, log = paper1
    assert log.frf is not None
    frf = log.frf.band(10.0, 2000.0)
    ratio = frf.response / sc.stage.plant.response(frf.f_hz)
    err_db = float(np.max(np.abs(20 * np.log10(np.abs(ratio)))))
    err_deg = float(np.max(np.abs(np.degrees(np.angle(ratio)))))
    print(f"FRF vs true plant: {err_db:.4f} dB, {err_deg:.4f} deg")
    assert err_db == pytest.approx(0.2385, abs=0.005)
    assert err_deg == pytest.approx(1.538, abs=0.02)


@pytest.mark.parametrize(
    ("name", "rho"),
    [("mass_damper", (0.44167, 0.60000)), ("mass_damper_heavy", (6.66668, 13.33334))],
    ids=["12/(5.3s^2+7.2s)", "3/(20s^2+40s)"],
)
def test_paper2_feedforward(name: str, rho: tuple[float, float]) -> None:
    """Results: rho after 10 iterations from (0, 0); SSE ~1.8e-7 -> 3.40e-14 m^2; peak acceleration-phase error
    ~9e-6 -> 3.85e-9 m."""
    sc = load_scenario(name)
    log = CampaignLog()
    res = run_campaign(sc.rig(), dataclasses.replace(sc.campaign, mode="feedforward"), log=log)
    h = res.rho_history
    assert h.shape == (11, 2)
    np.testing.assert_array_equal(h[0], [0.0, 0.0])
    np.testing.assert_allclose(h[-1], rho, rtol=1e-4)
    plant = sc.stage.plant.description
    np.testing.assert_allclose(h[-1], [plant["m"] / plant["k"], plant["b"] / plant["k"]], rtol=1e-4)  # type: ignore[arg-type, operator]
    first, final = log.traces[0], log.final_trace
    assert final is not None
    assert float(final.e_m @ final.e_m) == pytest.approx(3.404e-14, rel=5e-3)
    acc = sc.trajectory.phase("acceleration")
    peak1 = float(np.abs(final.e_m[final.window(acc.t0_s, acc.t1_s)]).max())
    assert peak1 == pytest.approx(3.848e-9, rel=5e-3)
    sse0 = float(first.e_m @ first.e_m)
    assert sse0 == pytest.approx({"mass_damper": 1.7997e-7, "mass_damper_heavy": 1.8759e-7}[name], rel=5e-3)


def test_paper2_ripple_compensation() -> None:
    """Results: scan-phase max|e| 2.35e-6 -> 8.19e-7 m (2.9x), scan-phase SSE 5.66e-9 -> 1.03e-10 m^2 (55x)."""
    sc = load_scenario("mass_damper_ripple")
    log = CampaignLog()
    run_campaign(sc.rig(), dataclasses.replace(sc.campaign, mode="ripple"), log=log)
    first, final = log.traces[0], log.final_trace
    assert final is not None
    m0 = window_mask(first, sc.trajectory, sc.campaign.ripple.window)
    m1 = window_mask(final, sc.trajectory, sc.campaign.ripple.window)
    inf0, inf1 = float(np.abs(first.e_m[m0]).max()), float(np.abs(final.e_m[m1]).max())
    sse0, sse1 = float(first.e_m[m0] @ first.e_m[m0]), float(final.e_m[m1] @ final.e_m[m1])
    print(
        f"ripple: max|e| {inf0:.4e} -> {inf1:.4e} m ({inf0 / inf1:.3f}x), "
        f"SSE {sse0:.4e} -> {sse1:.4e} m^2 ({sse0 / sse1:.2f}x)"
    )
    assert (inf0, inf1) == pytest.approx((2.3515e-6, 8.1917e-7), rel=5e-3)
    assert (sse0, sse1) == pytest.approx((5.6553e-9, 1.0277e-10), rel=5e-3)
    assert inf0 / inf1 == pytest.approx(2.871, rel=5e-3)
    assert sse0 / sse1 == pytest.approx(55.03, rel=5e-3)


RESIMULATED = RESIMULATED_REL_TOLERANCE  # the experiments are simulated again


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(PINNED))
def test_campaign_matches_its_pinned_record(name: str) -> None:
    got, pinned = PINNED[name](), load_pinned()[name]
    decisions = (got["decisions"], pinned["decisions"])
    params = compare(got["rho_history"], pinned["rho_history"], decisions=decisions, rel_tolerance=RESIMULATED)
    costs = compare(got["costs"], pinned["costs"], rel_tolerance=RESIMULATED)
    print(f"{name}: parameters {params.describe()}, costs {costs.describe()}")
    assert params.ok, f"{name}: parameters {params.describe()}"
    assert costs.ok, f"{name}: costs {costs.describe()}"


def test_combined_campaign_final_parameters() -> None:
    """docs/results.md (feedforward+feedback on wafer_stage_ff_fb, seed 7, FRF, 3 + 10 + 2): kp 1.283e7, fd 94.87,
    fi 12.72, ff_acc 18.555, ff_vel -0.099 (measured 18.5545: the page's last digit is one off)."""
    rec = PINNED["wafer_stage_ff_fb feedforward+feedback"]()
    ff_acc, ff_vel, kp, fd, fi = rec["rho_history"][-1]
    assert len(rec["decisions"]) == 15
    assert [f"{kp:.4g}", f"{fd:.4g}", f"{fi:.4g}", f"{ff_vel:.2g}"] == ["1.283e+07", "94.87", "12.72", "-0.099"]
    assert ff_acc == pytest.approx(18.555, abs=1e-3)

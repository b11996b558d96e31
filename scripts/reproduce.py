"""Reproduce the papers' figures of merit with the offline core (see scripts/reproduce).

Everything printed here is measured in this run; the same criteria are asserted by tests/core.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from ift_ros.core.emulate.testbed import SimulatedTestbed, StageModel
from ift_ros.core.model.controllers import ControllerParams, realise
from ift_ros.core.model.disturbances import DisturbanceModel
from ift_ros.core.scenario import Scenario, load_scenario, shipped_scenarios
from ift_ros.core.tune.campaign import CampaignLog, run_campaign
from ift_ros.core.tune.ift import ift_gradient
from ift_ros.core.tune.tuning import CampaignResult, window_mask

OUT = Path(__file__).resolve().parent.parent / "out"
F_TRUE = np.logspace(0, np.log10(4999), 6000)


def true_max_s_db(sc: Scenario, params: ControllerParams) -> float:
    s = 1 / (1 + realise(params).response(F_TRUE) * sc.stage.plant.response(F_TRUE))
    return float(20 * np.log10(np.abs(s).max()))


def paper1() -> dict[str, Any]:
    sc = load_scenario("wafer_stage")
    log = CampaignLog()
    t0 = time.perf_counter()
    res = run_campaign(sc.rig(), sc.campaign, log=log)
    wall = time.perf_counter() - t0
    assert log.frf is not None
    h = res.rho_history
    rel = np.abs(np.diff(h, axis=0)) / np.abs(h[:-1])
    unc = run_campaign(
        sc.rig(),
        dataclasses.replace(sc.campaign, feedback=dataclasses.replace(sc.campaign.feedback, constrained=False)),
    )
    unc_s = [true_max_s_db(sc, sc.controller.with_feedback(r)) for r in unc.rho_history]
    frf = log.frf.band(10.0, 2000.0)
    ratio = frf.response / sc.stage.plant.response(frf.f_hz)
    print("\nPaper 1 - constrained IFT, eq. (27) wafer stage, Sb = 9.5 dB, eps = 0.5 dB, alpha = 10 nm^2, gamma0 = 1")
    print(
        f"{'it':>3} {'kp [N/m]':>12} {'fd [Hz]':>9} {'fi [Hz]':>9} {'J_e [m^2]':>11} {'g FRF [dB]':>11} "
        f"{'g next':>8} {'max|S| true [dB]':>17} {'gamma':>8}  note"
    )
    for s in res.steps:
        print(
            f"{s.iteration:>3} {s.rho[0]:12.4g} {s.rho[1]:9.3f} {s.rho[2]:9.3f} {s.cost_e:11.3e} {s.g_db:11.3f} "
            f"{s.g_next_db:8.3f} {true_max_s_db(sc, sc.controller.with_feedback(s.rho)):17.2f} {s.gamma:8.4f}  {s.note}"
        )
    f = res.final.rho_feedback
    print(
        f"fin {f[0]:12.4g} {f[1]:9.3f} {f[2]:9.3f} {res.final_cost_e:11.3e} {'':>11} {'':>8} "
        f"{true_max_s_db(sc, res.final):17.2f}"
    )
    print(f"rho change over the last two iterations: {100 * rel[-2].max():.2f} %, {100 * rel[-1].max():.2f} %")
    print(f"unconstrained IFT from the same rho0: worst true max|S| {max(unc_s):.2f} dB (bound Sb+eps = 10 dB)")
    print(
        f"measured FRF vs true plant, 10 Hz - 2 kHz: {np.max(np.abs(20 * np.log10(np.abs(ratio)))):.3f} dB, "
        f"{np.max(np.abs(np.degrees(np.angle(ratio)))):.2f} deg"
    )
    return {
        "rho0": h[0].tolist(),
        "rho_final": h[-1].tolist(),
        "rho_history": h.tolist(),
        "cost_e_per_iteration_m2": [s.cost_e for s in res.steps],
        "cost_e_final_m2": res.final_cost_e,
        "g_frf_db_per_iteration": [s.g_db for s in res.steps],
        "max_g_predicted_of_applied_db": max(s.g_next_db for s in res.steps),
        "true_max_s_db_initial": true_max_s_db(sc, sc.controller),
        "true_max_s_db_final": true_max_s_db(sc, res.final),
        "rho_rel_change_last_two": [float(rel[-2].max()), float(rel[-1].max())],
        "unconstrained_worst_true_max_s_db": max(unc_s),
        "unconstrained_rho_history": unc.rho_history.tolist(),
        "frf_max_err_db": float(np.max(np.abs(20 * np.log10(np.abs(ratio))))),
        "frf_max_err_deg": float(np.max(np.abs(np.degrees(np.angle(ratio))))),
        "campaign_wall_s": wall,
    }


def gradient_check() -> dict[str, Any]:
    sc = load_scenario("wafer_stage")
    quiet = StageModel(sc.stage.plant, DisturbanceModel())
    win = sc.campaign.feedback.window
    out = []

    def cost(p: ControllerParams) -> float:
        tr = SimulatedTestbed(quiet, sc.trajectory, p).run(experiment_id=0)
        e = tr.e_m[window_mask(tr, sc.trajectory, win)]
        return float(e @ e) / (2 * len(e))

    print("\nIFT gradient (experiments I-III, eqs. 19-22) vs central difference of J_e by re-simulation, noise-free")
    for rho in ((3e6, 50.0, 10.0), (8e6, 90.0, 20.0), (1.5e7, 130.0, 35.0)):
        p = sc.controller.with_feedback(rho)
        tb = SimulatedTestbed(quiet, sc.trajectory, p)
        t1 = tb.run(experiment_id=1)
        gd = ift_gradient(
            p, t1, tb.run(experiment_id=2, u_aux_m=t1.e_m), tb.run(experiment_id=3), window_mask(t1, sc.trajectory, win)
        )
        fd = []
        for j in range(3):
            up, dn = np.array(rho), np.array(rho)
            up[j] *= 1 + 1e-4
            dn[j] *= 1 - 1e-4
            fd.append((cost(p.with_feedback(up)) - cost(p.with_feedback(dn))) / (2e-4 * rho[j]))
        err = np.abs(gd.gradient - np.array(fd)) / np.abs(fd)
        print(f"  rho = {rho}: relative error per component {np.array2string(err, precision=2)}")
        out.append({"rho": list(rho), "ift": gd.gradient.tolist(), "fd": fd, "rel_err": err.tolist()})
    return {"points": out}


def _feedforward(name: str) -> dict[str, Any]:
    sc = load_scenario(name)
    log = CampaignLog()
    res: CampaignResult = run_campaign(sc.rig(), dataclasses.replace(sc.campaign, mode="feedforward"), log=log)
    plant = sc.stage.plant.description
    target = np.array([plant["m"] / plant["k"], plant["b"] / plant["k"]])  # type: ignore[operator]
    first, final = log.traces[0], log.final_trace
    assert final is not None
    acc = sc.trajectory.phase("acceleration")
    peak0 = float(np.abs(first.e_m[first.window(acc.t0_s, acc.t1_s)]).max())
    peak1 = float(np.abs(final.e_m[final.window(acc.t0_s, acc.t1_s)]).max())
    sse0, sse1 = float(first.e_m @ first.e_m), float(final.e_m @ final.e_m)
    rel = np.abs(res.rho_history[-1] - target) / target
    print(
        f"\nPaper 2 - feedforward, {sc.stage.plant.name}, from rho = (0, 0): expected (m/k, b/k) = "
        f"({target[0]:.4f}, {target[1]:.4f})"
    )
    for i, r in enumerate(res.rho_history):
        print(
            f"  it {i:>2}: rho = ({r[0]:.5f}, {r[1]:.5f})"
            + (f"  SSE {res.steps[i].cost_e:.3e} m^2" if i < len(res.steps) else "")
        )
    print(f"  final error vs (m/k, b/k): {100 * rel[0]:.3f} %, {100 * rel[1]:.3f} %")
    print(
        f"  sum of squared error {sse0:.3e} -> {sse1:.3e} m^2 ({sse0 / sse1:.0f}x); "
        f"peak acceleration-phase error {peak0:.3e} -> {peak1:.3e} m ({peak0 / peak1:.1f}x)"
    )
    return {
        "scenario": name,
        "target": target.tolist(),
        "rho_history": res.rho_history.tolist(),
        "rel_err": rel.tolist(),
        "sse_m2": [sse0, sse1],
        "peak_acc_err_m": [peak0, peak1],
    }


def _ripple(name: str) -> dict[str, Any]:
    sc = load_scenario(name)
    log = CampaignLog()
    res = run_campaign(sc.rig(), dataclasses.replace(sc.campaign, mode="ripple"), log=log)
    first, final = log.traces[0], log.final_trace
    assert final is not None
    m0 = window_mask(first, sc.trajectory, sc.campaign.ripple.window)
    m1 = window_mask(final, sc.trajectory, sc.campaign.ripple.window)
    inf0, inf1 = float(np.abs(first.e_m[m0]).max()), float(np.abs(final.e_m[m1]).max())
    sse0, sse1 = float(first.e_m[m0] @ first.e_m[m0]), float(final.e_m[m1] @ final.e_m[m1])
    print(f"\nPaper 2 - force-ripple compensation, {sc.stage.plant.name}, {res.rho_history.shape[1]} parameters")
    print(
        f"  scan-phase max|e| {inf0:.3e} -> {inf1:.3e} m ({inf0 / inf1:.2f}x); "
        f"scan-phase SSE {sse0:.3e} -> {sse1:.3e} m^2 ({sse0 / sse1:.1f}x)"
    )
    return {
        "scenario": name,
        "theta_history": res.rho_history.tolist(),
        "scan_max_abs_e_m": [inf0, inf1],
        "scan_sse_m2": [sse0, sse1],
    }


def main() -> int:
    t0 = time.perf_counter()
    results: dict[str, Any] = {"paper1_constrained_ift": paper1(), "ift_gradient_check": gradient_check()}
    shipped = set(shipped_scenarios())
    for name in ("mass_damper", "mass_damper_heavy"):
        if name in shipped:
            results[f"paper2_feedforward_{name}"] = _feedforward(name)
    if "mass_damper_ripple" in shipped:
        results["paper2_ripple"] = _ripple("mass_damper_ripple")
    results["wall_s"] = time.perf_counter() - t0
    OUT.mkdir(exist_ok=True)
    (OUT / "reproduce.json").write_text(json.dumps(results, indent=2))
    print(f"\nwrote {OUT / 'reproduce.json'} ({results['wall_s']:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

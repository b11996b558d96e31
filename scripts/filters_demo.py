#!/usr/bin/env python3
"""The filter-tuning demonstration (offline core, no ROS): tuning N1's frequencies beside kp, fd, fi on the shipped
``wafer_stage_detuned_notch`` scenario, under both readings of eq. (30).

Prints a Markdown table, writes ``out/filters_demo/filters.png`` (|S| and |C| before and after), a JSON of the
figures and each filter campaign's HTML report (``out/filters_demo/<reading>_report/report.html``).

    .venv/bin/python scripts/filters_demo.py [--out out/filters_demo]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np
from filters_demo_runs import (
    F_TRUE_HZ,
    NOTCH_SET,
    FilterRun,
    audited_campaign,
    compare,
    table,
    with_resonance,
)

from ift_ros.core.model.controllers import FEEDBACK_RHO_NAMES, realise
from ift_ros.core.scenario import load_scenario
from ift_ros.errors import IftRosError
from ift_ros.report import write_report
from ift_ros.report.record import CampaignRecord


def plot(runs: list[FilterRun], path: str | Path, *, resonance_hz: float, dpi: int = 110) -> Path:
    """|S| on the true plant and |C| before and after, one row per eq. (30) reading; saves a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    readings = sorted({r.notch_gain for r in runs}, key=["literal", "squared"].index)
    fig = Figure(figsize=(12.0, 4.2 * len(readings)), layout="constrained")
    axes = fig.subplots(len(readings), 2, squeeze=False)
    f = F_TRUE_HZ[(F_TRUE_HZ >= 50.0) & (F_TRUE_HZ <= 3000.0)]
    for row, gain in zip(axes, readings, strict=True):
        mine = [r for r in runs if r.notch_gain == gain]
        sc = mine[0].scenario
        plant = sc.stage.plant.response(f)
        curves = [("start", mine[0].result.initial, "k", "-")]
        curves += [
            ("kp, fd, fi" if r.names == FEEDBACK_RHO_NAMES else "kp, fd, fi + N1 fz, fp", r.result.final, c, "-")
            for r, c in zip(mine, ("C0", "C1"), strict=False)
        ]
        for label, p, color, ls in curves:
            c = realise(p).response(f)
            s_db = 20.0 * np.log10(np.abs(1.0 / (1.0 + c * plant)))
            row[0].semilogx(f, s_db, color=color, ls=ls, lw=1.1, label=f"{label} (max {np.max(s_db):.2f} dB)")
            row[1].semilogx(f, 20.0 * np.log10(np.abs(c)), color=color, ls=ls, lw=1.1, label=label)
            row[1].axvline(p.notches[0].fz_hz, color=color, ls=":", lw=1.0)
        bound = sc.campaign.feedback
        row[0].axhline(float(bound.bound.sb_db), color="k", ls="--", lw=0.8, label="$S_b$")  # type: ignore[arg-type]
        row[0].axhline(float(bound.bound.sb_db) + bound.epsilon_db, color="r", ls=":", lw=1.2, label="$S_b + ε$")  # type: ignore[arg-type]
        for ax in row:
            ax.axvline(resonance_hz, color="0.5", lw=3.0, alpha=0.3, label=f"plant resonance {resonance_hz:.0f} Hz")
            ax.grid(True, which="both", alpha=0.2)
            ax.set_xlabel("frequency (Hz)")
        row[0].set_ylabel("|S| on the true plant (dB)")
        row[0].set_ylim(-30.0, 14.0)
        row[1].set_ylabel("|C| (dB re 1 N/m); dotted: N1 fz")
        row[0].set_title(f"sensitivity, eq. (30) read {gain}", fontsize="medium")
        row[1].set_title(f"controller, eq. (30) read {gain}", fontsize="medium")
        row[0].legend(fontsize="x-small", loc="lower right")
        row[1].legend(fontsize="x-small", loc="lower left")
    fig.suptitle(f"{runs[0].scenario.name}: tuning N1's frequencies moves the notch onto the resonance")
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/filters_demo", help="output directory (default out/filters_demo)")
    ap.add_argument(
        "--offsets",
        nargs="*",
        type=float,
        default=[],
        metavar="X",
        help="also run the comparison with the resonance X (a fraction, e.g. 0.15) below N1's fz (same mass)",
    )
    ap.add_argument(
        "--frf-margin-db",
        type=float,
        default=0.0,
        help="room left for the FRF's error: candidates must reach g <= epsilon - this on the FRF (default 0)",
    )
    a = ap.parse_args()
    out = Path(a.out)
    sc = load_scenario("wafer_stage_detuned_notch")
    if a.frf_margin_db:
        fb = dataclasses.replace(sc.campaign.feedback, frf_margin_db=a.frf_margin_db)
        sc = dataclasses.replace(sc, campaign=dataclasses.replace(sc.campaign, feedback=fb))
    f = np.linspace(100.0, 4000.0, 39001)  # the demo may look at the plant: its resonance, for the figure
    resonance_hz = float(f[np.argmax(np.abs(sc.stage.plant.response(f)) * f**2)])
    t0 = time.perf_counter()
    runs = compare(sc)
    wall = time.perf_counter() - t0
    print(table(runs))
    print(f"\n4 campaigns x {sc.campaign.iterations} iterations in {wall:.1f} s")
    fig = plot(runs, out / "filters.png", resonance_hz=resonance_hz)
    print(f"figure: {fig}")
    data = []
    for r in runs:
        res = r.result
        data.append(
            {
                "notch_gain": r.notch_gain,
                "parameters": list(r.names),
                "rho_initial": res.initial.feedback_vector(r.names).tolist(),
                "rho_final": res.final.feedback_vector(r.names).tolist(),
                "cost_e_start": res.steps[0].cost_e if res.steps else None,
                "final_cost_e": res.final_cost_e,
                "final_true_max_s_db": r.final_true_db,
                "worst_true_max_s_db": r.worst_true_db,
                "experiments": r.experiments,
                "frf_unsafe_experiments": list(r.unsafe),
                "stopped": res.stopped,
            }
        )
        if r.names == NOTCH_SET:
            rec = CampaignRecord.from_campaign(
                res, r.log, r.scenario, title=f"{sc.name}: kp, fd, fi + N1 fz, fp (eq. 30 {r.notch_gain})"
            )
            print(f"report: {write_report(rec, out / f'{r.notch_gain}_report')}")
    (out / "filters_demo.json").write_text(json.dumps(data, indent=2) + "\n")
    for offset in a.offsets:
        variant_sc = with_resonance(sc, offset)
        runs, refused = [], []
        for gain in ("literal", "squared"):
            for names in (FEEDBACK_RHO_NAMES, NOTCH_SET):
                try:
                    runs.append(audited_campaign(variant_sc, names, gain))
                except IftRosError as exc:  # e.g. rho0 itself violates the bound on that stage: nothing runs
                    refused.append(f"{gain}, {len(names)} parameters: refused: {exc}")
        print(f"\n{variant_sc.name} (resonance {offset:.0%} below N1):")
        print("\n".join([table(runs)] if runs else []) + "".join(f"\n{r}" for r in refused))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

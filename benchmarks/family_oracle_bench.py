#!/usr/bin/env python3
"""Autotune against an independent yardstick: the best controller of the whole family found with the true plant.

For each shipped modal stage: one autotune campaign with the scenario's settings (the whole controller: feedback
and the feedforward gains it tunes, ``feedforward_gains(trajectory)``), then
:func:`~ift_ros.core.study.family_oracle.family_oracle` on the same stage, bound, margin, window and realisations,
never seeded with the campaign's result: the best ``PID x LP x`` up to two filters, and the best plain ``PID x LP``
(0 filters), each candidate with its least-squares feedforward of the same gains autotune tunes (by default; the
fair yardstick for a campaign that tunes its feedforward). Every ``J_e`` is
:func:`~ift_ros.core.study.oracle.evaluation_cost` (full simulation, the mean over the four fixed realisations), and
again on 16 held-out ones. The reference-induced share of a ``J_e`` is the ``J_e`` on the same stage with its
disturbance and sensor noise removed, over the ``J_e``. Each pick is judged on the true plant by python-control
alone (``ift_ros/testing/judge.py``), and the fast error path and the least-squares superposition are compared
with the full simulation on the controllers reported.

Usage: ``.venv/bin/python benchmarks/family_oracle_bench.py [--maxiter G] [--popsize P] [--seed S] [--out FILE]``;
``... --oracle-from FILE`` takes the oracle's picks from a result file instead of searching again (the oracle never
sees the campaign; its picks are simulated again and checked); ``... --table FILE`` prints the table of a result
file. Writes ``out/family_oracle_bench.json`` (``--out`` to change it).
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

from ift_ros.core.model.controllers import FEEDFORWARD_NAMES, ControllerParams, LowPass, Notch
from ift_ros.core.model.disturbances import DisturbanceModel
from ift_ros.core.model.modal import parse_modal_stage
from ift_ros.core.scenario import load_scenario, safe_load
from ift_ros.core.study.family_oracle import FamilyProblem, FastEvaluator, family_oracle, family_spaces
from ift_ros.core.study.oracle import evaluation_cost
from ift_ros.core.tune.autotune import AUTOTUNE_MODE, feedforward_gains, run_autotune
from ift_ros.testing.judge import judge

SHIPPED = ("modal_stage_low_mode", "modal_stage_noncollocated")
HOLDOUT_IDS = tuple(range(910_001, 910_017))
"""Realisations neither the oracle nor any campaign uses: the oracle is fitted to the evaluation ids, and ``J_e`` on
these says how much of its lead is that fit."""


def describe(p: ControllerParams) -> dict[str, Any]:
    """The controller ``p`` as plain numbers: its feedback and every feedforward gain."""
    return {
        "kp": p.kp,
        "fd_hz": p.fd_hz,
        "fi_hz": p.fi_hz,
        "lp_f_hz": p.lowpass.f_hz,
        "lp_zeta": p.lowpass.zeta,
        "notches": [[n.fz_hz, n.zeta_z, n.fp_hz, n.zeta_p] for n in p.notches],
        **{n: float(getattr(p, n)) for n in FEEDFORWARD_NAMES},
    }


def run_stage(name: str, a: argparse.Namespace) -> dict[str, Any]:
    sc = load_scenario(name)
    stage = parse_modal_stage(safe_load(Path(sc.source).read_text())["plant"])
    campaign = replace(sc.campaign, mode=AUTOTUNE_MODE)
    if a.iterations is not None:
        campaign = replace(campaign, iterations=a.iterations)
    fb = campaign.feedback
    names = feedforward_gains(sc.trajectory)
    t0 = time.perf_counter()
    res = run_autotune(sc.rig(), campaign)
    wall_autotune = time.perf_counter() - t0
    quiet = replace(sc.stage, disturbance=DisturbanceModel())

    def full(p: ControllerParams) -> float:
        return evaluation_cost(sc.stage, sc.trajectory, p, fb.window)

    def reference_share(p: ControllerParams) -> float:
        """The share of ``p``'s ``J_e`` the reference leaves with no disturbance and no sensor noise."""
        return evaluation_cost(quiet, sc.trajectory, p, fb.window) / full(p)

    def holdout(p: ControllerParams) -> float:
        return evaluation_cost(sc.stage, sc.trajectory, p, fb.window, HOLDOUT_IDS)

    ev = FastEvaluator(sc.stage, sc.trajectory, sc.controller, fb.window, names=names)
    if a.oracle_from is not None:
        return _with_stored_oracle(
            name, a, res, wall_autotune, full, reference_share, holdout, ev, stage, campaign.iterations
        )
    problem = FamilyProblem(
        sc.stage,
        sc.trajectory,
        sc.controller,
        fb.bound,
        campaign.placement.margin_db,
        fb.window,
        notch_ratio_max=campaign.autotune.notch_ratio_max,
        feedforward=a.feedforward,
        feedforward_names=names,
    )
    t0 = time.perf_counter()
    orc = family_oracle(
        problem, spaces=family_spaces(a.box), seed=a.seed, maxiter=a.maxiter, popsize=a.popsize, finishes=a.finishes
    )
    wall_oracle = time.perf_counter() - t0
    assert orc.plain is not None and orc.feedforward_least_squares is not None
    fits = {
        "final": ev.least_squares(res.final),
        "family": orc.feedforward_least_squares,
        "plain": ev.least_squares(orc.plain.params),
    }
    final = res.final
    family = fits["family"].applied(orc.best.params)
    plain = fits["plain"].applied(orc.plain.params)
    final_ls = fits["final"].applied(res.final)
    j = {"final": full(final), "family": orc.cost_e_least_squares, "plain": full(plain), "final_ls": full(final_ls)}
    ls_agreement = {
        k: abs(fits[k].cost_e - full(fits[k].applied(p))) / full(fits[k].applied(p))
        for k, p in (("final", res.final), ("family", orc.best.params), ("plain", orc.plain.params))
    }
    base_ff = sc.controller.feedforward_vector(FEEDFORWARD_NAMES)
    agreement = []  # the fast path keeps the scenario's feedforward
    for p in (res.final, *(s.params for s in orc.structures)):
        q = p.with_feedforward_vector(FEEDFORWARD_NAMES, base_ff)
        jf = full(q)
        agreement.append(abs(ev.cost(q) - jf) / jf)
    h = {k: holdout(p) for k, p in (("final", final), ("family", family), ("plain", plain))}
    share = {k: reference_share(p) for k, p in (("final", final), ("family", family), ("plain", plain))}
    # each feedback with the scenario's feedforward gains instead (what a search keeping them would judge it by)
    scenario_ff = {
        k: full(p.with_feedforward_vector(FEEDFORWARD_NAMES, base_ff))
        for k, p in (("final", final), ("family", family), ("plain", plain))
    }
    # the family's feedback with each gain left at the scenario's value and the others fitted
    without = {
        n: FastEvaluator(sc.stage, sc.trajectory, sc.controller, fb.window, names=tuple(m for m in names if m != n))
        .least_squares(orc.best.params)
        .cost_e
        for n in names
    }
    structures = []
    for s in orc.structures:
        v = judge(stage, s.params)
        structures.append(
            {
                "n_filters": s.n_filters,
                "j_e": s.cost_e,
                "j_e_full": full(s.params),
                "study_judge_max_s_db": s.judged.max_s_db,
                "python_control_max_s_db": v.max_s_db,
                "python_control_stable": v.stable,
                "evaluations": s.evaluations,
                "candidates": s.candidates,
                "wall_s": round(s.wall_s, 1),
                "params": describe(s.params),
            }
        )
    final_verdict = judge(stage, final)
    return {
        "stage": name,
        "feedforward_gains": list(names),
        "autotune_wall_s": round(wall_autotune, 1),
        "autotune_stopped": res.stopped,
        "autotune_notches": len(final.notches),
        "j_final": j["final"],
        "j_final_reported": res.cost_e_final,
        "final_params": describe(final),
        "final_python_control_max_s_db": final_verdict.max_s_db,
        "final_python_control_stable": final_verdict.stable,
        "j_family": j["family"],
        "family_filters": orc.best.n_filters,
        "family_params": describe(family),
        "j_plain": j["plain"],
        "plain_params": describe(plain),
        "final_over_family": j["final"] / j["family"],
        "final_over_plain": j["final"] / j["plain"],
        "reference_share_final": share["final"],
        "reference_share_family": share["family"],
        "reference_share_plain": share["plain"],
        "j_final_scenario_ff": scenario_ff["final"],
        "j_family_scenario_ff": scenario_ff["family"],
        "j_plain_scenario_ff": scenario_ff["plain"],
        "j_family_one_gain_at_scenario_value": without,
        "j_final_feedback_ls_ff": j["final_ls"],
        "final_ls_params": describe(final_ls),
        "holdout_j_final": h["final"],
        "holdout_j_family": h["family"],
        "holdout_j_plain": h["plain"],
        "holdout_final_over_family": h["final"] / h["family"],
        "holdout_final_over_plain": h["final"] / h["plain"],
        "oracle_wall_s": round(wall_oracle, 1),
        "fast_path_max_rel_diff": max(agreement),
        "ls_superposition_max_rel_diff": max(ls_agreement.values()),
        "structures": structures,
        "settings": {
            "iterations": campaign.iterations,
            "seed": a.seed,
            "maxiter": a.maxiter,
            "popsize": a.popsize,
            "finishes": a.finishes,
            "feedforward": a.feedforward,
            "box": a.box,
        },
    }


def controller_of(d: dict[str, Any], template: ControllerParams) -> ControllerParams:
    """The controller :func:`describe` wrote, on ``template``'s sample time and notch-gain reading."""
    return replace(
        template,
        kp=d["kp"],
        fd_hz=d["fd_hz"],
        fi_hz=d["fi_hz"],
        lowpass=LowPass(d["lp_f_hz"], d["lp_zeta"]),
        notches=tuple(Notch(*n) for n in d["notches"]),
        **{n: d[n] for n in FEEDFORWARD_NAMES},
    )


def _with_stored_oracle(
    name: str,
    a: argparse.Namespace,
    res: Any,
    wall_autotune: float,
    full: Callable[[ControllerParams], float],
    reference_share: Callable[[ControllerParams], float],
    holdout: Callable[[ControllerParams], float],
    ev: FastEvaluator,
    stage: Any,
    iterations: int,
) -> dict[str, Any]:
    """The row of ``name`` with the oracle's picks read from ``a.oracle_from`` instead of searched again.

    The oracle never sees the campaign, so its picks stand for any autotune; their ``J_e`` is simulated again here
    and must agree with the stored one to 1e-9 relative (the same stage, realisations and window)."""
    stored = {r["stage"]: r for r in json.loads(Path(a.oracle_from).read_text())}[name]
    family = controller_of(stored["family_params"], res.final)
    plain = controller_of(stored["plain_params"], res.final)
    j_family, j_plain = full(family), full(plain)
    for got, want in ((j_family, stored["j_family"]), (j_plain, stored["j_plain"])):
        if abs(got / want - 1.0) > 1e-9:
            raise SystemExit(f"{name}: the stored oracle's J_e {want:.6g} simulates to {got:.6g} here")
    final = res.final
    final_ls = ev.least_squares(final).applied(final)
    verdict = judge(stage, final)
    h = {k: holdout(p) for k, p in (("final", final), ("family", family), ("plain", plain))}
    j_final = full(final)
    keep = ("family_filters", "oracle_wall_s", "structures", "j_family_one_gain_at_scenario_value")
    return {
        **{k: stored[k] for k in keep},
        "stage": name,
        "oracle_from": a.oracle_from,
        "feedforward_gains": stored["feedforward_gains"],
        "autotune_wall_s": round(wall_autotune, 1),
        "autotune_stopped": res.stopped,
        "autotune_notches": len(final.notches),
        "autotune_shaping_filters": res.placement.design.shaping if res.placement is not None else 0,
        "autotune_summary": res.summary(),
        "j_final": j_final,
        "j_final_reported": res.cost_e_final,
        "final_params": describe(final),
        "final_python_control_max_s_db": verdict.max_s_db,
        "final_python_control_stable": verdict.stable,
        "j_family": j_family,
        "family_params": describe(family),
        "j_plain": j_plain,
        "plain_params": describe(plain),
        "final_over_family": j_final / j_family,
        "final_over_plain": j_final / j_plain,
        "reference_share_final": reference_share(final),
        "reference_share_family": reference_share(family),
        "reference_share_plain": reference_share(plain),
        "j_final_feedback_ls_ff": full(final_ls),
        "final_ls_params": describe(final_ls),
        "holdout_j_final": h["final"],
        "holdout_j_family": h["family"],
        "holdout_j_plain": h["plain"],
        "holdout_final_over_family": h["final"] / h["family"],
        "holdout_final_over_plain": h["final"] / h["plain"],
        "settings": {**stored["settings"], "iterations": iterations},
    }


def best_of(files: list[str]) -> list[dict[str, Any]]:
    """Per stage, the row with the lowest family ``J_e`` over the result ``files``, its plain pick replaced by the
    lowest plain one; each keeps the file it came from (``family_from``, ``plain_from``)."""
    found = [{r["stage"]: r for r in json.loads(Path(f).read_text())} for f in files]
    rows = []
    for stage in SHIPPED:
        have = [(f, rows_[stage]) for f, rows_ in zip(files, found, strict=True) if stage in rows_]
        fam_file, fam = min(have, key=lambda x: x[1]["j_family"])
        plain_file, plain = min(have, key=lambda x: x[1]["j_plain"])
        row = {**fam, "j_plain": plain["j_plain"], "plain_params": plain["plain_params"]}
        row.update(family_from=fam_file, plain_from=plain_file, oracle_wall_s=sum(r["oracle_wall_s"] for _, r in have))
        rows.append(row)
    return rows


def table(rows: list[dict[str, Any]]) -> str:
    """The bench's Markdown table, one row a stage."""
    lines = [
        "| stage | J_e autotune final [m^2] | family oracle (filters) | final / family | best plain PID x LP "
        "| final / plain | reference-induced share: final, family, plain "
        "| final's feedback with least-squares feedforward: J_e, final / it "
        "| held-out: final / family, final / plain | python-control max\\|S\\| final [dB] | autotune, oracle wall |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    shares = ("reference_share_final", "reference_share_family", "reference_share_plain")
    for r in rows:
        lines.append(
            f"| `{r['stage']}` | {r['j_final']:.3g} | {r['j_family']:.3g} ({r['family_filters']}) "
            f"| **{r['final_over_family']:.2f}** | {r['j_plain']:.3g} | **{r['final_over_plain']:.2f}** "
            f"| {', '.join(f'{100 * r[k]:.2g} %' for k in shares)} "
            f"| {r['j_final_feedback_ls_ff']:.3g}, {r['j_final'] / r['j_final_feedback_ls_ff']:.2f} "
            f"| {r['holdout_final_over_family']:.2f}, {r['holdout_final_over_plain']:.2f} "
            f"| {r['final_python_control_max_s_db']:.3f} "
            f"| {r['autotune_wall_s']:.0f} s, {r['oracle_wall_s']:.0f} s |"
        )
    return "\n".join(lines)


def add_search_arguments(ap: argparse.ArgumentParser, *, maxiter: int, popsize: int, finishes: int) -> None:
    """The family oracle's search options (``--maxiter``, ``--popsize``, ``--finishes``, ``--box``), with these
    defaults."""
    ap.add_argument(
        "--maxiter", type=int, default=maxiter, help=f"differential evolution generations (default {maxiter})"
    )
    ap.add_argument("--popsize", type=int, default=popsize, help="population per variable (default %(default)s)")
    ap.add_argument("--finishes", type=int, default=finishes, help="SLSQP finishes per structure (default %(default)s)")
    ap.add_argument("--box", default="wide", help="the search box (family_oracle.BOXES: wide, fd2; default wide)")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--iterations", type=int, default=None, help="autotune refinement iterations (default: the scenario's)"
    )
    add_search_arguments(ap, maxiter=20, popsize=8, finishes=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--feedforward",
        choices=("kept", "least_squares"),
        default="least_squares",
        help="the search's feedforward: each candidate's least squares of the gains autotune tunes (default), or "
        "the scenario's",
    )
    ap.add_argument("--stage", action="append", help="a shipped stage (default both, one after the other)")
    ap.add_argument(
        "--oracle-from",
        metavar="JSON",
        help="take the oracle's picks from this result file (simulated again and checked) instead of searching",
    )
    ap.add_argument("--out", default="out/family_oracle_bench.json")
    ap.add_argument("--table", metavar="JSON", help="print the table of a written result file and exit")
    ap.add_argument(
        "--best-of",
        nargs="+",
        metavar="JSON",
        help="write to --out, per stage, the searches' lowest family pick and lowest plain pick over these result "
        "files (each an upper bound on the family's best; for --oracle-from), and exit",
    )
    a = ap.parse_args(argv)
    if a.table is not None:
        print(table(json.loads(Path(a.table).read_text())))
        return 0
    if a.best_of:
        Path(a.out).write_text(json.dumps(best_of(a.best_of), indent=1, default=float))
        print(f"wrote {a.out}")
        return 0
    rows = []
    for name in a.stage or SHIPPED:
        r = run_stage(name, a)
        rows.append(r)
        print(json.dumps(r, default=float), flush=True)
    print()
    print(table(rows))
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(rows, indent=1, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

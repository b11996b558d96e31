#!/usr/bin/env python3
"""Autotune against the independent family oracle on cases of the modal study (stages the project never tuned).

Case ``i`` of the modal study seeded ``--seed`` (:func:`~ift_ros.core.study.cases.sample_case`, the stage drawn
whole from :class:`~ift_ros.core.study.cases.ModalVariations`, the disturbance scaled and shifted, the case's
seed) starts where the study starts it (:func:`~ift_ros.core.study.cases.initial_controller`) and runs one
whole-controller autotune campaign with the scenario's settings. Then
:func:`~ift_ros.core.study.family_oracle.family_oracle` searches the same stage with the true plant, under the
bound the campaign promises, on the same realisations and window, never seeded with the campaign's result: the
best ``PID x LP x`` up to two filters and the best plain ``PID x LP``, each with its least-squares feedforward of
the gains autotune tunes. ``J_e`` is :func:`~ift_ros.core.study.oracle.evaluation_cost` (full simulation); the
final controller's true ``max|S|`` is python-control's (``ift_ros/testing/judge.py``).

The oracle is a global search with a finite budget (``--maxiter``, ``--popsize``, ``--finishes``): its ``J_e`` is
an upper bound on the family's best, so ``final / family`` below 1 says the search missed what autotune found.

Usage: ``.venv/bin/python benchmarks/family_oracle_study.py [--cases 24] [--seed 0] [--workers 2] [--out FILE]``;
``... --table FILE`` prints the table and the summary of a result file; ``... --against FILE --out FILE2`` runs
the campaigns of FILE's cases again and judges them by FILE's oracle figures (a change to autotune is measured
against the same yardstick without searching it again). Writes ``out/family_oracle_study.json`` (``--out`` to change
it).
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
import multiprocessing
import statistics
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any, NamedTuple

from family_oracle_bench import add_search_arguments, describe  # this folder's: plain numbers, search options

DEFAULT_SCENARIO = "modal_stage_low_mode"


class Case(NamedTuple):
    """One case of the study: its scenario, its modal stage, the autotune campaign, and the ``J_e`` of a
    controller on it."""

    sc: Any
    modal: Any
    campaign: Any
    cost: Callable[[Any], float]


def _case(scenario: str, index: int, seed: int) -> Case:
    """Case ``index`` of the study seeded ``seed`` (drawn once: its start is lowered until stable)."""
    from ift_ros.core.scenario import load_scenario
    from ift_ros.core.study.cases import modal_case_scenario
    from ift_ros.core.study.oracle import evaluation_cost
    from ift_ros.core.tune.autotune import AUTOTUNE_MODE

    sc, modal = modal_case_scenario(load_scenario(scenario), seed, index)
    campaign = replace(sc.campaign, mode=AUTOTUNE_MODE)
    return Case(sc, modal, campaign, lambda p: evaluation_cost(sc.stage, sc.trajectory, p, campaign.feedback.window))


def autotune_row(index: int, case: Case) -> dict[str, Any]:
    """Case ``index``'s campaign: its row's figures that do not come from the oracle."""
    from ift_ros.core.tune.autotune import run_autotune
    from ift_ros.errors import IftRosError
    from ift_ros.testing.judge import judge

    sc, modal, campaign, full = case
    start = sc.controller
    t0 = time.perf_counter()
    try:
        res = run_autotune(sc.rig(), campaign)
        final, stopped = res.final, res.stopped
    except IftRosError as exc:  # a campaign that did not complete: its start stands
        final, stopped = start, f"{type(exc).__name__}: {exc}"
    wall_autotune = time.perf_counter() - t0
    verdict = judge(modal, final)
    return {
        "case": index,
        "modes_hz": [m.f_hz for m in modal.modes],
        "mass_kg": modal.mass_kg,
        "autotune_stopped": stopped,
        "autotune_notches": len(final.notches),
        "j_start": full(start),
        "j_final": full(final),
        "final_python_control_max_s_db": verdict.max_s_db,
        "final_python_control_stable": verdict.stable,
        "final_params": describe(final),
        "bound_db": campaign.feedback.bound.plain(),
        "autotune_wall_s": round(wall_autotune, 1),
    }


def _with_ratios(row: dict[str, Any]) -> dict[str, Any]:
    row["final_over_family"] = row["j_final"] / row["j_family"]
    row["final_over_plain"] = row["j_final"] / row["j_plain"]
    return row


def run_case(
    scenario: str, index: int, seed: int, maxiter: int, popsize: int, finishes: int, box: str = "wide"
) -> dict[str, Any]:
    """Case ``index``: autotune, then the family oracle on the same stage; every figure of its row."""
    from ift_ros.core.study.family_oracle import FamilyProblem, family_oracle, family_spaces
    from ift_ros.core.tune.autotune import feedforward_gains

    case = _case(scenario, index, seed)
    row = autotune_row(index, case)
    sc, _, campaign, full = case
    fb = campaign.feedback
    problem = FamilyProblem(
        sc.stage,
        sc.trajectory,
        sc.controller,
        fb.bound,
        campaign.placement.margin_db,
        fb.window,
        notch_ratio_max=campaign.autotune.notch_ratio_max,
        feedforward="least_squares",
        feedforward_names=feedforward_gains(sc.trajectory),
    )
    t0 = time.perf_counter()
    orc = family_oracle(
        problem, spaces=family_spaces(box), seed=seed, maxiter=maxiter, popsize=popsize, finishes=finishes
    )
    wall_oracle = time.perf_counter() - t0
    assert orc.plain is not None and orc.feedforward_least_squares is not None
    row.update(
        j_family=orc.cost_e_least_squares,
        family_filters=orc.best.n_filters,
        j_plain=full(orc.plain.params),
        family_params=describe(
            orc.best.params
            if orc.feedforward_least_squares is None
            else orc.feedforward_least_squares.applied(orc.best.params)
        ),
        plain_params=describe(orc.plain.params),
        oracle_wall_s=round(wall_oracle, 1),
    )
    return _with_ratios(row)


def against(scenario: str, index: int, seed: int, stored: dict[str, Any]) -> dict[str, Any]:
    """Case ``index``'s campaign run again, judged by the oracle's figures of ``stored`` (its row in a result
    file): the oracle never sees the campaign, so its figures stand while the stage, the start and the trajectory
    do (the start's ``J_e`` must agree to :data:`~ift_ros.core.study.crosscheck.REL_TOLERANCE`, 1e-9 relative: the
    same simulation on another CPU differs by up to 1.4e-12, a different case by far more)."""
    from ift_ros.core.study.crosscheck import REL_TOLERANCE

    row = autotune_row(index, _case(scenario, index, seed))
    if abs(row["j_start"] / stored["j_start"] - 1.0) > REL_TOLERANCE:
        raise SystemExit(f"case {index}: the start's J_e {row['j_start']} is not the file's {stored['j_start']}")
    return _with_ratios({**stored, **row})


def summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Median and worst of the ratios, and how many cases end above the family's and plain PID's best."""
    fam = [r["final_over_family"] for r in rows]
    plain = [r["final_over_plain"] for r in rows]
    return {
        "cases": len(rows),
        "final_over_family_median": statistics.median(fam),
        "final_over_family_worst": max(fam),
        "within_1_3x": sum(x <= 1.3 for x in fam),
        "final_over_plain_median": statistics.median(plain),
        "final_over_plain_worst": max(plain),
        "worse_than_plain": sum(x > 1.0 for x in plain),
        "worst_final_max_s_db": max(r["final_python_control_max_s_db"] for r in rows),
        "all_stable": all(r["final_python_control_stable"] for r in rows),
    }


def best_of(results: list[dict[str, Any]], names: list[str]) -> dict[str, Any]:
    """Per case, the lowest family and plain ``J_e`` over the searches of ``results`` (the same cases, the same
    campaign: its ``J_e`` must agree to 1e-12 relative), with which search found each; ratios and summary again."""
    by_case = [{int(r["case"]): r for r in res["rows"]} for res in results]
    cases = sorted(set.intersection(*(set(b) for b in by_case)))
    rows = []
    for c in cases:
        found = [b[c] for b in by_case]
        j_final = found[0]["j_final"]
        if any(abs(r["j_final"] / j_final - 1.0) > 1e-12 for r in found):
            raise SystemExit(f"case {c}: the campaigns differ between the files ({[r['j_final'] for r in found]})")
        fam = min(range(len(found)), key=lambda k: found[k]["j_family"])
        plain = min(range(len(found)), key=lambda k: found[k]["j_plain"])
        row = dict(found[fam])
        row.update(
            j_plain=found[plain]["j_plain"],
            plain_params=found[plain].get("plain_params"),
            family_from=names[fam],
            plain_from=names[plain],
            oracle_wall_s=sum(r["oracle_wall_s"] for r in found),
        )
        row["final_over_family"] = j_final / row["j_family"]
        row["final_over_plain"] = j_final / row["j_plain"]
        rows.append(row)
    settings = {"best_of": [{"file": n, **r["settings"]} for n, r in zip(names, results, strict=True)], "workers": 0}
    wall = sum(r["wall_s"] for r in results)
    return {"settings": settings, "wall_s": wall, "summary": summary(rows), "rows": rows}


def table(result: dict[str, Any]) -> str:
    """The Markdown table (one row a case) and the summary line."""
    lines = [
        "| case | modes [Hz] | J_e start [m^2] | autotune final | family oracle (filters) | final / family "
        "| best plain PID x LP | final / plain | python-control max\\|S\\| final [dB] | autotune, oracle wall |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in result["rows"]:
        modes = ", ".join(f"{f:.0f}" for f in r["modes_hz"])
        lines.append(
            f"| {r['case']} | {modes} | {r['j_start']:.3g} | {r['j_final']:.3g} | {r['j_family']:.3g} "
            f"({r['family_filters']}) | **{r['final_over_family']:.2f}** | {r['j_plain']:.3g} "
            f"| **{r['final_over_plain']:.2f}** | {r['final_python_control_max_s_db']:.2f} "
            f"| {r['autotune_wall_s']:.0f} s, {r['oracle_wall_s']:.0f} s |"
        )
    s = result["summary"]
    lines.append("")
    lines.append(
        f"{s['cases']} cases: final / family median **{s['final_over_family_median']:.2f}**, worst "
        f"**{s['final_over_family_worst']:.2f}**, {s['within_1_3x']} of {s['cases']} within 1.3x; final / plain "
        f"median {s['final_over_plain_median']:.2f}, worst {s['final_over_plain_worst']:.2f}, "
        f"{s['worse_than_plain']} above the best plain PID x LP; worst true max|S| {s['worst_final_max_s_db']:.2f} "
        f"dB, all stable: {s['all_stable']}; wall {result['wall_s']:.0f} s"
    )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default=DEFAULT_SCENARIO, help="a modal scenario (default %(default)s)")
    ap.add_argument("--cases", type=int, default=24, help="cases 0 .. N-1 of the study (default 24)")
    ap.add_argument("--seed", type=int, default=0, help="the study's seed (default 0)")
    ap.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    add_search_arguments(ap, maxiter=8, popsize=6, finishes=2)
    ap.add_argument("--out", default="out/family_oracle_study.json")
    ap.add_argument("--table", metavar="JSON", help="print the table of a written result file and exit")
    ap.add_argument(
        "--best-of",
        nargs="+",
        metavar="JSON",
        help="combine result files of the same cases into --out: per case the lowest family and plain J_e any of "
        "their searches found (each an upper bound on the family's best), and exit",
    )
    ap.add_argument(
        "--against",
        metavar="JSON",
        help="run the campaigns of the cases of a written result file again and judge them by its oracle's "
        "figures (the oracle is not searched again) into --out",
    )
    a = ap.parse_args(argv)
    if a.table:
        print(table(json.loads(Path(a.table).read_text())))
        return 0
    if a.best_of:
        result = best_of([json.loads(Path(f).read_text()) for f in a.best_of], a.best_of)
        Path(a.out).write_text(json.dumps(result, indent=1))
        print(table(result))
        print(f"wrote {a.out}")
        return 0
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []
    ctx = multiprocessing.get_context("spawn")
    stored = json.loads(Path(a.against).read_text()) if a.against else None
    with cf.ProcessPoolExecutor(max_workers=a.workers, mp_context=ctx) as pool:
        if stored is None:
            futures = [
                pool.submit(run_case, a.scenario, i, a.seed, a.maxiter, a.popsize, a.finishes, a.box)
                for i in range(a.cases)
            ]
        else:
            futures = [pool.submit(against, a.scenario, int(r["case"]), a.seed, r) for r in stored["rows"]]
        for fut in cf.as_completed(futures):
            r = fut.result()
            rows.append(r)
            print(
                f"case {r['case']}: final / family {r['final_over_family']:.2f}, final / plain "
                f"{r['final_over_plain']:.2f} ({len(rows)}/{a.cases}, {time.perf_counter() - t0:.0f} s)",
                flush=True,
            )
    rows.sort(key=lambda r: int(r["case"]))
    keys = ("scenario", "cases", "seed", "workers", "maxiter", "popsize", "finishes", "box")
    settings = {k: getattr(a, k) for k in keys}
    if stored is not None:
        settings = {**stored["settings"], "against": a.against, "workers": a.workers}
    result = {"settings": settings, "wall_s": time.perf_counter() - t0, "summary": summary(rows), "rows": rows}
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(result, indent=1))
    print(table(result))
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""The robustness study's page: a summary, the histograms, and one row per case, in one self-contained HTML file
(figures embedded as ``data:`` URIs, the campaign report's style sheet), plus the study as JSON beside it."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from ift_ros.core.study.study import StudyResult
from ift_ros.report.figures import DPI, STUDY_FIGURES
from ift_ros.report.html import _CSS, _e, _num, _row, figure_html

STUDY_FILE = "study.html"
STUDY_JSON = "study.json"

_TITLES = {"improvement": "Improvement per case", "sensitivity": "True max |S| of every applied controller"}
_CAPTIONS = {
    "improvement": (
        "Per case, the campaign's cost of the initial controller divided by that of the final one, both run on the "
        "same disturbance realisation of the case's stage (&gt; 1: better). A case whose campaign applied nothing "
        "sits at 1; one whose initial controller tripped an interlock has no baseline and is left out."
    ),
    "sensitivity": (
        "The true max |S| = max |1/(1 + C P)| on the <em>true</em> perturbed plant (which the tuner never sees) of "
        "every controller a campaign applied, over all cases; the initial controllers are not included."
    ),
}


def _variations(result: StudyResult) -> str:
    v = result.variations
    return _e(
        f"mass x[{1 - v.mass_rel:g}, {1 + v.mass_rel:g}], resonance x[{1 - v.resonance_rel:g}, "
        f"{1 + v.resonance_rel:g}] (uniform); resonance damping x{v.damping_factor}, disturbance RMS "
        f"x{v.disturbance_gain}, disturbance bands x{v.disturbance_shift} (log-uniform)"
    )


def _summary(result: StudyResult) -> str:
    s = result.summary
    sb = f"{result.sb_db:g} dB" if isinstance(result.sb_db, float | int) else _e(result.sb_db)
    rows = [
        ("scenario", _e(result.scenario)),
        ("cases", f"{s.n} (seed {result.seed})"),
        ("campaign", _e(f"{result.mode}, {result.iterations} iterations")),
        ("variations", _variations(result)),
        ("bound", f"S<sub>b</sub> = {sb}, &epsilon; = {result.epsilon_db:g} dB"),
        ("ran on", _e(f"{result.runner}, {result.wall_s:.1f} s")),
        (
            "converged",
            f"{s.converged} of {s.n} ({100 * s.converged_fraction:.1f} %): all iterations ran and the largest "
            f"relative parameter change was &le; {100 * result.settle_rel:g} % in each of the last two",
        ),
        ("completed", f"{s.completed} of {s.n}"),
        (
            "improvement",
            f"median &times;{_num(s.improvement_median)}, worst &times;{_num(s.improvement_worst)}, "
            f"best &times;{_num(s.improvement_best)} over the {s.evaluated} cases with a baseline; median "
            f"&times;{_num(s.improvement_median_tuned)} over the {s.tuned} cases that applied a controller",
        ),
        (
            "worst true max|S|",
            f"{s.worst_true_max_s_db:.4f} dB (case {s.worst_case}), over the {s.applied} applied controllers; "
            f"worst true g = {s.worst_true_g_db:.4f} dB",
        ),
        (
            "unsafe applied",
            f"<b>{s.unsafe_applied}</b> (in {s.cases_with_unsafe} cases; {s.unstable_applied} unstable)",
        ),
        (
            "initial controller",
            f"already unsafe on the true plant in {s.initial_unsafe} cases (worst {_num(s.worst_initial_max_s_db)} "
            f"dB); the campaign applied nothing in {s.initial_unsafe_refused} of them",
        ),
        ("refused candidates", f"{s.refused}, of which {s.refused_truly_unsafe} unsafe on the true plant too"),
    ]
    return "<table>" + "".join(_row([f"<b>{k}</b>", v], left=2) for k, v in rows) + "</table>"


def _cases_table(result: StudyResult) -> str:
    head = [
        "case",
        "mass",
        "f<sub>res</sub>",
        "damping",
        "converged",
        "improvement",
        "initial max|S| [dB]",
        "worst applied max|S| [dB]",
        "final max|S| [dB]",
        "applied",
        "unsafe",
        "refused",
        "stopped",
    ]
    lines = [_row(head, header=True)]
    for c in result.cases:
        k = c.case
        worst = max(c.applied_max_s_db) if c.applied_max_s_db else math.nan
        lines.append(
            _row(
                [
                    str(k.index),
                    f"{k.mass_factor:.3f}",
                    f"{k.resonance_factor:.3f}",
                    f"{k.damping_factor:.3f}",
                    "yes" if c.converged else "no",
                    _num(c.improvement),
                    _num(c.initial.max_s_db),
                    _num(worst),
                    _num(c.final_max_s_db),
                    str(len(c.applied_max_s_db)),
                    str(c.unsafe_applied),
                    str(c.refused),
                    f'<span style="text-align:left">{_e(c.stopped)}</span>',
                ],
                cls="rejected" if c.unsafe_applied else "",
            )
        )
    return f'<table class="iter">{"".join(lines)}</table>'


def render_study_html(result: StudyResult, figures: dict[str, Path]) -> str:
    """The study page with the PNG files in ``figures`` embedded."""
    title = f"Robustness study: {result.scenario}, {result.summary.n} cases"
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{_e(title)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{_e(title)}</h1>",
        "<h2>Summary</h2>",
        _summary(result),
        "<h2>Figures</h2>",
    ]
    for name, path in figures.items():
        parts.append(figure_html(name, path, _TITLES[name], _CAPTIONS[name]))
    parts += ["<h2>Cases</h2>", _cases_table(result), "</body></html>"]
    return "\n".join(parts) + "\n"


def write_study_report(result: StudyResult, out_dir: str | Path, *, dpi: int = DPI) -> Path:
    """Write ``study_<figure>.png``, ``study.json`` and a self-contained ``study.html`` into ``out_dir``.

    Returns
    -------
    Path
        ``out_dir / "study.html"``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    figures = {name: plot(result, out / f"study_{name}.png", dpi=dpi) for name, plot in STUDY_FIGURES.items()}
    write_study_json(result, out / STUDY_JSON)
    page = out / STUDY_FILE
    page.write_text(render_study_html(result, figures), encoding="utf-8")
    return page


def _jsonable(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None if math.isnan(x) else ("inf" if x > 0 else "-inf")
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    return x


def write_study_json(result: StudyResult, path: str | Path) -> Path:
    """The study as strict JSON (NaN as ``null``, infinities as strings)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(_jsonable(result.to_dict()), indent=1, allow_nan=False) + "\n")
    return p

"""One self-contained HTML page for a campaign: a summary, the per-iteration table and every figure.

The figures are embedded as base64 ``data:`` URIs and the style sheet is inline, so the single file shows
everything wherever it is opened (no external CSS, JS, fonts or images).
"""

from __future__ import annotations

import base64
import html
import math
from pathlib import Path
from typing import Any

import numpy as np

from ift_ros.core.tune.modes import CampaignMode
from ift_ros.report.figures import DPI, render_figures
from ift_ros.report.record import CampaignRecord, parameter_unit

REPORT_FILE = "report.html"

_CSS = """
body { font-family: system-ui, sans-serif; max-width: 1000px; margin: 1.5em auto; padding: 0 1em; color: #222; }
h1 { font-size: 1.5em; } h2 { font-size: 1.2em; margin-top: 1.6em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.2em 0.6em; text-align: right; }
th { background: #f2f2f2; } td.l, th.l { text-align: left; }
tr.rejected td { color: #a00; } table.iter td:last-child { text-align: left; }
figure { margin: 1.2em 0; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #444; margin-top: 0.3em; }
code { font-size: 0.95em; }
"""


def _num(x: float) -> str:
    """A number for a table cell: 4 significant digits, ``-`` for NaN."""
    if not math.isfinite(x):
        return "&ndash;"
    return f"{x:.4g}"


def _row(cells: list[str], *, header: bool = False, left: int = 0, cls: str = "") -> str:
    tag = "th" if header else "td"
    out = []
    for i, c in enumerate(cells):
        attr = ' class="l"' if i < left else ""
        out.append(f"<{tag}{attr}>{c}</{tag}>")
    klass = f' class="{cls}"' if cls else ""
    return f"<tr{klass}>{''.join(out)}</tr>"


def _e(text: object) -> str:
    return html.escape(str(text), quote=True)


def _captions(record: CampaignRecord) -> dict[str, str]:
    window = _e(", ".join(record.window) if record.window else "the whole trace")
    before = record.before
    after = record.after
    b_id = f"experiment {before.experiment_id}" if before is not None else "none"
    a_id = f"experiment {after.experiment_id}" if after is not None else "none"
    if record.mode == CampaignMode.FEEDBACK:
        cost = (
            "J<sub>e</sub> = e<sup>T</sup>e / 2N over the cost window (paper 1 eq. 1), from experiment I of "
            "each iteration; the star is the final experiment at the final parameters."
        )
    else:
        cost = (
            "Sum of squared error &Sigma;e<sup>2</sup> over the cost window (paper 2 eq. 1), from each "
            "iteration's experiment; the star is the final experiment at the final parameters."
        )
    return {
        "parameters": (
            "Tuned parameters per iteration, one panel per parameter. Point <i>i</i> is the set iteration "
            "<i>i</i>'s experiments ran with; the star is the final set, applied after the last iteration."
        ),
        "cost": f"{cost} Cost window: {window}. Logarithmic scale.",
        "sensitivity": (
            "|S| = |1/(1 + C(e<sup>j&omega;T</sup>) P&#770;)| computed from the controllers and the "
            "<em>measured</em> plant FRF (paper 1 eq. 4), for the initial and the final parameters, with the "
            "bound S<sub>b</sub> and the tolerated limit S<sub>b</sub> + &epsilon;."
        ),
        "controller": (
            "|C<sub>fb</sub>(e<sup>j&omega;T</sup>)| of the initial and the final controller as the loop runs it "
            "(paper 1 eqs. 28-30, discretised), the zero frequency of every tuned notch marked: the filters were "
            "part of the tuned vector."
        ),
        "error": (
            f"Top: servo error before (initial parameters, {b_id}) and after (final parameters, {a_id}); the "
            f"shaded phases are the cost window ({window}). Bottom: cumulative power spectral density of the "
            "error over the cost window, the running integral over frequency of its one-sided PSD; its end "
            "value equals the variance of the error over the window (its square root the RMS), so a step "
            "in the curve shows the band that contributes it."
        ),
        "frf": (
            "Plant frequency-response function measured in closed loop (magnitude, unwrapped phase) and the "
            "coherence of excitation and output: where coherence is low the estimate, and the |S| computed "
            "from it, is less trustworthy."
        ),
    }


_FIGURE_TITLES = {
    "parameters": "Parameter convergence",
    "cost": "Cost per iteration",
    "sensitivity": "Sensitivity before and after",
    "controller": "Controller before and after",
    "error": "Error before and after, cumulative PSD",
    "frf": "Measured plant FRF",
}


def _summary(record: CampaignRecord) -> str:
    costs = record.cost_history
    c0, cn = float(costs[0]), float(costs[-1])
    ratio = f" (&times;{cn / c0:.3g})" if c0 > 0.0 and math.isfinite(cn) else ""
    n_exp = len(record.traces) + (record.final_trace is not None) + (record.frf is not None)
    rows = [
        ("mode", _e(record.mode)),
        ("iterations", f"{record.iterations} ({_e(record.stopped)})"),
        ("experiments", f"{n_exp} (FRF: {'yes' if record.frf is not None else 'no'})"),
        ("cost window", _e(", ".join(record.window) if record.window else "whole trace")),
        ("cost", _e(record.cost_name)),
        ("initial cost", f"{_num(c0)} m²"),
        ("final cost", f"{_num(cn)} m²{ratio}"),
        ("trajectory", _e(f"{record.trajectory.name}, {record.trajectory.duration_s:.4g} s")),
        ("source", f"<code>{_e(record.source)}</code>"),
    ]
    if record.mode == CampaignMode.FEEDBACK:
        bound = record.sb_db_curve.sb_db
        sb = f"{bound:g} dB" if isinstance(bound, float | int) else "curve " + _e(bound)
        rows.insert(5, ("bound", f"S<sub>b</sub> = {sb}, &epsilon; = {record.epsilon_db:g} dB"))
        gain = (
            "w<sub>p</sub>/w<sub>z</sub> (as printed)"
            if record.initial.notch_gain == "literal"
            else ("(w<sub>p</sub>/w<sub>z</sub>)<sup>2</sup> (unit DC gain)")
        )
        rows.insert(6, ("eq. (30) notch gain", f"{_e(record.initial.notch_gain)}: {gain}"))
    body = "".join(_row([f"<b>{k}</b>", v], left=2) for k, v in rows)
    return f"<table>{body}</table>"


def _parameters_table(record: CampaignRecord) -> str:
    r0, rn = record.rho_initial, record.rho_final
    lines = [_row(["parameter", "unit", "initial", "final", "change"], header=True, left=2)]
    for name, a, b in zip(record.parameter_names, r0, rn, strict=True):
        change = f"{(b - a) / abs(a) * 100.0:+.1f} %" if a != 0.0 else "&ndash;"
        lines.append(_row([_e(name), _e(parameter_unit(name)), _num(a), _num(b), change], left=2))
    return f"<table>{''.join(lines)}</table>"


def _iterations_table(record: CampaignRecord) -> str:
    fb = record.mode == CampaignMode.FEEDBACK
    names = [_e(f"{n} ({parameter_unit(n)})") for n in record.parameter_names]
    head = ["i", *names, "J<sub>e</sub> (m²)" if fb else "&Sigma;e² (m²)"]
    if fb:
        head += ["J (m²)", "g (dB)", "g next (dB)", "&gamma;", "inner"]
    else:
        head += ["&gamma;"]
    head += ["accepted", "experiments", "note"]
    lines = [_row(head, header=True)]
    for s in record.steps:
        cells = [str(s.iteration), *(_num(float(v)) for v in s.rho), _num(s.cost_e)]
        if fb:
            cells += [_num(s.cost), _num(s.g_db), _num(s.g_next_db), _num(s.gamma), str(s.inner_iterations)]
        else:
            cells += [_num(s.gamma)]
        ids = ", ".join(str(i) for i in s.experiment_ids)
        cells += ["yes" if s.accepted else "no", ids, _e(s.note)]
        lines.append(_row(cells, cls="" if s.accepted else "rejected"))
    final = [
        "final",
        *(_num(float(v)) for v in record.rho_final),
        _num(record.final_cost()),
    ]
    if fb:
        g_final = record.steps[-1].g_next_db  # the constraint the last step predicted for what it applied
        final += ["", _num(g_final), "", "", ""]
    else:
        final += [""]
    fid = str(record.final_trace.experiment_id) if record.final_trace is not None else ""
    final += ["", fid, "final experiment"]
    lines.append(_row(final))
    note = ""
    if fb:
        g = record.g_history_db
        gmax = float(np.nanmax(g)) if g.size and np.any(np.isfinite(g)) else math.nan
        note = (
            "<p>g = max<sub>&omega;</sub>(|S|<sub>dB</sub> &minus; S<sub>b,dB</sub>) on the measured FRF (paper 1 "
            f"eq. 3) at each iteration's parameters; largest: {_num(gmax)} dB (limit &epsilon; = "
            f"{record.epsilon_db:g} dB). J = J<sub>e</sub> + &alpha; J<sub>g</sub> is the penalised cost.</p>"
        )
    return f'<table class="iter">{"".join(lines)}</table>{note}'


def figure_html(name: str, path: str | Path, title: str, caption: str) -> str:
    """A ``<figure>`` with the PNG at ``path`` embedded as a data URI; ``caption`` is HTML, ``title`` text."""
    data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
    return (
        f'<figure id="fig-{name}"><img src="data:image/png;base64,{data}" alt="{_e(title)}">'
        f"<figcaption><b>{_e(title)}.</b> {caption}</figcaption></figure>"
    )


def render_html(record: CampaignRecord, figures: dict[str, Path]) -> str:
    """The report page, with the PNG files in ``figures`` embedded as data URIs."""
    caps = _captions(record)
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{_e(record.title)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{_e(record.title)}</h1>",
        "<h2>Summary</h2>",
        _summary(record),
        "<h2>Parameters</h2>",
        _parameters_table(record),
    ]
    if record.steps:
        parts += ["<h2>Iterations</h2>", _iterations_table(record)]
    parts.append("<h2>Figures</h2>")
    for name, path in figures.items():
        parts.append(figure_html(name, path, _FIGURE_TITLES[name], caps[name]))
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


def write_report(record: CampaignRecord, out_dir: str | Path, *, dpi: int = DPI) -> Path:
    """Write every available figure as PNG and a self-contained ``report.html`` into ``out_dir``.

    Parameters
    ----------
    record : CampaignRecord
    out_dir : str or Path
        Created if missing; existing figure files of the same names are overwritten.
    dpi : int
        Resolution of the PNGs.

    Returns
    -------
    Path
        ``out_dir / "report.html"``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    figures = render_figures(record, out, dpi=dpi)
    page = out / REPORT_FILE
    page.write_text(render_html(record, figures), encoding="utf-8")
    return page


def write_autotune_report(account: Any, sb_db: float, out_dir: str | Path, *, title: str, dpi: int = DPI) -> Path:
    """An autotune campaign's report (:class:`~ift_ros.core.tune.autotune.AutotuneResult`): its tables (resonances
    found and placed, the controller at each stage with ``max|S|`` on the FRF and ``J_e``, the refinement), the
    figure of the FRF, resonances, notches and ``|S|`` per stage (``autotune.png``), and the campaign as JSON
    (``autotune.json``), in ``out_dir``; returns ``out_dir / "report.html"``."""
    import json

    from ift_ros.report.autotune import autotune_dict, autotune_tables
    from ift_ros.report.figures import autotune_figure

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "autotune.json").write_text(json.dumps(autotune_dict(account, sb_db=sb_db), indent=1))
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{_e(title)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{_e(title)}</h1>",
        f"<p>{_e(account.stopped)}; {_e(account.summary())}</p>",
    ]
    for name, head, rows in autotune_tables(account, sb_db=sb_db):
        parts += [f"<h2>{_e(name)}</h2>", '<table class="iter">', _row([_e(h) for h in head], header=True)]
        parts += [_row([_e(c) for c in r]) for r in rows] + ["</table>"]
    if account.frf is not None:
        png = autotune_figure(account, sb_db, out / "autotune.png", dpi=dpi)
        caption = "the measured FRF with the rigid-body line and the resonances found, the notches placed, and the "
        caption += "sensitivity |S| of the start, the placed and the final controller on the FRF against S_b"
        parts.append(figure_html("autotune", png, "Autotune", _e(caption)))
    parts.append("</body></html>")
    page = out / REPORT_FILE
    page.write_text("\n".join(parts) + "\n", encoding="utf-8")
    return page

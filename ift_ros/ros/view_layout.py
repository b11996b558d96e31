"""The Foxglove layout shipped with the project (``share/ift_ros/foxglove_layout.json``), built from
:mod:`foxglove.layouts`: the panels a motion engineer watches a campaign with, live (the viewer's channels) or on a
bag (the recorder's topics, the same names and types).

Panels: the latest experiment's e(t) and force, J_e per iteration, the parameters each iteration ran with and the
update, the controller's applied sets, the measured FRF (real and imaginary part over frequency, and its coherence),
the tuner's progress as it is (accepted or refused, and why), the stage's telemetry and ``/diagnostics``; and, from
the user script :data:`SENSITIVITY_SCRIPT`, |S| of the controller in force against S_b and the FRF's |P|, in dB;
and |S| of each set the tuner judged, applied or refused (``tuner/sensitivity``).
``scripts/view_layout.py`` writes the file; ``tests/ros/test_view_layout.py`` checks that it is what this module
builds and that every panel's topic is one the view serves.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import foxglove.layouts as fl

from ift_ros.ros.names import qualified

SHARE = Path(__file__).resolve().parents[2] / "share" / "ift_ros"
LAYOUT_PATH = SHARE / "foxglove_layout.json"
"""Where the layout lives in a source checkout (installed into ``<prefix>/share/ift_ros/``)."""
SENSITIVITY_SCRIPT = SHARE / "sensitivity_script.ts"
"""The layout's user script: |P| of the measured FRF, |S| of the controller in force on it and S_b, in dB over
frequency, computed in Foxglove from ``/orchestrator/frf``, ``/controller/realisation`` and ``/tuner/campaign``."""
SENSITIVITY_TOPIC = "/foxglove_script/ift_ros/sensitivity"
"""Where the user script publishes, inside Foxglove only."""
SCRIPT_INPUTS = ("orchestrator/frf", "controller/realisation", "tuner/campaign")

RUNNING = '{state=="running"}'
"""Message-path filter: the progress messages of the iterations (not the campaign's last, which has no record)."""


def _series(value: str, label: str, **kw: Any) -> fl.PlotSeries:
    return fl.PlotSeries(value=value, label=label, **kw)


def _over(x_path: str, series: list[fl.PlotSeries], *, title: str, y_label: str, x_label: str) -> fl.PlotPanel:
    """Arrays of the latest message plotted against another array of it (a trace over time, an FRF over f)."""
    return fl.PlotPanel(
        title=title,
        config=fl.PlotConfig(
            paths=series,
            x_axis_val="currentCustom",
            x_axis_path=fl.PlotXAxisPath(value=x_path),
            x_axis_label=x_label,
            y_axis_label=y_label,
            show_legend=True,
        ),
    )


def _per_iteration(series: list[fl.PlotSeries], *, title: str, y_label: str, ns: str) -> fl.PlotPanel:
    """One point per iteration, against the iteration number."""
    return fl.PlotPanel(
        title=title,
        config=fl.PlotConfig(
            paths=series,
            x_axis_val="custom",
            x_axis_path=fl.PlotXAxisPath(value=f"{qualified(ns, 'tuner/progress')}{RUNNING}.record.iteration"),
            x_axis_label="iteration",
            y_axis_label=y_label,
            show_legend=True,
        ),
    )


def _item(content: Any, proportion: float = 1.0) -> fl.SplitItem:
    return fl.SplitItem(content=content, proportion=proportion)


def sensitivity_script(namespace: str = "/") -> str:
    """The user script's source with its inputs under ``namespace``."""
    source = SENSITIVITY_SCRIPT.read_text()
    for name in SCRIPT_INPUTS:
        source = source.replace(f'"/{name}"', f'"{qualified(namespace, name)}"')
    return source


def build_layout(namespace: str = "/") -> fl.Layout:
    """The campaign layout for a graph in ``namespace``."""
    trace, progress = qualified(namespace, "stage/trace"), qualified(namespace, "tuner/progress")
    frf, params = qualified(namespace, "orchestrator/frf"), qualified(namespace, "controller/params")
    tel = qualified(namespace, "stage/telemetry")
    rec = f"{progress}{RUNNING}.record"
    error = _over(
        f"{trace}.t_s[:]",
        [_series(f"{trace}.e_m[:]", "e (m)"), _series(f"{trace}.u_aux_m[:]", "u_aux (m)")],
        title="e(t), latest experiment",
        y_label="m",
        x_label="t (s)",
    )
    force = _over(
        f"{trace}.t_s[:]",
        [_series(f"{trace}.force_n[:]", "force (N)"), _series(f"{trace}.u_ff_n[:]", "feedforward (N)")],
        title="force(t), latest experiment",
        y_label="N",
        x_label="t (s)",
    )
    cost = _per_iteration(
        [_series(f"{rec}.cost_e", "J_e"), _series(f"{rec}.cost", "J")],
        title="J_e per iteration",
        y_label="J",
        ns=namespace,
    )
    rho = _per_iteration(
        [_series(f"{rec}.parameters[{i}]", f"rho[{i}]") for i in range(4)],
        title="parameters per iteration (record.parameter_names)",
        y_label="value",
        ns=namespace,
    )
    g = _per_iteration(
        [_series(f"{rec}.g_db", "g (dB)"), _series(f"{rec}.g_next_db", "g predicted for the update (dB)")],
        title="|S| constraint g on the measured FRF",
        y_label="dB",
        ns=namespace,
    )
    applied = fl.PlotPanel(
        title="controller: applied feedforward",
        config=fl.PlotConfig(
            paths=[_series(f"{params}.{n}", n) for n in ("ff_acc", "ff_vel", "ff_jerk", "ff_snap")],
            x_axis_val="timestamp",
            show_legend=True,
        ),
    )
    feedback = fl.PlotPanel(
        title="controller: applied feedback corners",
        config=fl.PlotConfig(
            paths=[_series(f"{params}.{n}", n) for n in ("fd_hz", "fi_hz", "lp_f_hz")],
            x_axis_val="timestamp",
            y_axis_label="Hz",
            show_legend=True,
        ),
    )
    frf_panel = _over(
        f"{frf}.f_hz[:]",
        [_series(f"{frf}.re[:]", "Re P (m/N)"), _series(f"{frf}.im[:]", "Im P (m/N)")],
        title="measured FRF",
        y_label="m/N",
        x_label="f (Hz)",
    )
    coherence = _over(
        f"{frf}.f_hz[:]",
        [_series(f"{frf}.coherence[:]", "coherence")],
        title="FRF coherence",
        y_label="-",
        x_label="f (Hz)",
    )
    sens = SENSITIVITY_TOPIC
    s_panel = _over(
        f"{sens}.f_hz[:]",
        [_series(f"{sens}.s_db[:]", "|S| (dB)"), _series(f"{sens}.sb_db[:]", "S_b (dB)")],
        title="|S| of the controller in force on the measured FRF, and S_b",
        y_label="dB",
        x_label="f (Hz)",
    )
    judged = qualified(namespace, "tuner/sensitivity")
    candidate = _over(
        f"{judged}.f_hz[:]",
        [_series(f"{judged}.s_db[:]", "|S| (dB)"), _series(f"{judged}.bound_db[:]", "S_b (dB)")],
        title="|S| of the latest set the tuner judged (applied or refused: tuner/sensitivity), and S_b",
        y_label="dB",
        x_label="f (Hz)",
    )
    p_panel = _over(
        f"{sens}.f_hz[:]",
        [_series(f"{sens}.plant_db[:]", "|P| (dB re 1 m/N)")],
        title="FRF |P|",
        y_label="dB",
        x_label="f (Hz)",
    )
    telemetry = fl.PlotPanel(
        title="telemetry e, latest shown batch (decimated: see the channel metadata)",
        config=fl.PlotConfig(paths=[_series(f"{tel}.e_m[:]", "e (m)")], x_axis_val="index", show_legend=True),
    )
    state = fl.RawMessagesPanel(title="tuner progress", config=fl.RawMessagesConfig(topic_path=progress))
    diagnostics = fl.DiagnosticsSummaryPanel(
        config=fl.DiagnosticsSummaryConfig(topic_to_render=qualified(namespace, "diagnostics"))
    )
    return fl.Layout(
        user_scripts={
            "ift_ros_sensitivity": fl.UserScript(name="ift-ros |S| and |P|", source_code=sensitivity_script(namespace))
        },
        content=fl.SplitContainer(
            direction="row",
            items=[
                _item(fl.SplitContainer(direction="column", items=[_item(error), _item(force), _item(telemetry)])),
                _item(fl.SplitContainer(direction="column", items=[_item(cost), _item(rho), _item(g)])),
                _item(fl.SplitContainer(direction="column", items=[_item(s_panel), _item(p_panel), _item(frf_panel)])),
                _item(
                    fl.SplitContainer(direction="column", items=[_item(candidate), _item(coherence), _item(applied)])
                ),
                _item(fl.SplitContainer(direction="column", items=[_item(feedback), _item(state), _item(diagnostics)])),
            ],
        ),
    )


def layout_json(namespace: str = "/") -> str:
    """The layout as the file holds it: indented JSON, keys in a stable order, a final newline."""
    return json.dumps(json.loads(build_layout(namespace).to_json()), indent=2) + "\n"

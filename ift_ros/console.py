"""What ``ift-ros`` and the demo print: tables and a progress bar, drawn by ``rich`` on a terminal, plain text
otherwise (a pipe, a log file, CI), so that scripts and tests read stable lines."""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from typing import Any, TextIO

from rich import box
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table


def fmt(x: float) -> str:
    """A number in a table: 6 significant digits, ``nan`` for NaN."""
    return "nan" if isinstance(x, float) and math.isnan(x) else f"{x:.6g}"


def _numeric(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return cell == ""
    return True


def console(stream: TextIO | None = None) -> Console:
    """A rich console on ``stream`` (default stdout): colours and boxes on a terminal, plain text elsewhere."""
    stream = stream or sys.stdout
    tty = bool(getattr(stream, "isatty", lambda: False)())
    return Console(file=stream, force_terminal=tty, no_color=not tty, highlight=False, width=None if tty else 200)


def table(head: Sequence[str], rows: Sequence[Sequence[str]], *, title: str = "", stream: TextIO | None = None) -> str:
    """``rows`` under ``head`` as text: a rich table on a terminal, aligned plain columns elsewhere."""
    c = console(stream)
    t = Table(*head, title=title or None, box=box.SIMPLE_HEAD if c.is_terminal else box.ASCII2, show_edge=False)
    for i, col in enumerate(t.columns):  # numbers right-aligned, text left
        if rows and all(_numeric(row[i]) for row in rows if i < len(row)):
            col.justify = "right"
    for row in rows:
        t.add_row(*row)
    with c.capture() as cap:
        c.print(t)
    return cap.get().rstrip("\n")


def result_table(result: dict[str, Any], *, stream: TextIO | None = None) -> str:
    """The iterations (rho, J, J_e, g) and the final parameters of a ``Tune`` response (as plain data)."""
    names = result["parameter_names"]
    head = ["it", *names, "J", "J_e", "g_dB", "g_next_dB", "gamma", "acc", "note"]
    rows = [
        [
            str(r["iteration"]),
            *(fmt(v) for v in r["parameters"]),
            fmt(r["cost"]),
            fmt(r["cost_e"]),
            fmt(r["g_db"]),
            fmt(r["g_next_db"]),
            fmt(r["gamma"]),
            "y" if r["accepted"] else "n",
            r["note"],
        ]
        for r in result["history"]
    ]
    rows.append(["final", *(fmt(v) for v in result["final_parameters"]), "", fmt(result["final_cost_e"])] + [""] * 5)
    return table(head, rows, stream=stream)


class ProgressBar:
    """A campaign's progress on ``stream`` (default stderr): rich's bar on a terminal, one plain line per update
    (``[#####.....] 3/10 text``) elsewhere."""

    def __init__(self, stream: TextIO | None = None, width: int = 30, label: str = "campaign") -> None:
        self.stream = stream or sys.stderr
        self.width = width
        self.label = label
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._progress: Progress | None = None
        self._task: Any = None

    def update(self, done: int, total: int, text: str) -> None:
        total = max(total, 1)
        if not self.tty:
            fill = int(self.width * min(done, total) / total)
            self.stream.write(f"[{'#' * fill}{'.' * (self.width - fill)}] {done}/{total} {text}\n")
            self.stream.flush()
            return
        if self._progress is None:
            self._progress = Progress(
                TextColumn(self.label),
                BarColumn(),
                MofNCompleteColumn(),
                TimeElapsedColumn(),
                TextColumn("{task.description}"),
                console=Console(file=self.stream),
            )
            self._progress.start()
            self._task = self._progress.add_task("", total=total)
        self._progress.update(self._task, completed=min(done, total), total=total, description=text)

    def close(self) -> None:
        if self._progress is not None:
            self._progress.stop()
            self._progress = None

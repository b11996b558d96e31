"""List the benchmarks of this folder: each one's name, what it measures and what it writes.

    .venv/bin/python -m benchmarks

Every other file here is a benchmark, run as ``.venv/bin/python benchmarks/NAME.py`` (``--help`` for its options),
and its module docstring is what is listed: the first line (a paragraph of its own) is its summary, and the paths
named after the first ``writes`` of the docstring are what it writes (none: it prints its figures only). A new
benchmark is listed without editing this file; a file here without such a docstring is an error (exit code 1).
"""

from __future__ import annotations

import argparse
import ast
import re
import sys
import textwrap
from dataclasses import dataclass
from pathlib import Path

from ift_ros.errors import IftRosError

HERE = Path(__file__).resolve().parent
WRITES = re.compile(r"\b[Ww]rites\b(.*?)(?:\.\s|$)", re.S)
"""The first ``writes`` of a docstring and the rest of its sentence (a sentence ends at a full stop and a space)."""
QUOTED = re.compile(r"``([^`]*/[^`]*)``")
BARE = re.compile(r"(?<![\w`/])([\w.-]+(?:/[\w.<>\[\]*-]+)+)")


class BenchmarkDocError(IftRosError):
    """A file of ``benchmarks/`` that does not say what it is: no module docstring, or no one-line summary."""


@dataclass(frozen=True)
class Benchmark:
    """One benchmark as its docstring describes it.

    Attributes
    ----------
    name : str
        The file's name without ``.py``.
    summary : str
        The docstring's first line.
    writes : tuple of str
        The paths it writes, from the repository's root (empty: it prints its figures only).
    """

    name: str
    summary: str
    writes: tuple[str, ...]


def writes_of(doc: str) -> tuple[str, ...]:
    """The paths a docstring says its script writes: those named after its first ``writes``, in that sentence."""
    found = WRITES.search(doc)
    if found is None:
        return ()
    sentence = found.group(1)
    paths = QUOTED.findall(sentence) or [p.rstrip(".,;:") for p in BARE.findall(sentence)]
    return tuple(dict.fromkeys(paths))


def read_benchmark(path: Path) -> Benchmark:
    """The benchmark in ``path``, from its module docstring.

    Raises
    ------
    BenchmarkDocError
        The file is no Python module, has no module docstring, or its docstring's first line is not a paragraph
        of its own.
    """
    if path.suffix != ".py":
        raise BenchmarkDocError(f"{path.name}: not a Python module (a benchmark is one, with a docstring)")
    doc = ast.get_docstring(ast.parse(path.read_text(), filename=str(path)))
    if not doc or not doc.strip():
        raise BenchmarkDocError(f"{path.name}: no module docstring (its first line is what the list shows)")
    lines = doc.splitlines()
    if len(lines) > 1 and lines[1].strip():
        raise BenchmarkDocError(
            f"{path.name}: the docstring's first line is not a summary of its own (line 2: "
            f"{lines[1].strip()[:40]!r}...)"
        )
    return Benchmark(name=path.stem, summary=lines[0].strip(), writes=writes_of(doc))


def benchmark_files(folder: Path = HERE) -> list[Path]:
    """Every file of ``folder`` that is a benchmark: all but this list and Python's caches, sorted by name."""
    return sorted(p for p in folder.iterdir() if p.name not in {"__main__.py", "__pycache__"})


def list_benchmarks(folder: Path = HERE) -> list[Benchmark]:
    """Every benchmark of ``folder``, sorted by name.

    Raises
    ------
    BenchmarkDocError
        A file of ``folder`` does not say what it is (:func:`read_benchmark`).
    """
    return [read_benchmark(p) for p in benchmark_files(folder)]


def render(found: list[Benchmark]) -> str:
    """The list as printed: per benchmark its name and summary, and below them what it writes."""
    width = max((len(b.name) for b in found), default=0) + 2
    out = []
    for b in found:
        out.append(f"{b.name:<{width}}{b.summary}")
        writes = ", ".join(b.writes) if b.writes else "nothing (prints its figures)"
        out += textwrap.wrap(f"writes: {writes}", 120, initial_indent=" " * width, subsequent_indent=" " * width)
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    """Print the list; 1 when a file of the folder does not say what it is."""
    p = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__.splitlines()[0])
    p.add_argument("--folder", type=Path, default=HERE, help="the folder to list (default: this one)")
    a = p.parse_args(argv)
    try:
        found = list_benchmarks(a.folder)
    except BenchmarkDocError as e:
        print(f"benchmarks: {e}", file=sys.stderr)
        return 1
    print(render(found))
    print(f"\n{len(found)} benchmarks; run one as .venv/bin/python benchmarks/NAME.py (--help for its options)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

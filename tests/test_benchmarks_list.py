"""``python -m benchmarks`` lists every file of ``benchmarks/``, each with its docstring's summary and what it writes.

The oracle is the folder itself (its files, read with :mod:`ast` here) and each script's code: a path the list says
a benchmark writes is named in the code outside the docstring too."""

from __future__ import annotations

import ast
import importlib.util
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[1]
FOLDER = ROOT / "benchmarks"


def _lister() -> ModuleType:
    spec = importlib.util.spec_from_file_location("benchmarks_list", FOLDER / "__main__.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclass looks its module up there
    spec.loader.exec_module(module)
    return module


def _files() -> list[Path]:
    return [p for p in FOLDER.iterdir() if p.name not in {"__main__.py", "__pycache__"}]


def _listed(stdout: str) -> dict[str, str]:
    """Name to summary, from the list's lines before its closing count (a line of its own after a blank one)."""
    table = stdout.split("\n\n")[0]
    rows = [line.split(maxsplit=1) for line in table.splitlines() if line and not line[0].isspace()]
    return {name: summary for name, summary in rows}


def test_every_file_of_the_folder_is_listed_with_its_docstring() -> None:
    run = subprocess.run(
        [sys.executable, "-m", "benchmarks"], cwd=ROOT, capture_output=True, text=True, check=False, timeout=60
    )
    assert run.returncode == 0, run.stderr
    files = _files()
    assert len(files) >= 20  # the folder holds the benchmarks at all
    listed = _listed(run.stdout)
    assert set(listed) == {p.stem for p in files}
    for p in files:
        doc = ast.get_docstring(ast.parse(p.read_text()))
        assert doc, f"{p.name} has no module docstring"
        assert listed[p.stem] == doc.splitlines()[0].strip(), p.name


def test_what_the_list_says_a_benchmark_writes_its_code_names() -> None:
    for b in _lister().list_benchmarks(FOLDER):
        source = (FOLDER / f"{b.name}.py").read_text()
        tree = ast.parse(source)
        body = tree.body[1:]  # the module without its docstring
        code = "\n".join(ast.unparse(node) for node in body)
        for path in b.writes:
            assert path.startswith(("out/", "docs/")), (b.name, path)
            if not any(c in path for c in "[]<>*"):
                assert Path(path).name in code, f"{b.name}: says it writes {path}, its code does not name it"


def test_a_new_benchmark_is_listed_and_one_without_a_docstring_fails(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The control: a new file is listed without editing the list; one without a docstring is an error."""
    lister = _lister()
    (tmp_path / "bench_new.py").write_text('"""Measure something new.\n\nWrites ``out/bench_new.json``."""\n')
    assert lister.main(["--folder", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "bench_new  Measure something new." in out
    assert "writes: out/bench_new.json" in out

    (tmp_path / "bench_bare.py").write_text("import sys\n")
    assert lister.main(["--folder", str(tmp_path)]) == 1
    assert "bench_bare.py: no module docstring" in capsys.readouterr().err

    (tmp_path / "bench_bare.py").write_text('"""Two lines\nof summary."""\n')
    assert lister.main(["--folder", str(tmp_path)]) == 1
    assert "bench_bare.py: the docstring's first line is not a summary" in capsys.readouterr().err

    (tmp_path / "bench_bare.py").unlink()
    (tmp_path / "bench.sh").write_text("#!/bin/sh\n")
    assert lister.main(["--folder", str(tmp_path)]) == 1
    assert "bench.sh: not a Python module" in capsys.readouterr().err


def test_writes_reads_the_sentence_of_the_first_writes() -> None:
    writes_of = _lister().writes_of
    assert writes_of("Prints messages/s, MB/s and writes ``out/a.json``. Reads ``docs/b.md``.") == ("out/a.json",)
    assert writes_of("Figures. Writes out/bench_sim.json.") == ("out/bench_sim.json",)
    assert writes_of("Prints a digest of each result (docs/reproducibility.md).") == ()

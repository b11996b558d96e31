"""``docs/architecture.md`` names only files that exist: every name with a file's suffix, and every ``scripts/...``,
is the end of a path in the project (a bare name anywhere in it; a path with folders under one of them; a Markdown
link beside the document in ``docs/``)."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "architecture.md"
TREES = ("ift_ros", "tests", "scripts", "benchmarks", "docgen", "docs", "msgs_spec", "share", "examples", "bags")
NAMED = re.compile(r"(?<![\w/.-])((?:[\w.-]+/)*[\w-]+\.(?:py|md|yaml|json|msg|srv|action|xml|ts|mcap)|scripts/[\w.-]+)")


def project_files() -> list[str]:
    """Every file of the project, as a path from the root with ``/`` (the venv and node_modules left out)."""
    out = [p.name for p in ROOT.iterdir() if p.is_file()]
    for tree in TREES:
        out += [p.relative_to(ROOT).as_posix() for p in (ROOT / tree).rglob("*") if "node_modules" not in p.parts]
    return out


def missing(text: str, files: list[str]) -> list[str]:
    """The names in ``text`` that end no path of ``files``."""
    ends = {f"/{f}" for f in files}
    names = dict.fromkeys(m.group(1) for m in NAMED.finditer(text))
    return [n for n in names if not any(e.endswith(f"/{n}") for e in ends) and f"docs/{n}" not in files]


def test_every_file_the_architecture_names_exists() -> None:
    text = DOC.read_text()
    assert len(NAMED.findall(text)) > 50  # the check reads the document's names at all
    assert missing(text, project_files()) == []


def test_the_check_sees_a_file_that_is_gone() -> None:
    """The control: a name that no file has, a path whose folders are wrong, a gone script; the rest is found."""
    files = project_files()
    text = "executor.py, `core/tune/plants.py`, scripts/bench_nothing, plants.py, core/model/plants.py, runtime.md"
    assert missing(text, files) == ["executor.py", "core/tune/plants.py", "scripts/bench_nothing"]

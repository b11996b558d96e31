#!/usr/bin/env python3
"""Check that the project speaks of itself in the present: no diary in its files or file names.

    .venv/bin/python scripts/check_history.py [PATH ...]

History (which work session measured what, which tracker issue asked for it, what was tried and then
disproved) belongs in ``git log``; code, comments, docs, data and file names say what is and why. Without paths,
every file git tracks or would track (``git ls-files --cached --others --exclude-standard``) is read; binary files
are skipped. Each finding is printed as ``path:line: text``; the exit code is 1 when there is one.

Not flagged: words that only look alike ("issue a request", pytest's ``scope="session"``, "an interactive
session"), and references to upstream trackers written as ``owner/repo#N`` (``eProsima/Fast-DDS#6502``).
"""

from __future__ import annotations

import re
import subprocess
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

TEXT_PATTERNS: tuple[tuple[str, re.Pattern[str]], ...] = (
    ("a numbered work session", re.compile(r"\bsessions?\s*\d+", re.I)),
    (
        "a work session as a time",
        re.compile(r"\b(?:this|that|earlier|previous|prior|last|next|in|since|from)\s+sessions?\b(?!-)", re.I),
    ),
    ("a numbered issue of this project", re.compile(r"(?<![\w/.-])issues?\s*#?\s*\d+", re.I)),
    ("a verdict on a past claim", re.compile(r"\brefut(?:ed|ation)\b", re.I)),
)
"""What reads as a diary in a file's text, each with the reason it is printed with."""

NAME_PATTERNS: tuple[tuple[str, re.Pattern[str]], ...] = (
    ("a work session in a file name", re.compile(r"session[_-]?\d|_session", re.I)),
    ("an issue number in a file name", re.compile(r"issue[_-]?\d", re.I)),
    ("a date in a file name", re.compile(r"(?<!\d)\d{4}-\d{2}-\d{2}(?!\d)")),
)
"""What reads as a diary in a file's path."""

SKIP_SUFFIXES = frozenset({".png", ".jpg", ".svg", ".mcap", ".zst", ".gz", ".whl", ".so"})


@dataclass(frozen=True)
class Finding:
    """One place that speaks of the project's history."""

    path: str
    line: int
    reason: str
    text: str

    def __str__(self) -> str:
        return f"{self.path}:{self.line}: {self.reason}: {self.text.strip()[:160]}"


def text_findings(path: str, text: str) -> list[Finding]:
    """The diary-like places of ``text`` (the content of ``path``), one per line and reason."""
    out: list[Finding] = []
    for n, line in enumerate(text.splitlines(), 1):
        for reason, pattern in TEXT_PATTERNS:
            if pattern.search(line):
                out.append(Finding(path, n, reason, line))
    return out


def name_findings(path: str) -> list[Finding]:
    """The diary-like parts of a file's path (line 0)."""
    return [Finding(path, 0, reason, path) for reason, pattern in NAME_PATTERNS if pattern.search(path)]


def project_files(root: Path) -> list[str]:
    """Every file git tracks or would track under ``root``, relative to it."""
    out = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard", "-z"],
        cwd=root,
        check=True,
        capture_output=True,
    ).stdout
    return sorted(p for p in out.decode().split("\0") if p and (root / p).is_file())


def check(root: Path, paths: Iterable[str]) -> list[Finding]:
    """Findings over ``paths`` (relative to ``root``): their names, and the text of each that is not binary."""
    found: list[Finding] = []
    for rel in paths:
        found += name_findings(rel)
        p = root / rel
        if p.suffix.lower() in SKIP_SUFFIXES:
            continue
        data = p.read_bytes()
        if b"\0" in data[:8192]:
            continue
        found += text_findings(rel, data.decode("utf-8", errors="replace"))
    return found


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    paths = args or project_files(ROOT)
    found = check(ROOT, paths)
    for f in found:
        print(f)
    if found:
        print(f"check_history: {len(found)} places speak of the project's history; say what is, in the present")
        return 1
    print(f"check_history: {len(paths)} files speak in the present")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

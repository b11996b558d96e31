"""``scripts/check_history.py``: the project's files and file names speak in the present.

The samples are written here in pieces (``"ses" + "sion"``) so that this file does not itself read as a diary."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[1]
SESSION, ISSUE, VERDICT = "ses" + "sion", "is" + "sue", "refu" + "ted"


def _load() -> ModuleType:
    spec = importlib.util.spec_from_file_location("check_history", ROOT / "scripts" / "check_history.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["check_history"] = mod
    spec.loader.exec_module(mod)
    return mod


ch = _load()

DIARY = (
    f"measured in {SESSION} 8 on a quiet machine",
    f"{SESSION.capitalize()} 9: no shared memory",
    f"earlier {SESSION}s found the cause",
    f"found this {SESSION}, after a recorder was killed",
    f"{ISSUE.capitalize()} 10's demonstration",
    f"targets ({ISSUE} 8)",
    f"Fast DDS {ISSUE} 6502 reports it",
    f"That was {VERDICT}: the same hang came back",
)
PRESENT = (
    f"the tuner may {ISSUE} a request to the stage",
    f"{ISSUE}s a warning when the FRF is stale",
    f'@pytest.fixture(scope="{SESSION}")',
    f"away from the domain that interactive {SESSION}s use",
    f"a {SESSION}-scoped fixture",
    "a deadlock inside Fast DDS (eProsima/Fast-DDS#6502)",
    "https://github.com/eProsima/Fast-DDS/issues/6502",
    "color: #333; the 2 sessions of a day are not named",
)


@pytest.mark.parametrize("line", DIARY)
def test_a_diary_line_is_found(line: str) -> None:
    found = ch.text_findings("x.md", f"first line\n{line}\n")
    assert found and all(f.line == 2 for f in found), line


@pytest.mark.parametrize("line", PRESENT)
def test_a_present_line_is_not_found(line: str) -> None:
    assert ch.text_findings("x.md", line) == [], line


@pytest.mark.parametrize(
    ("name", "flagged"),
    [
        (f"docs/bench/bench_graph_{SESSION}9_run1.json", True),
        (f"docs/bench/bench_graph_{SESSION}_8_run1.json", True),
        ("docs/bench/bench_hosts_2026-12-16_run1.json", True),
        (f"docs/{ISSUE}10_notes.md", True),
        ("docs/bench/bench_graph_loopback_run1.json", False),
        ("tests/ros/test_security.py", False),
    ],
)
def test_file_names(name: str, flagged: bool) -> None:
    assert bool(ch.name_findings(name)) is flagged


def test_a_tree_is_checked_by_name_and_text_and_binaries_are_skipped(tmp_path: Path) -> None:
    (tmp_path / "ok.md").write_text("what is, and why\n")
    (tmp_path / "bad.py").write_text(f'"""Doc."""\n# tried in {SESSION} 5\n')
    (tmp_path / f"{SESSION}7.json").write_text("{}\n")
    (tmp_path / "fig.png").write_bytes(b"\x89PNG " + f"{SESSION} 3".encode())
    (tmp_path / "blob.bin").write_bytes(b"\0" + f"{SESSION} 3".encode())
    found = ch.check(tmp_path, ["ok.md", "bad.py", f"{SESSION}7.json", "fig.png", "blob.bin"])
    assert {(f.path, f.line) for f in found} == {("bad.py", 2), (f"{SESSION}7.json", 0)}


def test_the_project_speaks_in_the_present() -> None:
    run = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "check_history.py")], cwd=ROOT, capture_output=True, text=True
    )
    assert run.returncode == 0, run.stdout + run.stderr

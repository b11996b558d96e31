#!/usr/bin/env python3
"""Mutation testing of the core that decides what is applied and what is reported (mutmut).

    .venv/bin/python scripts/mutation.py [MODULE ...] [--workers K] [--keep] [--doc docs/mutation.md]

Each module of :data:`MODULES` (the safety gate, autotune's gate and steps, the placement's design, the FRF's
rigid-body line and resonances, the modal fit, the study's true-plant judge, the cross-machine rule, precedence, the
declarations) is mutated by mutmut and judged by *its own* core tests, the files that mirror it
(``tests/core/<room>/test_<module>*.py``) and the few it names beside them; no ROS test runs. Every module runs in a
copy of the work tree of its own under ``out/mutation/<module>/``, with its own ``[tool.mutmut]`` section, so that
the repository's ``pyproject.toml`` and tree are never touched.

A mutant is *killed* when its tests fail or exceed mutmut's time bound, *survives* when they pass, and is *not
covered* when no selected test reaches its function (counted as surviving). A survivor may be argued equivalent in
:data:`EQUIVALENT_DIR` (``<module>.yaml``: the function, the mutated line, and why no test can tell it apart); the
score is ``killed / (mutants - equivalent)``. The script prints each survivor as ``path:line`` with its diff, writes
``out/mutation/results.json``, and with ``--doc`` the page ``docs/mutation.md`` (the score, the survivors, the
equivalents with their reasons). Exit code 1 when a module scores below :data:`TARGET_SCORE` or an entry of the
equivalents file matches no surviving mutant (a stale argument).

mutmut (``pip install mutmut``, in the ``dev`` extra) runs the selected tests of each mutant in a process forked
from one that has imported them, fastest first, and stops at the first failure.
"""

from __future__ import annotations

import argparse
import ast
import difflib
import json
import math
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
WORK = ROOT / "out" / "mutation"
EQUIVALENT_DIR = ROOT / "tests" / "mutation_equivalent"
TARGET_SCORE = 0.90
WALL_FILE = "wall_s.txt"
"""Where a kept run notes its wall time in seconds (``--read`` reports it)."""
MUTMUT = Path(sys.executable).with_name("mutmut")


@dataclass(frozen=True)
class Module:
    """One module under mutation and the tests that judge it."""

    name: str
    path: str
    tests: tuple[str, ...]
    """Test files or globs, relative to the repository (the mirror rule's files and any named beside them)."""

    def test_files(self) -> list[str]:
        files = sorted({str(p.relative_to(ROOT)) for pattern in self.tests for p in ROOT.glob(pattern)})
        if not files:
            raise SystemExit(f"mutation: no test file matches {self.tests} for {self.path}")
        return files


def _mirror(path: str, *extra: str) -> tuple[str, ...]:
    """The tests that mirror ``ift_ros/<...>/<stem>.py``: ``tests/<...>/test_<stem>*.py``, plus ``extra``."""
    p = Path(path)
    return (str(Path("tests", *p.parts[1:-1], f"test_{p.stem}*.py")), *extra)


MODULES: tuple[Module, ...] = (
    Module("safety", "ift_ros/core/tune/safety.py", _mirror("ift_ros/core/tune/safety.py")),
    # autotune's unit tests of its gate, its steps and its loop on a scripted rig: test_autotune.py's whole
    # campaigns (about 20 s a run on an idle machine) would be paid again by every survivor of every function
    Module("autotune", "ift_ros/core/tune/autotune.py", ("tests/core/tune/test_autotune_*.py",)),
    Module("placement", "ift_ros/core/tune/placement.py", _mirror("ift_ros/core/tune/placement.py")),
    Module("rigid_body", "ift_ros/core/identify/rigid_body.py", _mirror("ift_ros/core/identify/rigid_body.py")),
    Module("resonances", "ift_ros/core/identify/resonances.py", _mirror("ift_ros/core/identify/resonances.py")),
    Module("modal_fit", "ift_ros/core/identify/modal_fit.py", _mirror("ift_ros/core/identify/modal_fit.py")),
    Module(
        "true_sensitivity",
        "ift_ros/core/study/true_sensitivity.py",
        _mirror("ift_ros/core/study/true_sensitivity.py"),
    ),
    Module(
        "crosscheck",
        "ift_ros/core/study/crosscheck.py",
        # its python-control loop is the oracle of the simulator's and the Nyquist test's own tests
        _mirror(
            "ift_ros/core/study/crosscheck.py",
            "tests/core/emulate/test_simulate.py",
            "tests/core/identify/test_stability.py",
        ),
    ),
    Module("precedence", "ift_ros/core/tune/precedence.py", _mirror("ift_ros/core/tune/precedence.py")),
    Module(
        "declare",
        "ift_ros/core/declare.py",
        # the declarations are read and checked through the scenario's sections and the settings' own checks
        _mirror("ift_ros/core/declare.py", "tests/core/test_validation_properties.py", "tests/core/test_scenario.py"),
    ),
)
"""What decides what is applied and what is reported, each with its tests."""

SINGLE_THREADED = {
    "OPENBLAS_NUM_THREADS": "1",
    "OMP_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "NUMBA_NUM_THREADS": "1",
}

KILLED, SURVIVED, NOT_COVERED, PENDING = "killed", "survived", "not covered", "not run"
TIMEOUT_CODES = frozenset({36, 24, -24, 152, 255})
"""mutmut's exit codes of a run stopped at its time bound (SIGXCPU): counted as killed, and shown apart."""


@dataclass(frozen=True)
class Mutant:
    """One mutant's verdict and where it is."""

    name: str
    function: str
    line: int
    status: str
    timed_out: bool = False
    diff: str = ""
    mutated: str = ""
    """The mutated source lines (the diff's ``+`` lines, stripped and joined), what an equivalence names."""


@dataclass
class ModuleResult:
    """A module's mutants, its equivalents and its score."""

    name: str
    path: str
    tests: list[str]
    mutants: list[Mutant]
    equivalent: dict[str, str] = field(default_factory=dict)
    """Survivor name -> why it is equivalent."""
    seconds: float = 0.0

    def count(self, status: str) -> int:
        return sum(m.status == status for m in self.mutants)

    @property
    def score(self) -> float:
        judged = len(self.mutants) - len(self.equivalent)
        return self.count(KILLED) / judged if judged else 1.0

    def survivors(self) -> list[Mutant]:
        return [m for m in self.mutants if m.status in (SURVIVED, NOT_COVERED) and m.name not in self.equivalent]


def _status(exit_code: int | None) -> str:
    if exit_code is None:
        return PENDING
    if exit_code == 0:
        return SURVIVED
    if exit_code == 33:  # mutmut's "no tests": no selected test reaches the function
        return NOT_COVERED
    return KILLED  # the tests failed (1), or ran past mutmut's CPU bound (a negative signal number)


def _function(mutant: str, module_dotted: str) -> str:
    local = mutant.removeprefix(module_dotted + ".").rsplit("__mutmut_", 1)[0]
    # mutmut names a method x<sep>Class<sep>method, a function x_name
    return ".".join(part for part in local.removeprefix("x").split("ǁ") if part) if "ǁ" in local else local[2:]


def _functions(source: str) -> dict[str, str]:
    """Every function of mutmut's rewritten module by name (the original as ``<name>__mutmut_orig``)."""
    lines = source.splitlines()
    # by line numbers: ast.get_source_segment scans the source from its start on each call, quadratic in a
    # rewritten module of a thousand mutants
    return {
        node.name: "\n".join(lines[node.lineno - 1 : node.end_lineno])
        for node in ast.walk(ast.parse(source))
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) and "__mutmut_" in node.name
    }


def _diff(sources: dict[str, str], local: str) -> tuple[str, str]:
    """The mutant's diff against its original function, and its ``+`` lines (what an equivalence names).

    What ``mutmut show`` prints, read here from mutmut's rewritten module (``mutmut show`` costs a process each).
    """
    orig = sources.get(local.rsplit("__mutmut_", 1)[0] + "__mutmut_orig", "")
    new = sources.get(local, "")
    name = local.rsplit("__mutmut_", 1)[0]
    lines = difflib.unified_diff(
        orig.replace(name + "__mutmut_orig", name).splitlines(),
        new.replace(local, name).splitlines(),
        lineterm="",
        n=2,
    )
    diff = "\n".join(list(lines)[2:])
    plus = [ln[1:].strip() for ln in diff.splitlines() if ln.startswith("+")]
    return diff, " / ".join(plus) or "(line removed)"


def _copy_tree(dst: Path, *, fresh: bool = True) -> None:
    """The files git tracks or would track (the work tree as it is, uncommitted changes included); ``fresh=False``
    copies them over a kept run, whose mutmut state stays."""
    if fresh and dst.exists():
        shutil.rmtree(dst)
    names = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard", "-z"],
        cwd=ROOT,
        check=True,
        capture_output=True,
    ).stdout.split(b"\0")
    for raw in names:
        rel = raw.decode()
        if not rel or not (ROOT / rel).is_file():
            continue
        target = dst / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / rel, target)


def _config(module: Module, tests: Sequence[str]) -> str:
    quoted = ", ".join(json.dumps(t) for t in tests)
    return (
        "\n[tool.mutmut]\n"
        'source_paths = ["ift_ros"]\n'
        'also_copy = ["scripts", "examples", "bags", "msgs_spec", "docs", "README.md"]\n'
        f"only_mutate = [{json.dumps(module.path)}]\n"
        f"pytest_add_cli_args_test_selection = [{quoted}]\n"
        'pytest_add_cli_args = ["-p", "no:cacheprovider", "-q", "--timeout=0"]\n'
        # the wording of a message is not mutated (case, "XX" wrapping): a reason is pinned through the values and
        # names it carries, which every other mutation type reaches
        'disable_mutation_types = ["string.lower", "string.upper", "string.wrap"]\n'
        "timeout_constant = 5.0\n"
    )


def run_module(module: Module, *, workers: int, read_only: bool = False, update: bool = False) -> ModuleResult:
    """Mutate ``module`` in a copy of the tree and read every mutant's verdict.

    ``read_only``: read the verdicts of the run kept in ``out/mutation/<module>/``. ``update``: bring the kept
    run's copy up to the work tree and let mutmut re-test what the changes reach (the survivors a new test file may
    kill, every mutant of a function an edited test or an edited source covers); the wall time adds up.
    """
    tests = module.test_files()
    where = WORK / module.name
    wall = where / WALL_FILE
    before = float(wall.read_text()) if wall.exists() else math.nan
    if read_only:
        return _read(module, tests, where, seconds=before)
    if update and not (where / "mutants").exists():
        raise SystemExit(f"mutation: no kept run of {module.name} to update in {where}")
    _copy_tree(where, fresh=not update)
    with (where / "pyproject.toml").open("a", encoding="utf-8") as f:
        f.write(_config(module, tests))
    # mutmut forks each mutant's run from a process that has run tests: a BLAS thread pool (or pytest-timeout's
    # timer thread) alive at the fork can leave the child waiting on a lock forever, which would read as a timeout
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"} | SINGLE_THREADED
    t0 = time.perf_counter()
    log = where / "mutmut.log"
    with log.open("w", encoding="utf-8") as out:
        code = subprocess.run(
            [str(MUTMUT), "run", "--max-children", str(workers)], cwd=where, env=env, stdout=out, stderr=out
        ).returncode
    seconds = time.perf_counter() - t0 + (before if update else 0.0)
    (where / WALL_FILE).write_text(f"{seconds:.1f}\n", encoding="utf-8")
    if code != 0:
        tail = log.read_text(encoding="utf-8", errors="replace")[-3000:]
        raise SystemExit(f"mutation: mutmut failed on {module.path} (exit {code}); the end of {log}:\n{tail}")
    return _read(module, tests, where, seconds=seconds)


def _read(module: Module, tests: list[str], where: Path, *, seconds: float) -> ModuleResult:
    meta_path = where / "mutants" / (module.path + ".meta")
    if not meta_path.exists():
        raise SystemExit(f"mutation: no mutmut results for {module.path} in {where}")
    meta = json.loads(meta_path.read_text(encoding="utf-8"))
    dotted = module.path.removesuffix(".py").replace("/", ".")
    sources = _functions((where / "mutants" / module.path).read_text(encoding="utf-8"))
    mutants = []
    for name, exit_code in meta["exit_code_by_key"].items():
        status = _status(exit_code)
        span = meta["source_span_by_key"].get(name, [0])
        diff = mutated = ""
        if status in (SURVIVED, NOT_COVERED):
            diff, mutated = _diff(sources, name.removeprefix(dotted + "."))
        timed_out = exit_code in TIMEOUT_CODES
        mutants.append(Mutant(name, _function(name, dotted), int(span[0]), status, timed_out, diff, mutated))
    mutants.sort(key=lambda m: (m.line, m.name))
    return ModuleResult(module.name, module.path, tests, mutants, seconds=seconds)


def load_equivalents(module: str, where: Path = EQUIVALENT_DIR) -> list[dict[str, str]]:
    """The arguments for equivalence of ``module``'s survivors: a list of ``{function, mutated, why}``."""
    path = where / f"{module}.yaml"
    if not path.exists():
        return []
    data = yaml.safe_load(path.read_text(encoding="utf-8")) or []
    for i, entry in enumerate(data):
        missing = {"function", "mutated", "why"} - set(entry)
        if missing:
            raise SystemExit(f"mutation: {path.name} entry {i} lacks {sorted(missing)}")
    return list(data)


def apply_equivalents(result: ModuleResult, entries: Sequence[dict[str, str]]) -> list[dict[str, str]]:
    """Mark the survivors that an entry argues equivalent; returns the entries that match none (stale)."""
    stale = []
    for entry in entries:
        hits = [
            m
            for m in result.mutants
            if m.status in (SURVIVED, NOT_COVERED)
            and m.function == entry["function"]
            and m.mutated == str(entry["mutated"]).strip()
        ]
        for m in hits:
            result.equivalent[m.name] = entry["why"]
        if not hits:
            stale.append(entry | {"module": result.name})
    return stale


def _table(results: Sequence[ModuleResult]) -> list[str]:
    rows = [
        "| module | mutants | killed | of them timeouts | survived | not covered | not run | equivalent | score | tests"
        " | wall |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- | ---: |",
    ]
    total = [0, 0, 0, 0, 0, 0, 0]
    for r in results:
        survived = sum(m.status == SURVIVED and m.name not in r.equivalent for m in r.mutants)
        uncovered = sum(m.status == NOT_COVERED and m.name not in r.equivalent for m in r.mutants)
        timeouts = sum(m.timed_out for m in r.mutants)
        counts = [len(r.mutants), r.count(KILLED), timeouts, survived, uncovered, r.count(PENDING), len(r.equivalent)]
        total = [a + b for a, b in zip(total, counts, strict=True)]
        tests = ", ".join(f"`{Path(t).name}`" for t in r.tests)
        wall = "—" if math.isnan(r.seconds) else f"{r.seconds:.0f} s"  # a kept run whose script was stopped
        rows.append(f"| `{r.path}` | {' | '.join(map(str, counts))} | {100 * r.score:.1f} % | {tests} | {wall} |")
    judged = total[0] - total[6]
    score = total[1] / judged if judged else 1.0
    rows.append(f"| **all** | {' | '.join(map(str, total))} | **{100 * score:.1f} %** | | |")
    return rows


def write_doc(results: Sequence[ModuleResult], path: Path, command: str) -> None:
    lines = [
        "# Mutation testing of the deciding core",
        "",
        "Generated by `scripts/mutation.py` (mutmut); do not edit by hand. Each module is mutated by mutmut and",
        "judged by its own core tests only (the files that mirror it); no ROS test runs. A mutant is killed when a",
        "test fails or runs past mutmut's time bound; a survivor is either listed below to be killed or argued",
        "equivalent in `tests/mutation_equivalent/<module>.yaml` (one line of reason each). Score = killed /",
        f"(mutants - equivalent); the target is {100 * TARGET_SCORE:.0f} % for every module. A mutant that ran past",
        "mutmut's time bound counts as killed; the timeout column says how many did; a mutant not run counts as",
        "surviving. The wall time is mutmut's, added up over the runs of a module that `--update` brought up to the",
        "tree.",
        "",
        f"Written by `{command}` on this project's 2-core machine (`--read`: from the runs kept by `--keep` and",
        "brought up to the tree by `--update`).",
        "",
        *_table(results),
        "",
    ]
    for r in results:
        survivors = r.survivors()
        lines += [f"## `{r.path}`", ""]
        if survivors:
            lines += [f"Surviving ({len(survivors)}):", ""]
            for m in survivors:
                lines.append(f"- `{r.path}:{m.line}` in `{m.function}` ({m.status}): `{m.mutated}`")
            lines.append("")
        if r.equivalent:
            lines += [f"Equivalent ({len(r.equivalent)}):", ""]
            by_name = {m.name: m for m in r.mutants}
            for name, why in sorted(r.equivalent.items(), key=lambda kv: by_name[kv[0]].line):
                m = by_name[name]
                lines.append(f"- `{r.path}:{m.line}` in `{m.function}`: `{m.mutated}`: {why}")
            lines.append("")
        if not survivors and not r.equivalent:
            lines += ["Every mutant killed.", ""]
    path.write_text("\n".join(lines), encoding="utf-8")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    parser.add_argument("modules", nargs="*", metavar="MODULE", help=f"of {[m.name for m in MODULES]} (all)")
    parser.add_argument("--workers", type=int, default=max(1, os.cpu_count() or 1), help="mutants at once")
    parser.add_argument("--doc", type=Path, default=None, help="write the page (docs/mutation.md)")
    parser.add_argument("--keep", action="store_true", help="keep out/mutation/<module>/ (mutmut's own state)")
    parser.add_argument("--read", action="store_true", help="only read the kept runs' verdicts (after --keep)")
    parser.add_argument("--update", action="store_true", help="re-test a kept run where the tree changed (keeps it)")
    args = parser.parse_args(argv)
    known = {m.name: m for m in MODULES}
    unknown = [n for n in args.modules if n not in known]
    if unknown:
        parser.error(f"unknown module(s) {unknown}; known: {sorted(known)}")
    if not MUTMUT.exists():
        parser.error(f"{MUTMUT} not found: install the dev extra (scripts/setup)")
    chosen = [known[n] for n in args.modules] if args.modules else list(MODULES)
    results, stale = [], []
    for module in chosen:
        print(f"== {module.path} ({', '.join(module.test_files())})", flush=True)
        r = run_module(module, workers=args.workers, read_only=args.read, update=args.update)
        stale += apply_equivalents(r, load_equivalents(module.name))
        results.append(r)
        print(f"   {len(r.mutants)} mutants, {r.count(KILLED)} killed, score {100 * r.score:.1f} %, {r.seconds:.0f} s")
        for m in r.survivors():
            print(f"   {r.path}:{m.line} {m.function} ({m.status}): {m.mutated}")
        if not (args.keep or args.read or args.update):
            shutil.rmtree(WORK / module.name, ignore_errors=True)
    WORK.mkdir(parents=True, exist_ok=True)
    (WORK / "results.json").write_text(
        json.dumps([asdict(r) | {"score": r.score} for r in results], indent=1), encoding="utf-8"
    )
    print("\n".join(_table(results)))
    if args.doc is not None:
        command = " ".join(["python scripts/mutation.py", *(sys.argv[1:] if argv is None else argv)])
        write_doc(results, args.doc, command)
    for entry in stale:
        print(f"mutation: stale equivalence (no surviving mutant matches): {entry}", file=sys.stderr)
    low = [r for r in results if r.score < TARGET_SCORE]
    for r in low:
        print(f"mutation: {r.path} scores {100 * r.score:.1f} % < {100 * TARGET_SCORE:.0f} %", file=sys.stderr)
    return 1 if low or stale else 0


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/env python3
"""How the graph comes through a start-up race and a hung node, measured over repeated tries.

``.venv/bin/python benchmarks/bench_recovery.py [--tries 20] [--domain-id N]
[--only launch-then-tune|stopped-controller] [--no-doc]``: every graph on the one domain ``N`` (default:
``ROS_DOMAIN_ID``), one after the other.

* ``launch-then-tune``: ``scripts/launch.py --scenario mass_damper`` started, and at once (not waiting for its ready
  line) ``ift-ros tune --mode feedforward --iterations 2``; per try the client's exit code and state, whether it
  found the stage not active yet and waited for it, and the wall time from the launch to the result.
* ``stopped-controller``: the same graph with ``--restart controller`` and the supervisor's defaults; the
  controller stopped with SIGSTOP at idle (in turn right after the graph is ready, and after a one-iteration
  campaign); per try the time from the stop to the launcher's ``is hung`` line, to its
  ``restarted`` line and to the new controller's first line, then whether a campaign (feedforward, 2 iterations)
  succeeds.

Writes ``out/bench_recovery.json`` and, unless ``--no-doc`` or ``--only``, the measured block of
``docs/supervision.md`` (between its ``bench_recovery`` markers).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ift_ros.testing.domains import domain_is_busy, isolate_process, lock_domain, own_domain_id
from ift_ros.testing.graphs import LaunchedGraph, cli_tune, pid_alive

ROOT = Path(__file__).resolve().parents[1]
DOMAIN = int(os.environ.get("ROS_DOMAIN_ID", "0") or 0)
"""The environment's domain, read before the test environment is set (it sets its own)."""


DOC = ROOT / "docs" / "supervision.md"
BEGIN, END = "<!-- bench_recovery: begin -->", "<!-- bench_recovery: end -->"
WAITED = "waiting for it to be active"
"""What ``ift-ros tune`` logs when it finds the stage not active yet."""


def free_domain(domain: int, timeout_s: float = 30.0) -> int:
    """``domain``, once no participant shows on it (the last try's graph gone); its lock is taken, so that no test
    process of this machine picks it meanwhile.

    Raises
    ------
    RuntimeError
        If another process holds its lock, or a graph stays on it for ``timeout_s``.
    """
    if not lock_domain(domain):
        raise RuntimeError(f"domain {domain}: a test process of this machine holds it")
    deadline = time.monotonic() + timeout_s
    while domain_is_busy(domain):
        if time.monotonic() > deadline:
            raise RuntimeError(f"domain {domain}: another graph runs on it")
    return domain


def launch_then_tune(tmp: Path, domain: int) -> dict[str, Any]:
    domain = free_domain(domain)
    t0 = time.monotonic()
    g = LaunchedGraph(domain, "--scenario", "mass_damper", wait_ready=False)
    try:
        code, res, out = cli_tune(domain, "--mode", "feedforward", "--iterations", "2", "--wait", "60", tmp=tmp)
        wall = time.monotonic() - t0
        g.wait_ready()
    finally:
        g.stop()
    return {
        "code": code,
        "state": res.get("state", ""),
        "waited": WAITED in out,
        "refused": "not active" in out,
        "wall_s": wall,
        "ready_s": g.time_to_ready_s,
        "message": res.get("message", out[-300:]),
    }


def stopped_controller(tmp: Path, domain: int, after_campaign: bool) -> dict[str, Any]:
    domain = free_domain(domain)
    g = LaunchedGraph(domain, "--scenario", "mass_damper", "--restart", "controller")
    out: dict[str, Any] = {"found_s": None, "restarted_s": None, "up_s": None, "line": "", "code": None}
    out["after_campaign"] = after_campaign
    try:
        if after_campaign:  # idle after a campaign: the supervisor has heard the controller beat
            code, _, text = cli_tune(domain, "--mode", "feedforward", "--iterations", "1", tmp=tmp)
            if code != 0:
                raise AssertionError(f"the campaign before the stop failed: {text[-500:]}")
        victim = g.node_pids["controller"]
        mark = len(g.lines)
        t0 = time.monotonic()
        os.kill(victim, signal.SIGSTOP)
        found = g.wait_for_line("/controller is hung:", 30.0, after=mark)
        if found:
            out["found_s"], out["line"] = g.times[g.lines.index(found)] - t0, found
        restarted = g.wait_for_line("[launch] controller died (exit -9); restarted (pid", 15.0, after=mark)
        if restarted:
            out["restarted_s"] = g.times[g.lines.index(restarted)] - t0
            up = g.wait_for_line("[controller]", 30.0, after=g.lines.index(restarted))
            out["up_s"] = g.times[g.lines.index(up)] - t0 if up else None
        out["old_gone"] = not pid_alive(victim)
        out["others"] = [line for line in g.lines[mark:] if "is deaf" in line or "is busy" in line]
        code, res, text = cli_tune(domain, "--mode", "feedforward", "--iterations", "2", tmp=tmp)
        out.update(code=code, state=res.get("state", ""), message=res.get("message", text[-300:]))
        if pid_alive(victim):  # not restarted: let it go, so that the launcher can stop it
            os.kill(victim, signal.SIGCONT)
    finally:
        g.stop()
    return out


def _range(values: list[float]) -> str:
    return f"{min(values):.2f}-{max(values):.2f} s" if values else "-"


def doc_block(results: dict[str, list[dict[str, Any]]]) -> str:
    lines = [
        BEGIN,
        "",
        f"Written by `benchmarks/bench_recovery.py` on {time.strftime('%Y-%m-%d')} ({os.cpu_count()} CPUs).",
        "",
    ]
    runs = results.get("launch-then-tune", [])
    if runs:
        ok = [r for r in runs if r.get("code") == 0 and r.get("state") == "done"]
        waited = [r for r in runs if r.get("waited")]
        lines += [
            "| launch, then `ift-ros tune` at once | tries | campaign done | the client waited for the stage | "
            "from the launch to the result |",
            "|---|---|---|---|---|",
            f"| `launch.py --scenario mass_damper &`, `ift-ros tune --mode feedforward --iterations 2` | {len(runs)} | "
            f"{len(ok)} | {len(waited)} | {_range([r['wall_s'] for r in runs if 'wall_s' in r])} |",
            "",
        ]
    runs = results.get("stopped-controller", [])
    if runs:
        found = [r["found_s"] for r in runs if r.get("found_s") is not None]
        restarted = [r["restarted_s"] for r in runs if r.get("restarted_s") is not None]
        up = [r["up_s"] for r in runs if r.get("up_s") is not None]
        ok = [r for r in runs if r.get("code") == 0 and r.get("state") == "done"]
        other = sum(len(r.get("others", [])) for r in runs)
        first = next((r["line"] for r in runs if r.get("line") and not r.get("after_campaign")), "")
        heard = next((r["line"] for r in runs if r.get("line") and r.get("after_campaign")), "")
        lines += [
            "| controller stopped (SIGSTOP) at idle, default bounds | tries | found hung | restarted | new controller "
            "up | next campaign done | other verdicts |",
            "|---|---|---|---|---|---|---|",
            f"| `launch.py --scenario mass_damper --restart controller` | {len(runs)} | "
            f"{len(found)}: {_range(found)} | "
            f"{len(restarted)}: {_range(restarted)} | {_range(up)} | {len(ok)} | {other} |",
            "",
            "Every other try stops the controller right after the graph is ready (before the supervisor heard it "
            "beat), the others at idle after a one-iteration campaign. The verdict lines (first try of each):",
            "",
            f"- right after ready: `{first}`",
            f"- after a campaign: `{heard}`",
            "",
        ]
    return "\n".join([*lines, END])


def write_doc(block: str) -> None:
    text = DOC.read_text()
    if BEGIN in text and END in text:
        head, rest = text.split(BEGIN, 1)
        text = head + block + rest.split(END, 1)[1]
    else:
        text = text.rstrip("\n") + "\n\n" + block + "\n"
    DOC.write_text(text)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tries", type=int, default=20)
    p.add_argument(
        "--domain-id",
        type=int,
        default=DOMAIN,
        help="the graphs' ROS_DOMAIN_ID, one at a time (default: the environment's); refused while another graph "
        "is on it",
    )
    p.add_argument("--only", choices=("launch-then-tune", "stopped-controller"))
    p.add_argument("--no-doc", action="store_true", help="do not write docs/supervision.md")
    p.add_argument("--out", type=Path, default=ROOT / "out" / "bench_recovery.json")
    a = p.parse_args(argv)
    if a.tries < 1:
        print("bench_recovery: --tries must be >= 1", file=sys.stderr)
        return 2
    isolate_process(own_domain_id())  # the test environment: LOCALHOST, ament prefix
    measures: dict[str, Callable[[Path, int, int], dict[str, Any]]] = {
        "launch-then-tune": lambda tmp, domain, _i: launch_then_tune(tmp, domain),
        # right after the graph is ready (before the supervisor heard it beat) and idle after a campaign, in turn
        "stopped-controller": lambda tmp, domain, i: stopped_controller(tmp, domain, after_campaign=i % 2 == 0),
    }
    results: dict[str, list[dict[str, Any]]] = {}
    with tempfile.TemporaryDirectory(prefix="ift_ros_bench_recovery_") as tmp:
        for name, measure in measures.items():
            if a.only and name != a.only:
                continue
            results[name] = []
            for i in range(1, a.tries + 1):
                try:
                    r = measure(Path(tmp), a.domain_id, i)
                except (AssertionError, subprocess.TimeoutExpired) as exc:  # a failed try, counted as one
                    r = {"error": str(exc)[-2000:]}
                results[name].append(r)
                shown = {k: (round(v, 2) if isinstance(v, float) else v) for k, v in r.items() if k != "message"}
                print(f"{name} {i}/{a.tries}: {shown}", flush=True)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(results, indent=1) + "\n")
    block = doc_block(results)
    print(block)
    if not a.no_doc and not a.only:  # the block holds both measures
        write_doc(block)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

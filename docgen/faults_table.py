#!/usr/bin/env python3
"""Write docs/faults.md: what was tried (bad inputs, interlocks, failing nodes, a soak) and what happened, measured.

``.venv/bin/python docgen/faults_table.py [--faults out/faults.json] [--soak out/soak.json] [--out docs/faults.md]``

* Bad inputs and interlocks are run here, on an in-process graph (stage, controller, orchestrator, tuner, recorder):
  every row of the tables in ``tests/ros/test_bad_input.py``, the answer and how long it took.
* Failing nodes come from the fault tests' own observations: run
  ``IFT_ROS_FAULTS_OUT=out/faults.json .venv/bin/python -m pytest tests/ros/test_faults.py`` first.
* The soak numbers come from ``benchmarks/soak.py`` (``out/soak.json``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from ift_ros.testing.domains import fresh_domain_id, isolate_process, own_domain_id
from ift_ros.testing.graphs import concurrent_tunes, full_graph, set_param, set_params

ROOT = Path(__file__).resolve().parents[1]


def cell(text: str, limit: int = 220) -> str:
    t = " ".join(str(text).split()).replace("|", "\\|")
    return t if len(t) <= limit else t[: limit - 1] + "…"


def fmt_value(v: Any) -> str:
    if isinstance(v, list) and len(v) > 4:
        finite = all(isinstance(x, float) and math.isfinite(x) for x in v)
        return f"[{len(v)} values{'' if finite else ', non-finite'}]"
    if isinstance(v, str) and len(v) > 20:
        return repr(v[:8] + "...") + f" ({len(v)} chars)"
    return repr(v)


def bad_inputs(graph: Any) -> tuple[list[str], list[str]]:
    from ift_ros.testing.bad_input import PARAM_CASES, SERVICE_CASES, parameter, request

    services = []
    for case_id, srv, name, fields, _ in SERVICE_CASES:
        t = time.perf_counter()
        resp = graph.call(srv, name, request(srv, fields), 30.0)
        ms = 1e3 * (time.perf_counter() - t)
        req = ", ".join(f"{k}={fmt_value(v)}" for k, v in fields.items()) or "(empty)"
        services.append(
            f"| `{case_id}` | `{name}` {cell(req, 80)} | success={resp.success}: {cell(resp.message)} | {ms:.0f} |"
        )
    params = []
    from rcl_interfaces.srv import SetParametersAtomically

    for case_id, node, values, _ in PARAM_CASES:
        t = time.perf_counter()
        if len(values) == 1:
            results = set_params(graph, node, **values)
        else:
            req = SetParametersAtomically.Request(
                parameters=[parameter(k, v).to_parameter_msg() for k, v in values.items()]
            )
            results = [graph.call(SetParametersAtomically, f"{node}/set_parameters_atomically", req).result]
        ms = 1e3 * (time.perf_counter() - t)
        what = ", ".join(f"{k}={fmt_value(v)}" for k, v in values.items())
        answer = "; ".join(f"successful={r.successful}: {r.reason}" for r in results)
        params.append(f"| `{case_id}` | `/{node}` {cell(what, 80)} | {cell(answer)} | {ms:.0f} |")
    return services, params


def concurrency(graph: Any) -> str:
    answers = concurrent_tunes(graph, 5)
    ok = [(t, r) for t, r in answers if r.success]
    busy = [(t, r) for t, r in answers if not r.success]
    return (
        f"| 5 `/tuner/tune` requests at once (feedforward x3) | {len(ok)} ran (answered after {ok[0][0]:.2f} s), "
        f"{len(busy)} answered busy after {max(t for t, _ in busy) * 1e3:.0f} ms at most: "
        f"{cell(busy[0][1].message, 120)} | `test_concurrent_tune_requests_exactly_one_runs` |"
        if ok and busy
        else f"| 5 concurrent tune requests | unexpected: {[r.success for _, r in answers]} | |"
    )


def interlocks(graph: Any) -> list[str]:
    from ift_ros_msgs.srv import ResetStage, RunExperiment, Tune

    from ift_ros.core.emulate.trace import TRACE_SIGNALS
    from ift_ros.ros import convert
    from ift_ros.ros.tools.client import tune_request

    rows = []

    def run(eid: int, **fields: Any) -> tuple[Any, float]:
        t = time.perf_counter()
        resp = graph.call(RunExperiment, "stage/run_experiment", RunExperiment.Request(experiment_id=eid, **fields))
        return resp, 1e3 * (time.perf_counter() - t)

    def reset() -> str:
        return str(graph.call(ResetStage, "stage/reset", ResetStage.Request()).message)

    e_lim, f_lim = "interlocks.following_error_limit_m", "interlocks.force_limit_n"
    for limit, value, machine in ((e_lim, 1e-9, 1e-3), (f_lim, 1.0, 2e4)):
        assert set_param(graph, "stage", limit, value).successful
        resp, ms = run(901)
        n = len(resp.trace.t_s)
        finite = all(np.all(np.isfinite(convert.from_array(getattr(resp.trace, s)))) for s in TRACE_SIGNALS)
        rows.append(
            f"| `{limit}` tightened to {value:g}, nominal experiment on `/stage/run_experiment` | "
            f"{cell(resp.message)} (the trace: {n} of 5251 samples, all finite: {finite}) | {ms:.0f} |"
        )
        assert set_param(graph, "stage", limit, machine).successful
        resp, ms = run(902)
        rows.append(f"| next experiment, without a reset | {cell(resp.message)} | {ms:.0f} |")
        rows.append(f"| `/stage/reset` | {cell(reset())} | |")
    u = np.zeros(5251)
    u[100] = 1e308
    resp, ms = run(903, u_aux_m=convert.to_array(u))
    sig = [convert.from_array(getattr(resp.trace, s)) for s in TRACE_SIGNALS]
    rows.append(
        f"| `u_aux_m` spike 1e308 at sample 100 (the feedback force overflows) | {cell(resp.message)} (trace "
        f"{len(sig[0])} samples, all finite: {all(np.all(np.isfinite(x)) for x in sig)}) | {ms:.0f} |"
    )
    rows.append(f"| `/stage/reset` | {cell(reset())} | |")
    assert set_param(graph, "stage", e_lim, 1e-9).successful
    t = time.perf_counter()
    resp = graph.call(Tune, "tuner/tune", tune_request(mode="feedforward", iterations=3), 120.0)
    ms = 1e3 * (time.perf_counter() - t)
    answer = f"success={resp.success}: {cell(resp.message)}"
    rows.append(f"| a feedforward campaign while the limit is 1e-9 m | {answer} | {ms:.0f} |")
    assert set_param(graph, "stage", e_lim, 1e-3).successful
    reset()
    return rows


def gate(graph: Any) -> list[str]:
    rows = []
    for kp in (1.4e7, 5e7):
        t = time.perf_counter()
        r = set_param(graph, "controller", "kp", kp)
        ms = 1e3 * (time.perf_counter() - t)
        rows.append(f"| `ros2 param set /controller kp {kp:g}` (FRF measured) | {cell(r.reason, 300)} | {ms:.0f} |")
    return rows


def faults(path: Path) -> list[str]:
    """One row per kind of fault: how often it was tried, the range of the times measured, the first answer."""
    if not path.is_file():
        return ["| (no observations: run the fault tests with `IFT_ROS_FAULTS_OUT`) | | | | |"]
    tried = {
        "stage": "stage SIGKILLed during a 10-iteration campaign (real-time pacing)",
        "orchestrator": "orchestrator SIGKILLed during a campaign",
        "tuner": "tuner SIGKILLed during a campaign (`ift-ros tune` waiting on the /tuner/campaign action)",
        "tuner (bag)": "... the bag the dead tuner had open",
        "recorder": "recorder SIGKILLed 1 s into a campaign",
        "recorder (bag)": "... the partial bag",
        "stage (campaign during its restart)": "stage SIGKILLed, a campaign asked for at once (during the restart)",
        "orchestrator (campaign during its restart)": "orchestrator SIGKILLed, a campaign asked for at once",
    }
    seen = _records(path, "")
    rows = []
    for v, runs in seen.items():
        answered = _span([r["answered_s"] for r in runs])
        up = _span([r["restarted_s"] for r in runs])
        rows.append(f"| {tried.get(v, v)} | {len(runs)} | {answered} | {up} | {cell(runs[0]['message'], 400)} |")
    return rows


def _records(path: Path, kind: str) -> dict[str, list[dict[str, Any]]]:
    """The observations of ``kind`` ("": the SIGKILLs of test_faults.py, "deaf": test_deaf.py) by what was tried."""
    seen: dict[str, list[dict[str, Any]]] = {}
    for line in path.read_text().splitlines():
        r = json.loads(line)
        if r.get("kind", "") == kind:
            seen.setdefault(r["victim"], []).append(r)
    return seen


def _span(values: list[float]) -> str:
    values = [v for v in values if math.isfinite(v)]
    if not values:
        return "-"
    lo, hi = min(values), max(values)
    return f"{lo:.2f} s" if abs(hi - lo) < 0.005 else f"{lo:.2f}-{hi:.2f} s"


def deaf(path: Path) -> list[str]:
    """One row per deaf node (idle, mid-campaign) and per busy case: runs, when it was found, when it was up."""
    if not path.is_file():
        return ["| (no observations: run the deaf-node tests with `IFT_ROS_FAULTS_OUT`) | | | | |"]
    rows = []
    for v, runs in _records(path, "deaf").items():
        found, up = _span([r["found_s"] for r in runs]), _span([r["restarted_s"] for r in runs])
        rows.append(f"| {v} | {len(runs)} | {found} | {up} | {cell(runs[0]['message'], 400)} |")
    return rows or ["| (no observations: run the deaf-node tests with `IFT_ROS_FAULTS_OUT`) | | | | |"]


def soak(path: Path) -> list[str]:
    if not path.is_file():
        return ["(no soak result: run `benchmarks/soak.py`)"]
    r = json.loads(path.read_text())
    lines = [
        f"`benchmarks/soak.py`: {r['campaigns_run']}/{r['campaigns_requested']} consecutive campaigns ({r['mode']} x"
        f"{r['iterations']} on `{r['scenario']}`) in {r['wall_s']:.1f} s, {len(r['failures'])} failures, dead nodes: "
        f"{r['dead_nodes'] or 'none'}; per campaign min/median/max {r['campaign_s']['min']:.2f}/"
        f"{r['campaign_s']['median']:.2f}/{r['campaign_s']['max']:.2f} s.",
        "",
        "| node | RSS after campaign 1 (MiB) | after the last (MiB) | growth |",
        "|---|---|---|---|",
    ]
    for n, before in r["rss_kib_after_first"].items():
        after = r["rss_kib_after_last"][n]
        lines.append(f"| {n} | {before / 1024:.1f} | {after / 1024:.1f} | {100 * r['rss_growth'][n]:+.1f} % |")
    return lines


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="faults_table.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--faults", default="out/faults.json")
    p.add_argument("--soak", default="out/soak.json")
    p.add_argument("--out", default="docs/faults.md")
    p.add_argument("--domain-id", type=int, default=0, help="default: a free test domain")
    a = p.parse_args(argv)
    isolate_process(own_domain_id())  # the test environment: LOCALHOST, ament prefix
    from ift_ros_msgs.srv import IdentifyFrf

    domain = a.domain_id or fresh_domain_id()
    with tempfile.TemporaryDirectory(prefix="ift_ros_faults_") as tmp:
        (Path(tmp) / "taken").mkdir()
        (Path(tmp) / "taken" / "x").write_text("occupied")
        g = full_graph(domain, Path(tmp), {"controller_timeout_s": 0.5})
        try:
            resp = g.call(IdentifyFrf, "orchestrator/identify_frf", IdentifyFrf.Request(experiment_id=1), 60.0)
            assert resp.success, resp.message
            time.sleep(0.5)  # the controller's gate receives the FRF
            services, params = bad_inputs(g)
            gate_rows = gate(g)
            lock_rows = interlocks(g)
            conc = concurrency(g)
        finally:
            g.close()
    doc = f"""# Faults and bad input: what was tried, what happened

Generated by `docgen/faults_table.py` on {time.strftime("%Y-%m-%d")} ({os.cpu_count()} CPUs); every answer below
is the graph's own, every time measured (ms: request to answer, at the caller). The tests that assert these
outcomes are named in the text; the tables are their rows.

## Failing nodes (`tests/ros/test_faults.py`)

Graph launched one process per node (`scripts/launch.py --restart stage --restart orchestrator --restart tuner`,
the recorder restarts by default), `timeout_s` 15 s on the tuner and orchestrator; each node SIGKILLed in turn
during a running campaign, or right before a campaign is asked for. "Answered" is from the kill to the end of the
`ift-ros tune` client process; "up" is from the kill to the restarted node's start-up line; ranges over the runs
(`scripts/stress` repeats the tests, with busy loops hogging cores). The tests assert that after every kill the next
campaign succeeds without restarting the other nodes (their pids unchanged) and that the controller runs the last
accepted parameters; the ranges include the runs whose test failed (a run's figures are written before its
assertions).

| what was tried | runs | answered | restarted node up | what happened (first run) |
|---|---|---|---|---|
{chr(10).join(faults(Path(a.faults)))}

## Deaf nodes (`tests/ros/test_deaf.py`)

Graph launched one process per node with every node restarted (`--restart` each), `--deaf-after 3 --probe-period
0.5` (the defaults are 10 s and 1 s), `timeout_s` 30 s on the tuner and orchestrator, and the test switch
`IFT_ROS_TEST_DEAF_SIGNAL=1`: `kill -USR2` makes a node's executor take no more requests while its heartbeats go
on, as after the Fast DDS deadlock (docs/fastdds_deadlock.md). Each node made deaf idle, and one iteration into a
20-iteration paced feedforward campaign. "Found" is from the switch to the launcher's `is deaf` line; "up" from the
switch to the restarted node's start-up line. The tests assert the bound, the state named, the threads' stacks in
the log, the others' pids unchanged, the campaign's designed outcome (stage, orchestrator: it stops naming the node;
tuner: `ift-ros tune` exits 2 naming it; recorder: the campaign completes, its bag left for repair; controller: the
campaign completes over the restart, the controller back with the set it last applied), the controller running the
last completed iteration's set, the supervisor's event in the bag, and the next campaign.

| what was tried | runs | found deaf | restarted node up | what happened (first run) |
|---|---|---|---|---|
{chr(10).join(deaf(Path(a.faults)))}

## Safety gate (`tests/ros/nodes/test_safety_gate.py`)

| what was tried | answer | ms |
|---|---|---|
{chr(10).join(gate_rows)}

## Interlocks (`tests/ros/nodes/test_interlocks.py`)

| what was tried | answer | ms |
|---|---|---|
{chr(10).join(lock_rows)}

## Concurrent requests (`tests/ros/test_bad_input.py`)

| what was tried | what happened | test |
|---|---|---|
{conc}

## Bad service requests (`tests/ros/test_bad_input.py::test_bad_request_is_refused_and_changes_nothing`)

After each row the test checks that the graph's state is unchanged (every node's parameters, controller version
and FRF, stage fault state and experiment count, tuner experiment ids, recorder idle, no bag written) and that
every node still answers.

| row | request | answer | ms |
|---|---|---|---|
{chr(10).join(services)}

## Bad parameters (`tests/ros/test_bad_input.py::test_bad_parameter_is_refused_and_changes_nothing`)

Out-of-range and wrong-type values are refused by rclpy from the parameter descriptors (its wording); the rest by
the nodes' own checks (the core's wording for the controller).

| row | set | answer | ms |
|---|---|---|---|
{chr(10).join(params)}

## Scenario files (`test_a_bad_scenario_file_is_refused_at_start`, `..._exits_2_saying_why`)

An unknown file, text that is not YAML, a list instead of a mapping, a `!!python/object/apply:os.system` tag and
an unknown key are each refused by all four scenario-reading nodes with a `ScenarioError` naming the file (the
tag runs nothing); a node process exits with code 2 and one `cannot start: ...` line, and the launcher reports
`start failed` and exits 1.

## Soak (`benchmarks/soak.py`, `tests/ros/test_soak.py`)

{chr(10).join(soak(Path(a.soak)))}
"""
    Path(a.out).write_text(doc)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

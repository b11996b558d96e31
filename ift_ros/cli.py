"""``ift-ros``: the command line for users without the ros2 CLI.

Subcommands (one function each, registered in :data:`COMMANDS`):

* ``ift-ros tune``: run a campaign on a running graph (``scripts/launch.py``) through the ``/tuner/campaign``
  action, show a progress bar fed by its feedback on stderr, print the iterations and the final parameters as a
  table; Ctrl-C cancels the campaign.
* ``ift-ros conformance``: check the node at the stage's names against the stage contract
  (``docs/stage-contract.md``), print a pass/fail table with the reason per check; exit 0 only when every
  required check passes.
* ``ift-ros study``: the robustness study, offline (no graph): N campaigns over plant variations in parallel, a
  progress bar, a summary table and a report page.
* ``ift-ros autotune``: autotune a scenario's stage offline from its controller (:mod:`ift_ros.core.tune.autotune`):
  the resonances found, the controllers at each stage and the refinement, as tables (and JSON).
* ``ift-ros launch``: start the node graph in the foreground, with the options of ``scripts/launch.py``
  (:mod:`ift_ros.ros.tools.launch_cli`); Ctrl-C stops it.
* ``ift-ros replay``, ``retune``, ``report``, ``bag``: a recorded campaign's bag (:mod:`ift_ros.ros.tools.bag_cli`).

rclpy is imported only when a subcommand needs it, so ``ift-ros --help`` is instant.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ift_ros.console import ProgressBar, result_table, table
from ift_ros.errors import IftRosError, is_interrupt


def cmd_tune(a: argparse.Namespace) -> int:
    """Run a campaign on the graph through the ``/tuner/campaign`` action.

    Ctrl-C cancels the campaign and exits once the tuner confirms it stopped (after the experiment in flight); a
    second Ctrl-C exits at once. Exit 0 when the campaign completed, 1 when the tuner refused it or it failed or was
    cancelled elsewhere, 2 when the graph is not there, 130 when this Ctrl-C cancelled it.
    """
    from ift_ros.ros.tools.discovery import set_discovery

    set_discovery(a.discovery, a.static_peers, interface=a.interface)
    from ift_ros.ros import convert
    from ift_ros.ros.errors import GraphError
    from ift_ros.ros.settings import request_values
    from ift_ros.ros.tools.client import GraphClient, tune_request

    req = tune_request(**request_values(a), initial_parameters=[float(x) for x in a.initial] if a.initial else None)
    bar = None if a.no_progress else ProgressBar()

    def on_progress(m: Any) -> None:
        if bar is not None:
            rec = m.record
            bar.update(int(m.iteration), int(m.iterations_total), f"J_e={rec.cost_e:.4g} g={rec.g_db:.3g} dB")

    cancelled_here = False
    try:
        with GraphClient(domain_id=a.domain_id, namespace=a.namespace) as client:
            goal = client.send_campaign(req, on_feedback=on_progress, discovery_timeout_s=a.wait)
            try:
                resp, cancelled_here = _wait_for(goal, a.timeout, bar)
            finally:
                goal.close()
            if a.save_params and resp.state in ("done", "cancelled"):
                _save_params(client, Path(a.save_params))
    except GraphError as exc:
        print(f"ift-ros tune: {exc}", file=sys.stderr)
        if a.json:  # a script reading the result learns why there is none
            _write_json(a.json, {"success": False, "message": str(exc), "answered": False})
        return 2
    except BaseException as exc:
        if not is_interrupt(exc):  # the second Ctrl-C, also inside rclpy (see is_interrupt)
            raise
        print("ift-ros tune: exiting without waiting for the tuner", file=sys.stderr)
        return 130
    finally:
        if bar is not None:
            bar.close()
    result = {**convert.tune_response_to_dict(resp), "state": str(resp.state)}
    if a.json:
        _write_json(a.json, result)
    if resp.state != "done":
        print(f"ift-ros tune: {resp.state}: {resp.message}", file=sys.stderr)
        return 130 if cancelled_here else 1
    if a.json != "-":
        print(f"campaign {resp.campaign_id}: {resp.message}")
        print(result_table(result))
    return 0


def _save_params(client: Any, path: Path) -> None:
    """Write the controller in force as ``ros2 param dump /controller`` would (``launch.py --params-file`` loads it
    back); ``campaign.id``, its owner and the durable-state parameters are left out (they belong to a run)."""
    from ift_ros.ros.nodes.controller_state import NOT_SAVED
    from ift_ros.ros.tools.params_file import dump_params

    values = {k: v for k, v in client.parameters("controller").items() if k not in NOT_SAVED}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(dump_params("controller", values))
    print(f"ift-ros tune: the controller in force saved to {path} (launch.py --params-file {path})", file=sys.stderr)


def _wait_for(goal: Any, timeout_s: float, bar: ProgressBar | None) -> tuple[Any, bool]:
    """Wait for a campaign goal's result; the first Ctrl-C cancels it and keeps waiting (a second one propagates).
    Returns the result and whether this wait cancelled it."""
    from ift_ros.ros.errors import GraphError

    cancelled = False
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            resp = goal.wait(min(0.5, max(deadline - time.monotonic(), 0.0)))
        except BaseException as exc:
            if not is_interrupt(exc):
                raise
            if cancelled:
                raise KeyboardInterrupt from exc
            cancelled = True
            if bar is not None:
                bar.close()
            print(
                "ift-ros tune: cancelling: the campaign stops after the experiment in flight (Ctrl-C again: exit now)",
                file=sys.stderr,
                flush=True,
            )
            try:
                accepted = goal.cancel()
            except BaseException as exc:  # a second Ctrl-C while the cancel is asked for
                if is_interrupt(exc):
                    raise KeyboardInterrupt from exc
                raise
            if not accepted:
                print("ift-ros tune: the tuner did not accept the cancel", file=sys.stderr)
            continue
        if resp is not None:
            return resp, cancelled
    raise GraphError(f"the campaign did not end within {timeout_s:g} s")


def _write_json(where: str, result: dict[str, Any]) -> None:
    """The ``--json`` output: to stdout for ``-``, else into the file."""
    text = json.dumps(result, indent=1)
    if where == "-":
        print(text)
    else:
        Path(where).parent.mkdir(parents=True, exist_ok=True)
        Path(where).write_text(text + "\n")


def _tune_parser(sub: Any) -> None:
    from ift_ros.ros.settings import add_request_flags  # no rclpy: help stays instant

    p = sub.add_parser(
        "tune",
        help="run a tuning campaign on a running graph (/tuner/campaign; Ctrl-C cancels)",
        description="Every setting left out is the tuner's (its tuning.* parameter: the scenario's unless a "
        "--params-file changed it); the result says each setting's value and where it came from.",
    )
    add_request_flags(p)
    p.add_argument("--initial", nargs="+", metavar="P", help="initial parameters (default: the controller's)")
    p.add_argument(
        "--domain-id", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "0") or 0), help="ROS_DOMAIN_ID"
    )
    p.add_argument("--discovery", default="LOCALHOST", type=str.upper, help="ROS_AUTOMATIC_DISCOVERY_RANGE")
    p.add_argument("--namespace", default="", metavar="NS", help="the graph's namespace (launch.py --namespace)")
    p.add_argument("--static-peers", default="", metavar="HOSTS", help="ROS_STATIC_PEERS (';'-separated hosts)")
    p.add_argument("--interface", default="", metavar="IFACE", help="DDS on this tunnel interface only (launch.py's)")
    p.add_argument("--timeout", type=float, default=3600.0, help="bound of the whole campaign, s (default 3600)")
    p.add_argument(
        "--wait",
        type=float,
        default=30.0,
        help="how long to look for /tuner/campaign and wait for the stage to be active, s (default 30)",
    )
    p.add_argument("--json", metavar="FILE", help="also write the result as JSON ('-': only JSON, to stdout)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--save-params",
        metavar="FILE",
        help="after the campaign, write /controller's parameters as ros2 param dump does (launch.py --params-file)",
    )
    p.set_defaults(func=cmd_tune)


def cmd_study(a: argparse.Namespace) -> int:
    """Run the robustness study (:mod:`ift_ros.core.study.study`) offline, with a progress bar; print the summary and
    write the report page (``study.html``, figures, ``study.json``) into ``--out``."""
    import dataclasses

    from ift_ros.console import table
    from ift_ros.core.scenario import load_scenario
    from ift_ros.core.study.cases import PlantVariations
    from ift_ros.core.study.study import run_study

    sc = load_scenario(a.scenario)
    campaign = sc.campaign if a.iterations is None else dataclasses.replace(sc.campaign, iterations=a.iterations)
    if a.frf_margin_db is not None:
        try:
            fb = dataclasses.replace(campaign.feedback, frf_margin_db=a.frf_margin_db)
        except IftRosError as exc:
            print(f"ift-ros study: {exc}", file=sys.stderr)
            return 2
        campaign = dataclasses.replace(campaign, feedback=fb)
    v = PlantVariations(
        mass_rel=a.mass_rel,
        resonance_rel=a.resonance_rel,
        damping_factor=tuple(a.damping),
        disturbance_gain=tuple(a.disturbance_gain),
        disturbance_shift=tuple(a.disturbance_shift),
    )
    bar = None if a.no_progress else ProgressBar(label="study")
    unsafe = 0

    def on_case(done: int, total: int, c: Any) -> None:
        nonlocal unsafe
        unsafe += c.unsafe_applied
        if bar is not None:
            bar.update(done, total, f"case {c.case.index}: x{c.improvement:.3g}, unsafe so far {unsafe}")

    executor = None
    client: Any = None
    if a.dask is not None:
        import importlib

        try:
            distributed: Any = importlib.import_module("distributed")  # the optional extra, untyped
        except ImportError:
            print("ift-ros study: --dask needs the optional extra: pip install 'ift-ros[dask]'", file=sys.stderr)
            return 2
        if a.dask:
            client = distributed.Client(a.dask)
        else:
            client = distributed.Client(n_workers=a.workers or 1, threads_per_worker=1, dashboard_address=None)
        executor = client.get_executor()
    try:
        result = run_study(
            sc,
            a.n,
            seed=a.seed,
            variations=v,
            campaign=campaign,
            settle_rel=a.settle_rel,
            executor=executor,
            workers=None if executor is not None else a.workers,
            on_case=on_case,
        )
    finally:
        if bar is not None:
            bar.close()
        if client is not None:
            client.close()
    s = result.summary
    stages = "the scenario's plant varied"
    if result.modal is not None:
        m = result.modal
        stages = (
            f"modal, drawn whole: {m.modes[0]}-{m.modes[1]} modes, the first at {m.first_mode_hz[0]:g}-"
            f"{m.first_mode_hz[1]:g} Hz, damping {m.damping[0]:g}-{m.damping[1]:g}; from a safe start"
        )
    rows = [
        ["cases", f"{s.n} (seed {result.seed}, {result.mode}, {result.iterations} iterations)"],
        ["stages", stages],
        ["wall time", f"{result.wall_s:.1f} s ({result.runner})"],
        ["converged", f"{s.converged}/{s.n} ({100 * s.converged_fraction:.1f} %)"],
        ["completed", f"{s.completed}/{s.n}"],
        [
            "improvement median / worst",
            f"{s.improvement_median:.3g}x / {s.improvement_worst:.3g}x ({s.evaluated} cases)",
        ],
        ["improvement median, tuned", f"{s.improvement_median_tuned:.3g}x ({s.tuned} cases applied a controller)"],
        ["ended better than the start", f"{s.improved}/{s.n}"],
        ["worst true max|S| applied", f"{s.worst_true_max_s_db:.4f} dB (case {s.worst_case})"],
        ["worst true g applied", f"{s.worst_true_g_db:.4f} dB (epsilon {result.epsilon_db:g} dB)"],
        [
            "unsafe applied",
            f"{s.unsafe_applied} of {s.applied} ({s.cases_with_unsafe} cases; unstable {s.unstable_applied})",
        ],
        ["initial already unsafe", f"{s.initial_unsafe} cases (nothing applied in {s.initial_unsafe_refused})"],
        ["refused candidates", f"{s.refused} ({s.refused_truly_unsafe} unsafe on the true plant)"],
    ]
    print(table(["study", "value"], rows))
    if a.json:
        from ift_ros.report.study import write_study_json

        write_study_json(result, a.json)
    if not a.no_report:
        from ift_ros.report.study import write_study_report

        print(f"report: {write_study_report(result, a.out)}")
    return 0


def _pair(text: str) -> tuple[float, float]:
    lo, _, hi = text.partition(",")
    return float(lo), float(hi or lo)


def _study_parser(sub: Any) -> None:
    p = sub.add_parser("study", help="robustness study: N offline campaigns over plant variations, in parallel")
    p.add_argument("--scenario", default="wafer_stage", help="scenario name or file (default wafer_stage)")
    p.add_argument("-n", type=int, default=200, help="number of cases (default 200)")
    p.add_argument("--seed", type=int, default=0, help="study seed (default 0)")
    p.add_argument(
        "--workers", type=int, default=None, help="processes (default: every core; 0 = serially in this process)"
    )
    p.add_argument("--iterations", type=int, help="iterations per campaign (default: the scenario's)")
    p.add_argument("--mass-rel", type=float, default=0.30, help="mass factor in [1-x, 1+x] (default 0.3)")
    p.add_argument("--resonance-rel", type=float, default=0.20, help="resonance factor in [1-x, 1+x] (default 0.2)")
    p.add_argument("--damping", type=_pair, default=(0.5, 2.0), metavar="LO,HI", help="damping factor (0.5,2)")
    p.add_argument(
        "--disturbance-gain", type=_pair, default=(0.5, 2.0), metavar="LO,HI", help="disturbance RMS factor (0.5,2)"
    )
    p.add_argument(
        "--disturbance-shift", type=_pair, default=(0.8, 1.25), metavar="LO,HI", help="band-edge factor (0.8,1.25)"
    )
    p.add_argument("--settle-rel", type=float, default=0.02, help="convergence threshold (default 0.02)")
    p.add_argument(
        "--frf-margin-db",
        type=float,
        help="room left for the FRF's error: candidates must reach g <= epsilon - this on the FRF (default: the "
        "scenario's, 0)",
    )
    p.add_argument("--out", default="out/study", help="report directory (default out/study)")
    p.add_argument("--json", metavar="FILE", help="also write the study as JSON")
    p.add_argument("--no-report", action="store_true", help="no report page")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--dask",
        nargs="?",
        const="",
        metavar="ADDRESS",
        help="run the cases on a dask.distributed scheduler (no address: a local cluster of --workers)",
    )
    p.set_defaults(func=cmd_study)


def cmd_autotune(a: argparse.Namespace) -> int:
    """Autotune the scenario's stage offline, from the scenario's controller; print what it found and did."""
    from ift_ros.console import table
    from ift_ros.core.scenario import load_scenario
    from ift_ros.core.tune.autotune import AUTOTUNE_MODE, run_autotune
    from ift_ros.report.autotune import autotune_dict, autotune_tables, table_sb_db

    sc = load_scenario(a.scenario)
    c = sc.campaign
    st = dataclasses.replace(
        c,
        mode=AUTOTUNE_MODE,
        iterations=c.iterations if a.iterations is None else a.iterations,
        placement=c.placement if a.margin_db is None else dataclasses.replace(c.placement, margin_db=a.margin_db),
        autotune=dataclasses.replace(c.autotune, tune_notches=False) if a.no_notch_tuning else c.autotune,
    )
    bar = None if a.no_progress else ProgressBar(label="autotune")

    def on_step(step: Any) -> None:
        if bar is not None:
            bar.update(step.iteration + 1, st.iterations, f"J_e {step.cost_e:.3g} m^2")

    try:
        res = run_autotune(sc.rig(), st, on_step=on_step)
    finally:
        if bar is not None:
            bar.close()
    sb_db = table_sb_db(sc.campaign.feedback.bound)
    for title, head, rows in autotune_tables(res, sb_db=sb_db):
        print(table(head, rows, title=title))
    print(f"stopped: {res.stopped}")
    if a.json:
        Path(a.json).parent.mkdir(parents=True, exist_ok=True)
        Path(a.json).write_text(json.dumps(autotune_dict(res, sb_db=sb_db), indent=1))
    if a.figure and res.frf is not None:
        from ift_ros.report.figures import autotune_figure

        print(f"figure: {autotune_figure(res, sb_db, a.figure)}")
    return 0


def _autotune_parser(sub: Any) -> None:
    p = sub.add_parser("autotune", help="autotune a scenario's stage offline: FRF, notches placed, refinement")
    p.add_argument("--scenario", required=True, help="scenario name or file")
    p.add_argument("--iterations", type=int, help="refinement iterations (default: the scenario's tuning.iterations)")
    p.add_argument(
        "--margin-db",
        type=float,
        help="keep |S| <= S_b - this on the FRF, dB (default: the scenario's placement.margin_db)",
    )
    p.add_argument(
        "--no-notch-tuning", action="store_true", help="refine no filter parameter (kp, fd, fi and the low-pass)"
    )
    p.add_argument("--json", metavar="FILE", help="also write the campaign as JSON")
    p.add_argument("--figure", metavar="PNG", help="also draw the FRF, resonances, notches and |S| per stage")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_autotune)


def cmd_conformance(a: argparse.Namespace) -> int:
    """Run the conformance battery against the stage (``docs/stage-contract.md``).

    Exit 0 when every required check passes and no optional one fails (skipped: the stage has not got what it
    checks), else 1.
    """
    from ift_ros.ros.contract import CONTRACT_VERSION
    from ift_ros.ros.tools.conformance import CHECKS, TABLE_HEAD, passed, run_battery, table_rows

    if a.list:
        print(
            table(("check", "", "rule"), [[c.name, "required" if c.required else "optional", c.rule] for c in CHECKS])
        )
        return 0
    from ift_ros.ros.tools.client import GraphClient, set_discovery

    set_discovery(a.discovery, a.static_peers)
    with GraphClient(domain_id=a.domain_id, namespace=a.namespace, node_name=f"ift_ros_conformance_{os.getpid()}") as c:
        results = run_battery(c)
    print(
        table(
            TABLE_HEAD,
            table_rows(results),
            title=f"stage conformance (contract {CONTRACT_VERSION}), namespace {c.namespace}",
        )
    )
    ok = passed(results)
    failed = [r.name for r in results if r.ran and (r.outcome == "fail" or (r.required and r.outcome != "pass"))]
    not_run = sum(not r.ran for r in results)
    after = f" ({not_run} checks not run)" if not_run else ""
    print("conformant: every required check passed" if ok else f"not conformant: {', '.join(failed)} failed{after}")
    return 0 if ok else 1


def _conformance_parser(sub: Any) -> None:
    p = sub.add_parser("conformance", help="check the stage at /stage (or /NS/stage) against docs/stage-contract.md")
    p.add_argument("--namespace", default="", metavar="NS", help="the graph's namespace (launch.py --namespace)")
    p.add_argument(
        "--domain-id", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "0") or 0), help="ROS_DOMAIN_ID"
    )
    p.add_argument("--discovery", default="LOCALHOST", type=str.upper, help="ROS_AUTOMATIC_DISCOVERY_RANGE")
    p.add_argument("--static-peers", default="", metavar="HOSTS", help="ROS_STATIC_PEERS (';'-separated hosts)")
    p.add_argument("--list", action="store_true", help="list the checks and the rule each checks, run nothing")
    p.set_defaults(func=cmd_conformance)


def _bag_parsers(sub: Any) -> None:
    from ift_ros.ros.tools.bag_cli import add_parsers

    add_parsers(sub)


def cmd_launch(argv: Sequence[str]) -> int:
    """``ift-ros launch [OPTIONS]``: the launcher with ``argv``, Ctrl-C and SIGTERM kept from before its imports."""
    from ift_ros.ros.tools.stop_request import StopRequest, on_stop_signals

    stop = StopRequest()
    on_stop_signals(stop)
    from ift_ros.ros.tools.launch_cli import run_as_process

    return run_as_process(stop, argv, prog="ift-ros launch")


def _launch_parser(sub: Any) -> None:
    """Listed in ``ift-ros --help``; :func:`main` hands ``launch``'s arguments to the launcher's own parser."""
    sub.add_parser(
        "launch", help="start the node graph (the options of scripts/launch.py: ift-ros launch --help)", add_help=False
    )


COMMANDS: dict[str, Callable[[Any], None]] = {
    "launch": _launch_parser,
    "tune": _tune_parser,
    "conformance": _conformance_parser,
    "study": _study_parser,
    "autotune": _autotune_parser,
    "bags": _bag_parsers,
}
"""Subcommand name -> function adding its parser (``replay``, ``retune``, ``report``, ``bag`` go here)."""


def parser() -> argparse.ArgumentParser:
    """The ``ift-ros`` command line."""
    p = argparse.ArgumentParser(prog="ift-ros", description="IFT tuning of an emulated motion stage over ROS 2")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in COMMANDS.values():
        add(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``ift-ros`` console script."""
    args = list(sys.argv[1:] if argv is None else argv)
    if args[:1] == ["launch"]:  # the launcher parses its own options (and --help)
        return cmd_launch(args[1:])
    a = parser().parse_args(argv)
    try:
        code: int = a.func(a)
    except IftRosError as exc:  # bad input (a bag, a rate, a scenario): the reason, not a traceback
        if is_interrupt(exc):
            print("ift-ros: interrupted", file=sys.stderr)
            return 130
        print(f"ift-ros {a.command}: {exc}", file=sys.stderr)
        return 2
    except BaseException as exc:
        if not is_interrupt(exc):
            raise
        print("ift-ros: interrupted", file=sys.stderr)
        return 130
    return code


if __name__ == "__main__":
    raise SystemExit(main())

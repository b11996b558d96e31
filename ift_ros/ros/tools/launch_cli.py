"""The launcher's command line (``scripts/launch.py``, ``ift-ros launch``): its options, the
:class:`~ift_ros.ros.tools.launch_options.LaunchOptions` they ask for, and the launcher run in the foreground on them.

A bad option or parameter file is refused, exit code 2, before anything starts; otherwise the exit code is the
launcher's (:meth:`~ift_ros.ros.tools.launcher.Launcher.run`).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from ift_ros.ros.tools.discovery import DISCOVERY_RANGES
from ift_ros.ros.tools.graph_nodes import NODES, RECORDER
from ift_ros.ros.tools.launch_options import LaunchOptions
from ift_ros.ros.tools.launcher import Launcher
from ift_ros.ros.tools.params_file import ParamsFileError, check_params_file
from ift_ros.ros.tools.probe_node import EXIT_BOUND_S
from ift_ros.ros.tools.stop_request import StopRequest
from ift_ros.ros.tools.supervisor import DEAF_AFTER_S, PROBE_PERIOD_S


def parser(prog: str = "launch.py") -> argparse.ArgumentParser:
    """The launcher's command line."""
    p = argparse.ArgumentParser(prog=prog, description="Start the ift-ros node graph (Ctrl-C stops it).")
    p.add_argument("--scenario", default="wafer_stage", help="scenario file or shipped name (default wafer_stage)")
    p.add_argument("--loop-mode", choices=("embedded", "lockstep"), default="embedded", help="default embedded")
    p.add_argument(
        "--domain-id",
        type=int,
        default=int(os.environ.get("ROS_DOMAIN_ID", "0") or 0),
        help="ROS_DOMAIN_ID (default: the environment's, else 0)",
    )
    p.add_argument("--single-process", action="store_true", help="all four nodes in one process")
    p.add_argument(
        "--discovery",
        default="LOCALHOST",
        type=str.upper,
        choices=DISCOVERY_RANGES,
        help="ROS_AUTOMATIC_DISCOVERY_RANGE (default LOCALHOST: only this host)",
    )
    p.add_argument(
        "--static-peers",
        default="",
        metavar="HOSTS",
        help="ROS_STATIC_PEERS for the nodes, ';'-separated: these hosts can discover the graph too",
    )
    p.add_argument(
        "--interface",
        default="",
        metavar="IFACE",
        help="DDS on this interface only (a tunnel's, e.g. wg0), with --static-peers the tunnel peers' addresses; "
        "refused if it is absent or a peer is reached through another interface",
    )
    p.add_argument("--real-time-factor", type=float, default=0.0, help="stage pacing: 0 = as fast as possible")
    p.add_argument("--ready-timeout", type=float, default=60.0, help="s (default 60)")
    p.add_argument("--no-record", action="store_true", help="do not start the /recorder (campaigns are not bagged)")
    p.add_argument("--bags-dir", default="", help="where the recorder writes bags (default: the repository's bags/)")
    p.add_argument(
        "-p", "--param", action="append", default=[], metavar="NAME:=VALUE", help="extra ROS parameter for every node"
    )
    p.add_argument(
        "--restart",
        action="append",
        metavar="NODE",
        choices=(*NODES, RECORDER, "graph", "none"),
        help="restart NODE when it dies (repeatable; default: recorder only; 'none': no restarts)",
    )
    p.add_argument("--max-restarts", type=int, default=3, help="restarts per node (default 3)")
    p.add_argument(
        "--namespace",
        default="",
        metavar="NS",
        help="start /NS/stage ... /NS/recorder, every topic and service under /NS (default: none)",
    )
    p.add_argument(
        "--nodes",
        default="",
        metavar="NODE,...",
        help="start only these nodes (e.g. stage,controller; default all): the others are peers another launcher "
        "starts, named while missing",
    )
    p.add_argument(
        "--params-file",
        action="append",
        default=[],
        metavar="FILE",
        help="a ROS 2 parameter file (/controller: or /**: with ros__parameters:, as ros2 param dump writes it); "
        "checked first, then read by every node; repeatable",
    )
    p.add_argument(
        "--view",
        nargs="?",
        type=int,
        const=8765,
        default=None,
        metavar="PORT",
        help="serve the graph live to Foxglove (ws://HOST:PORT, default port 8765; 0: any free one)",
    )
    p.add_argument(
        "--view-host",
        default="127.0.0.1",
        metavar="HOST",
        help="the address the live view listens on (default 127.0.0.1: this host only)",
    )
    p.add_argument(
        "--probe-period",
        type=float,
        default=PROBE_PERIOD_S,
        metavar="S",
        help=f"probe each node this often, s (default {PROBE_PERIOD_S:g}; 0: no supervision)",
    )
    p.add_argument(
        "--deaf-after",
        type=float,
        default=DEAF_AFTER_S,
        metavar="S",
        help=f"a node that beats, is not busy and answers no probe this long is deaf and restarted (if in --restart), "
        f"s (default {DEAF_AFTER_S:g})",
    )
    return p


def options_from_args(a: argparse.Namespace) -> LaunchOptions:
    """The options :func:`parser`'s arguments ``a`` ask for (``-p`` parameters given to every node, ``--restart none``:
    no restarts, ``--nodes`` split at commas)."""
    extra = [x for v in a.param for x in ("-p", v)]
    return LaunchOptions(
        scenario=a.scenario,
        loop_mode=a.loop_mode,
        domain_id=a.domain_id,
        single_process=a.single_process,
        discovery=a.discovery,
        real_time_factor=a.real_time_factor,
        ready_timeout_s=a.ready_timeout,
        ros_args=extra,
        record=not a.no_record,
        bags_dir=a.bags_dir,
        static_peers=a.static_peers,
        params_files=tuple(a.params_file),
        restart=tuple(n for n in (a.restart or [RECORDER]) if n != "none"),
        max_restarts=a.max_restarts,
        namespace=a.namespace,
        nodes=tuple(n.strip() for n in a.nodes.split(",") if n.strip()),
        probe_period_s=a.probe_period,
        deaf_after_s=a.deaf_after,
        interface=a.interface,
        view_port=a.view,
        view_host=a.view_host,
    )


def main(argv: Sequence[str] | None = None, stop: StopRequest | None = None, prog: str = "launch.py") -> int:
    """``scripts/launch.py`` (and ``ift-ros launch``, ``prog``): run the graph in the foreground.

    Started by a supervisor that sets ``IFT_ROS_PARENT_PID`` to its own pid (the tests do), the launcher stops the
    graph when that process is gone, so no graph outlives a killed test run.
    """
    from ift_ros.ros.runtime import start_parent_watchdog

    start_parent_watchdog()
    a = parser(prog).parse_args(argv)
    try:
        for f in a.params_file:
            check_params_file(Path(f), scenario=a.scenario)
    except ParamsFileError as exc:
        print(f"launch.py: --params-file refused: {exc}", file=sys.stderr)
        return 2
    try:
        launcher = Launcher(options_from_args(a))
    except ValueError as exc:
        print(f"launch.py: {exc}", file=sys.stderr)
        return 2
    return launcher.run(stop)


def run_as_process(stop: StopRequest | None = None, argv: Sequence[str] | None = None, prog: str = "launch.py") -> int:
    """``scripts/launch.py`` (or ``ift-ros launch``) as its own process: :func:`main` on ``argv`` (default the
    command line's), with ``kill -USR1`` writing the stacks of its threads to stderr, and
    :data:`~ift_ros.ros.tools.probe_node.EXIT_BOUND_S` to end once its nodes are stopped (not in :func:`main`, which
    tests call in their own process). ``stop``: set by SIGINT and SIGTERM since before the imports
    (``scripts/launch.py``, ``ift-ros launch``)."""
    from ift_ros.ros.runtime import bound_exit, dump_stacks_on_signal

    dump_stacks_on_signal()
    code = main(argv, stop=stop, prog=prog)
    bound_exit(EXIT_BOUND_S)
    return code

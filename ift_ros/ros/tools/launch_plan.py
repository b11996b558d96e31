"""What a launch starts, worked out from its options before anything runs: which nodes, each child's command line and
environment, the services readiness waits for, the peers started elsewhere, and which nodes each child holds."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from ift_ros import ros_env
from ift_ros.ros.names import namespace_arguments, normalize_namespace, qualified
from ift_ros.ros.tools.discovery import set_discovery
from ift_ros.ros.tools.graph_nodes import LIFECYCLE_NODES, NEEDS, NODE_SERVICES, NODES, RECORDER, VIEWER
from ift_ros.ros.tools.launch_options import LaunchOptions


class LaunchPlan:
    """The children of a launch with ``options`` and what they are given.

    Parameters
    ----------
    options : LaunchOptions

    Attributes
    ----------
    options : LaunchOptions
    namespace : str
        The graph's namespace, normalised (``/`` for none).
    """

    def __init__(self, options: LaunchOptions) -> None:
        self.options = options
        self.namespace = normalize_namespace(options.namespace)  # raises InvalidParameterError, a ValueError

    def env(self) -> dict[str, str]:
        """The children's environment."""
        o = self.options
        env = ros_env.child_env(
            {
                "ROS_DOMAIN_ID": str(o.domain_id),
                "PYTHONUNBUFFERED": "1",
                "RCUTILS_COLORIZED_OUTPUT": "0",
                "IFT_ROS_PARENT_PID": str(os.getpid()),
            }
        )
        set_discovery(o.discovery, o.static_peers, env, interface=o.interface)  # as this launcher's own process has it
        return env

    def commands(self, *, autostart: bool = False) -> dict[str, list[str]]:
        """Child name -> command line; the managed nodes (:data:`~ift_ros.ros.tools.graph_nodes.LIFECYCLE_NODES`)
        start unconfigured unless ``autostart`` (a restart, into a graph already running)."""
        o = self.options
        ros = [
            "--ros-args",
            "-p",
            f"scenario:={o.scenario}",
            "-p",
            f"loop_mode:={o.loop_mode}",
            "-p",
            f"real_time_factor:={float(o.real_time_factor)!r}",
            "-p",
            f"record:={'true' if o.record else 'false'}",
            *(["-p", f"bags_dir:={o.bags_dir}"] if o.bags_dir else []),
            "-p",
            f"state_file:={self.controller_state_file()}",
            *o.ros_args,
            *(x for f in o.params_files for x in ("--params-file", str(Path(f).resolve()))),
        ]
        ros += namespace_arguments(self.namespace)
        if o.single_process:
            return {"graph": [sys.executable, "-m", "ift_ros.ros.nodes.graph", *ros]}
        managed = ["-p", f"autostart:={'true' if autostart else 'false'}"]
        return {
            name: [
                sys.executable,
                "-m",
                f"ift_ros.ros.nodes.{name}",
                *ros,
                *(managed if name in LIFECYCLE_NODES else []),
            ]
            for name in self.nodes
        }

    def view_command(self) -> dict[str, list[str]]:
        """The viewer's command line (none without ``view_port``): its own process, so that serving clients takes
        no time from the nodes' executors."""
        o = self.options
        if o.view_port is None:
            return {}
        view = ["-p", f"port:={o.view_port}", "-p", f"host:={o.view_host}", *namespace_arguments(self.namespace)]
        return {VIEWER: [sys.executable, "-m", "ift_ros.ros.nodes.viewer", "--ros-args", *view]}

    def controller_state_file(self) -> Path:
        """Where the controller keeps its last accepted set (next to the bags: ``.ift_ros/`` in the bags
        directory, one file per domain and namespace), so that it restarts into it."""
        from ift_ros.ros.nodes.recorder import DEFAULT_BAGS_DIR

        bags = Path(self.options.bags_dir) if self.options.bags_dir else DEFAULT_BAGS_DIR
        ns = self.namespace.strip("/").replace("/", "_")
        return bags.resolve() / ".ift_ros" / f"controller-d{self.options.domain_id}{'_' + ns if ns else ''}.json"

    @property
    def nodes(self) -> tuple[str, ...]:
        """The graph nodes this launcher starts (all in one process with ``single_process``)."""
        if self.options.nodes:
            return tuple(n for n in (*NODES, RECORDER) if n in self.options.nodes)
        return (*NODES, RECORDER) if self.options.record else NODES

    @property
    def peers(self) -> tuple[str, ...]:
        """The nodes the started ones need that another launcher starts (full names, e.g. ``/x/tuner``)."""
        needed = {p for n in self.nodes for p in NEEDS[n] if p not in self.nodes}
        if not self.options.record:
            needed.discard(RECORDER)
        return tuple(qualified(self.namespace, n) for n in (*NODES, RECORDER) if n in needed)

    @property
    def services(self) -> tuple[str, ...]:
        """What must be visible before the graph counts as ready: the started nodes' services."""
        return tuple(qualified(self.namespace, s) for n in self.nodes for s in NODE_SERVICES[n])

    @property
    def held(self) -> dict[str, list[str]]:
        """Child -> the full names of the nodes it holds (single process: the graph holds them all)."""
        held = {"graph": list(self.nodes)} if self.options.single_process else {n: [n] for n in self.nodes}
        return {child: [qualified(self.namespace, n) for n in names] for child, names in held.items()}

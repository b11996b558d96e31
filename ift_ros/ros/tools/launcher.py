"""Start the graph: its nodes as processes (or one, or a part of them), wait until it is ready, stop it cleanly.

``scripts/launch.py`` is this module's :func:`main`. Each node runs as ``python -m ift_ros.ros.nodes.<node>`` in its
own process group (so a terminal's Ctrl-C reaches only the launcher, which then stops the nodes in order),
with ``ROS_DOMAIN_ID`` and ``ROS_AUTOMATIC_DISCOVERY_RANGE`` (``LOCALHOST`` unless ``--discovery`` says
otherwise) set for it. Their output is forwarded line by line, prefixed ``[stage]``, ``[controller]``...

``--namespace NS`` starts the graph under ``/NS`` (:mod:`ift_ros.ros.names`). ``--nodes stage,controller`` starts
only those (each host of a graph spread over several starts its part); the nodes they need that are not started
here are its peers (:data:`NEEDS`), named when it starts, every :data:`PEER_REPORT_S` while missing, and when they
come (``peers up: ...``) or go.

The stage is a managed node: started unconfigured (``autostart:=false``), it is brought to active through its
``change_state`` service (``configure``, then ``activate``, as ``ros2 lifecycle set`` does) once the services are
visible, before the graph counts as ready; a restarted stage brings itself up (``autostart:=true``).

Ready means every service of the nodes started here is visible from a probe node on the same domain (peers are not
waited for); the time it took is printed. On SIGINT or SIGTERM (also while it waits for readiness) the launcher
sends SIGINT to every node, waits, then escalates to SIGTERM and SIGKILL, and exits 0. A node that dies on its own
is restarted if it is in ``restart`` (default: the recorder only; ``--restart stage`` etc. adds others), at most
``max_restarts`` times each, with the log line ``[launch] recorder died (exit -9); restarted (pid 1234)``; the other
nodes keep running (a restarted stage gets the controller in force from the latched realisation; a restarted
controller comes back with its last accepted set and version, kept next to the bags). Any other death,
or one past the restart budget, stops the rest and exits 1, except the recorder's: without it the graph goes on,
unrecorded, and says so. A node that still beats but answers nobody is deaf: the supervisor
(:mod:`~ift_ros.ros.tools.supervisor`, ``--probe-period``, ``--deaf-after``) finds it, the launcher logs it with
the node's state, has it write its threads' stacks to the log and restarts it as above (``[launch] /stage is
deaf: ...``, then the ``died (exit -9); restarted`` line). A node that neither beats nor answers while its process
lives is judged by its process (:mod:`~ift_ros.ros.tools.hung`): hung (stopped with SIGSTOP, or no CPU time, for
``--deaf-after``) is restarted the same way (``[launch] /controller is hung: stopped (SIGSTOP) for 10.2 s; ...``;
SIGKILL, which a stopped process takes), busy (it uses CPU time) is said once and left running. A node whose
launcher is gone (even killed with SIGKILL) notices within half a second and shuts down (see
:func:`ift_ros.ros.runtime.start_parent_watchdog`).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from ift_ros import ros_env
from ift_ros.ros.interface_profile import check_interface
from ift_ros.ros.names import namespace_arguments, normalize_namespace, qualified
from ift_ros.ros.tools.client import DISCOVERY_RANGES, set_discovery
from ift_ros.ros.tools.params_file import ParamsFileError, check_params_file
from ift_ros.ros.tools.stop_request import StopRequest, on_stop_signals
from ift_ros.ros.tools.supervisor import DEAF_AFTER_S, PROBE_PERIOD_S, Supervisor

DUMP_WAIT_S = 0.5
"""How long a deaf node is given to write its threads' stacks (``kill -USR1``) before it is killed, s."""

EXIT_BOUND_S = 5.0
"""How long the launcher may take to exit once its nodes are stopped, s (then its stacks go to stderr, exit 1)."""

NODES = ("stage", "controller", "orchestrator", "tuner")
"""Node names; each is also its module in :mod:`ift_ros.ros.nodes`."""
RECORDER = "recorder"
"""The recorder node, started unless ``record=False``."""
VIEWER = "viewer"
"""The live view (:mod:`ift_ros.ros.nodes.viewer`), a process of its own, started with ``view_port``."""

NODE_SERVICES = {
    "stage": ("stage/run_experiment", "stage/reset", "stage/change_state"),
    "controller": ("controller/set_parameters_atomically", "controller/get_parameters"),
    "orchestrator": ("orchestrator/run_experiment", "orchestrator/run_ift_triple", "orchestrator/identify_frf"),
    "tuner": ("tuner/tune",),
    RECORDER: ("recorder/start", "recorder/stop"),
}
"""Each node's services (relative to the graph's namespace) that must be visible before it counts as up."""

NEEDS = {
    "stage": ("controller",),
    "controller": (),
    "orchestrator": ("stage",),
    "tuner": ("orchestrator", "controller", "stage", RECORDER),
    RECORDER: (),
}
"""Whom each node calls or listens to (the stage runs the controller's realisation; the tuner records through the
recorder): a launcher that starts only some nodes (``--nodes``) names those of them started elsewhere."""

LIFECYCLE_BRING_UP = ("configure", "activate")
"""The transitions that bring a managed node from unconfigured to active (``lifecycle_msgs/msg/Transition`` labels)."""
LIFECYCLE_NODES = ("stage",)
"""The managed nodes: started unconfigured, brought to active by the launcher."""
LIFECYCLE_CALL_S = 30.0
"""Bound of one lifecycle transition call (a configure builds the testbed), s."""

READY_LINE = "graph ready in"
PEERS_LINE = "peers up:"
PEER_REPORT_S = 5.0
"""While peers are missing, the launcher names them this often, s."""


@dataclass
class LaunchOptions:
    """What to start.

    Attributes
    ----------
    scenario : str
        Scenario file or shipped name.
    loop_mode : {"embedded", "lockstep"}
    domain_id : int
        ``ROS_DOMAIN_ID`` of the graph, 0..101 (0..232 with care).
    single_process : bool
        All four nodes in one process (``python -m ift_ros.ros.nodes.graph``).
    discovery : str
        ``ROS_AUTOMATIC_DISCOVERY_RANGE``: ``LOCALHOST`` (default), ``SUBNET``, ``OFF``, ``SYSTEM_DEFAULT``.
    real_time_factor : float
        The stage's initial ``real_time_factor``.
    ready_timeout_s, stop_timeout_s : float
        Bounds of the start-up and of each stop stage, s.
    ros_args : list of str
        Extra ``-p name:=value`` parameters for every node.
    record : bool
        Start the ``/recorder`` (every campaign is recorded into a bag); in single-process mode it joins the graph.
    bags_dir : str
        Where the recorder puts bags ("" = the repository's ``bags/``).
    static_peers : str
        ``ROS_STATIC_PEERS`` for the nodes (``;``-separated hosts), given on purpose; "" keeps the environment's,
        except with ``LOCALHOST`` discovery, where an inherited one is dropped.
    params_files : tuple of str
        ROS 2 parameter files (``/controller:`` or ``/**:`` with ``ros__parameters:``) every node reads
        (``--params-file``), checked first by :func:`~ift_ros.ros.tools.params_file.check_params_file`.
    restart : tuple of str
        Children restarted when they die on their own (names from :data:`NODES`, ``recorder``, or ``graph``).
    max_restarts : int
        Restarts per child before the launcher gives up on it.
    namespace : str
        Start the graph under this namespace (``/NS/stage`` ... ``/NS/recorder``, every topic and service under
        it; see :mod:`ift_ros.ros.names`); "" = none, as always.
    nodes : tuple of str
        Start only these nodes (from :data:`NODES` and ``recorder``; empty = all): each host of a graph spread over
        several starts its part. The others it needs (:data:`NEEDS`) are its peers, named while missing.
    probe_period_s : float
        How often the supervisor probes each node, s (0: no supervision); see
        :data:`~ift_ros.ros.tools.supervisor.PROBE_PERIOD_S`.
    deaf_after_s : float
        A node that beats, is not busy and answered no probe for this long is deaf, and restarted if it is in
        ``restart``, s; see :data:`~ift_ros.ros.tools.supervisor.DEAF_AFTER_S`.
    view_port : int or None
        Start the live view (Foxglove WebSocket server) on this port (0: any free one); None: no view. A view that
        cannot start (its port taken) fails the start; its death later is logged and ends nothing.
    view_host : str
        The address the view listens on: loopback unless given on purpose.
    interface : str
        Bind DDS to this interface only (a tunnel's, e.g. ``wg0``), with ``static_peers`` the tunnel peers'
        addresses (:mod:`ift_ros.ros.interface_profile`); "" = not bound. Checked before anything starts: an absent
        interface, or a peer reached through another one, is refused.
    """

    scenario: str = "wafer_stage"
    loop_mode: str = "embedded"
    domain_id: int = 0
    single_process: bool = False
    discovery: str = "LOCALHOST"
    real_time_factor: float = 0.0
    ready_timeout_s: float = 60.0
    stop_timeout_s: float = 5.0
    ros_args: list[str] = field(default_factory=list)
    record: bool = True
    bags_dir: str = ""
    static_peers: str = ""
    params_files: tuple[str, ...] = ()
    restart: tuple[str, ...] = (RECORDER,)
    max_restarts: int = 3
    namespace: str = ""
    nodes: tuple[str, ...] = ()
    probe_period_s: float = PROBE_PERIOD_S
    deaf_after_s: float = DEAF_AFTER_S
    interface: str = ""
    view_port: int | None = None
    view_host: str = "127.0.0.1"


class Launcher:
    """The running graph: child processes, their log forwarding, readiness, shutdown.

    Parameters
    ----------
    options : LaunchOptions
    out : file, optional
        Where prefixed log lines go (default ``sys.stdout``).
    """

    def __init__(self, options: LaunchOptions, *, out: TextIO | None = None) -> None:
        if options.loop_mode not in ("embedded", "lockstep"):
            raise ValueError(f"loop_mode {options.loop_mode!r}: must be 'embedded' or 'lockstep'")
        if options.discovery.upper() not in DISCOVERY_RANGES:
            raise ValueError(f"discovery {options.discovery!r}: must be one of {DISCOVERY_RANGES}")
        if not 0 <= options.domain_id <= 232:
            raise ValueError(f"domain_id {options.domain_id}: must be in 0..232")
        unknown = [n for n in options.restart if n not in (*NODES, RECORDER, "graph")]
        if unknown:
            raise ValueError(f"restart {unknown}: must be among {(*NODES, RECORDER, 'graph')}")
        if options.max_restarts < 0:
            raise ValueError(f"max_restarts {options.max_restarts}: must be >= 0")
        self.namespace = normalize_namespace(options.namespace)  # raises InvalidParameterError, a ValueError
        bad = [n for n in options.nodes if n not in (*NODES, RECORDER)]
        if bad:
            raise ValueError(f"nodes {bad}: must be among {(*NODES, RECORDER)}")
        if len(set(options.nodes)) != len(options.nodes):
            raise ValueError(f"nodes {list(options.nodes)}: each node once")
        if options.nodes and options.single_process:
            raise ValueError("nodes: a chosen subset runs as processes; single_process starts the whole graph")
        if RECORDER in options.nodes and not options.record:
            raise ValueError("nodes: recorder chosen, but record is off (--no-record)")
        if options.probe_period_s < 0.0 or (options.probe_period_s and options.deaf_after_s <= options.probe_period_s):
            raise ValueError(
                f"probe_period_s {options.probe_period_s:g}, deaf_after_s {options.deaf_after_s:g}: need "
                "probe_period_s >= 0 (0: no supervision) and deaf_after_s > probe_period_s"
            )
        if options.view_port is not None and not 0 <= options.view_port <= 65535:
            raise ValueError(f"view_port {options.view_port}: must be a TCP port, 0..65535 (0: any free one)")
        if not options.view_host.strip():
            raise ValueError("view_host: must name an address to listen on (default 127.0.0.1)")
        self.bound = None
        if options.interface:  # InterfaceError is a ValueError: the graph is not opened
            set_discovery(options.discovery, options.static_peers, {}, interface=options.interface)
            self.bound = check_interface(options.interface, options.static_peers)
        self.options = options
        self.out = out or sys.stdout
        self.children: dict[str, subprocess.Popen[bytes]] = {}
        self._readers: list[threading.Thread] = []
        self._out_lock = threading.Lock()
        self.time_to_ready_s = float("nan")
        self.restarts: dict[str, int] = {}
        """Child name -> how often it was restarted."""
        self._given_up: set[str] = set()
        self._stopping = False
        self._t_start = time.monotonic()
        self._probe_node: Any = None
        self._bound_close = False
        """Whether destroying the probe is bounded (set by :meth:`run`, the launcher as its own process)."""
        self._peers_missing: list[str] = []
        self._peers_checked = False
        self._peers_told = 0.0
        self.supervisor: Supervisor | None = None
        """Probes the nodes once the graph is ready (:meth:`supervise`), unless ``probe_period_s`` is 0."""

    # -- output ---------------------------------------------------------------------------------------------
    def say(self, line: str, prefix: str = "launch") -> None:
        """Print one line with a ``[prefix]``."""
        with self._out_lock:
            self.out.write(f"[{prefix}] {line.rstrip()}\n")
            self.out.flush()

    def _forward(self, name: str, stream: TextIO) -> None:
        for line in stream:
            self.say(line, name)

    # -- start ----------------------------------------------------------------------------------------------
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
        """Child name -> command line; the managed nodes (:data:`LIFECYCLE_NODES`) start unconfigured unless
        ``autostart`` (a restart, into a graph already running)."""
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

    def start(self) -> None:
        """Start every child (each in its own process group)."""
        env = self.env()
        o = self.options
        self._t_start = time.monotonic()
        peers = env.get("ROS_STATIC_PEERS", "")
        self.say(
            f"scenario {o.scenario}, loop mode {o.loop_mode}, domain {o.domain_id}, discovery {o.discovery.upper()}"
            + (f", static peers {peers}" if peers else "")
            + (f", DDS on {self.bound.describe()} only" if self.bound else "")
            + (f", namespace {self.namespace}" if self.namespace != "/" else "")
            + (", single process" if o.single_process else "")
        )
        if o.nodes:
            self.say(
                f"nodes {', '.join(qualified(self.namespace, n) for n in self.nodes)}; "
                + (f"waits for peers {', '.join(self.peers)}" if self.peers else "needs no peer")
            )
        for name, cmd in {**self.commands(), **self.view_command()}.items():
            proc = self._spawn(name, cmd, env)
            self.say(f"started {name} (pid {proc.pid})")

    def _spawn(self, name: str, cmd: list[str], env: dict[str, str]) -> subprocess.Popen[str]:
        proc = subprocess.Popen(
            cmd,
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            text=True,
            bufsize=1,
        )
        self.children[name] = proc  # type: ignore[assignment]
        reader = threading.Thread(target=self._forward, args=(name, proc.stdout), daemon=True, name=f"log-{name}")
        reader.start()
        self._readers.append(reader)
        return proc

    def dead(self) -> list[str]:
        """Children that have exited (a recorder the launcher gave up on is not counted)."""
        return [name for name, p in self.children.items() if p.poll() is not None and name not in self._given_up]

    def supervise_once(self) -> str:
        """Handle children that died on their own: restart those in ``restart`` within the budget.

        Returns the name of a child whose death ends the graph ("" if none).
        """
        self._handle_deaf()
        for name in self.dead():
            code = self.children[name].returncode
            budget = self.options.max_restarts
            if name in self.options.restart and self.restarts.get(name, 0) < budget:
                self.restarts[name] = self.restarts.get(name, 0) + 1
                # the controller (alone or in the graph's process) comes back with its last accepted set
                resume = ["-p", "resume:=true"] if name in ("controller", "graph") else []
                proc = self._spawn(name, self.commands(autostart=True)[name] + resume, self.env())
                self.say(f"{name} died (exit {code}); restarted (pid {proc.pid})")
            elif name == VIEWER:
                self._given_up.add(name)
                self.say(f"{name} died (exit {code}); the graph runs on without the live view")
            elif name == RECORDER:
                self._given_up.add(name)
                why = f"already restarted {budget} times" if name in self.options.restart else "restart is off"
                self.say(f"{name} died (exit {code}); not restarted ({why}): campaigns are no longer recorded")
            else:
                if name in self.options.restart:
                    self.say(f"{name} died (exit {code}); not restarted (already restarted {budget} times)")
                return name
        return ""

    def supervise(self) -> None:
        """Start probing the started nodes (:class:`~ift_ros.ros.tools.supervisor.Supervisor`), unless
        ``probe_period_s`` is 0; :meth:`supervise_once` then restarts the deaf ones."""
        o = self.options
        if not o.probe_period_s or self.supervisor is not None:
            return
        held = {"graph": list(self.nodes)} if o.single_process else {n: [n] for n in self.nodes}
        nodes = {child: [qualified(self.namespace, n) for n in names] for child, names in held.items()}
        self.supervisor = Supervisor(
            self._probe(),
            nodes,
            namespace=self.namespace,
            probe_period_s=o.probe_period_s,
            deaf_after_s=o.deaf_after_s,
            pid_of=self._pid_of,
        )
        self.supervisor.start()

    def _pid_of(self, child: str) -> int | None:
        """The pid of the process ``child`` runs now (None: none runs)."""
        proc = self.children.get(child)
        return proc.pid if proc is not None and proc.poll() is None else None

    def _handle_deaf(self) -> None:
        """Log each deaf or hung node with its state, have its process write its threads' stacks into the log (not a
        stopped one: it runs no handler), and kill it if it is to be restarted (the dead-child handling that follows
        restarts it). A busy node is logged and left running."""
        if self.supervisor is None:
            return
        for v in self.supervisor.verdicts():
            proc = self.children.get(v.child)
            if proc is None or proc.poll() is not None:
                continue
            if not v.restarts:
                self.say(v.describe())
                self.supervisor.say(v.describe())
                continue
            stopped = v.process is not None and v.process.stopped
            budget = self.options.max_restarts
            restart = v.child in self.options.restart and self.restarts.get(v.child, 0) < budget
            why = (
                ""
                if restart
                else (
                    f"; not restarted (already restarted {budget} times)"
                    if v.child in self.options.restart
                    else "; not restarted (restart is off)"
                )
            )
            stacks = "a stopped process writes no stacks" if stopped else "its threads' stacks follow"
            line = f"{v.describe()}; {stacks}" + ("; restarting it" if restart else why)
            self.say(line)
            self.supervisor.say(line)
            if not stopped:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(proc.pid, signal.SIGUSR1)  # faulthandler in every node process (run_nodes)
                time.sleep(DUMP_WAIT_S)
            if restart:  # SIGKILL: the one signal a stopped process takes
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(proc.pid, signal.SIGKILL)
                with contextlib.suppress(subprocess.TimeoutExpired):
                    proc.wait(5.0)

    def _probe(self) -> Any:
        """The launcher's own node on the graph's domain (made once, kept until :meth:`stop` has stopped the
        nodes): it sees services and peers. Hidden (``_`` first), with no parameter services and no rosout.

        Why it is kept: destroying it right after readiness, while the graph's participants were still discovering
        one another, once never returned (rclpy's ``destroy_node`` on the CPU holding the GIL, in a loop of 150
        launch-then-SIGINT cycles): the launcher then runs no Python code at all, so its Ctrl-C never acts."""
        if self._probe_node is None:
            import rclpy
            from rclpy.context import Context
            from rclpy.signals import SignalHandlerOptions

            set_discovery(self.options.discovery, self.options.static_peers, interface=self.options.interface)
            ctx = Context()
            rclpy.init(context=ctx, domain_id=self.options.domain_id, signal_handler_options=SignalHandlerOptions.NO)
            self._probe_node = rclpy.create_node(
                f"_ift_ros_launch_probe_{os.getpid()}",
                context=ctx,
                start_parameter_services=False,
                enable_rosout=False,
            )
        return self._probe_node

    def _close_probe(self) -> None:
        """Destroy the probe; in the launcher's own process (:meth:`run`) within :data:`EXIT_BOUND_S`, past which
        its stacks go to stderr and it exits 1 (faulthandler's watchdog: it fires while a destroy holds the GIL)."""
        import rclpy

        from ift_ros.ros.runtime import bound_exit, cancel_bound_exit

        node, self._probe_node = self._probe_node, None
        if node is not None:
            ctx = node.context
            if self._bound_close:
                bound_exit(EXIT_BOUND_S)
            node.destroy_node()
            rclpy.shutdown(context=ctx)
            if self._bound_close:
                cancel_bound_exit()

    def missing_peers(self) -> list[str]:
        """The peers (:attr:`peers`) not on the graph now, by full name."""
        if not self.peers:
            return []
        seen = {qualified(ns, name) for name, ns in self._probe().get_node_names_and_namespaces()}
        return [p for p in self.peers if p not in seen]

    def check_peers(self) -> list[str]:
        """Tell which peers came or went since the last check, and name the missing ones every
        :data:`PEER_REPORT_S` while any is; returns the missing ones."""
        if not self.peers:
            return []
        missing = self.missing_peers()
        now = time.monotonic()
        came = [p for p in self._peers_missing if p not in missing]
        went = [p for p in missing if p not in self._peers_missing]
        if self._peers_checked and came and missing:  # all up: said once below
            self.say(f"peer{'s' if len(came) > 1 else ''} {', '.join(came)} up")
        if self._peers_checked and went:
            self.say(f"peer{'s' if len(went) > 1 else ''} {', '.join(went)} gone")
        if missing and (not self._peers_checked or went or now - self._peers_told >= PEER_REPORT_S):
            self.say(f"waiting for peers: {', '.join(missing)} missing (started by another launcher)")
            self._peers_told = now
        if not missing and (self._peers_missing or not self._peers_checked):
            self.say(f"{PEERS_LINE} {', '.join(self.peers)} ({time.monotonic() - self._t_start:.2f} s after start)")
        self._peers_missing, self._peers_checked = missing, True
        return missing

    def wait_ready(
        self, timeout_s: float | None = None, *, cancel: StopRequest | threading.Event | None = None
    ) -> float:
        """Wait until the started nodes' services (:attr:`services`) are visible on the domain; returns the time
        since :meth:`start` (s). Peers started elsewhere are not waited for: they are named while missing
        (:meth:`check_peers`).

        Raises
        ------
        RuntimeError
            If a child dies first, the graph is not ready in time, or ``cancel`` is set meanwhile (Ctrl-C while the
            nodes wait for a discovery that does not come).
        """
        t0 = time.monotonic()
        timeout = self.options.ready_timeout_s if timeout_s is None else timeout_s
        node = self._probe()
        while True:
            seen = {name for name, _ in node.get_service_names_and_types()}
            missing = [s for s in self.services if s not in seen]
            if not missing:
                break
            if self.dead():
                raise RuntimeError(f"{', '.join(self.dead())} exited during start-up")
            if time.monotonic() - t0 > timeout:
                raise RuntimeError(f"graph not ready after {timeout:g} s; missing {missing}")
            if cancel is not None and cancel.wait(0.02):
                raise RuntimeError(f"stopped during start-up; missing {missing}")
            time.sleep(0.0 if cancel is not None else 0.02)
        for name in (n for n in self.nodes if n in LIFECYCLE_NODES and not self.options.single_process):
            self.bring_up(name)
        self.time_to_ready_s = time.monotonic() - self._t_start
        part = f", its part: {', '.join(self.nodes)}" if self.options.nodes else ""
        self.say(f"{READY_LINE} {self.time_to_ready_s:.2f} s (domain {self.options.domain_id}{part})")
        self.check_peers()
        return self.time_to_ready_s

    def bring_up(self, name: str) -> None:
        """Take the managed node ``name`` from unconfigured to active through its ``change_state`` service.

        Raises
        ------
        RuntimeError
            If a transition is refused or not answered within :data:`LIFECYCLE_CALL_S`.
        """
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState
        from rclpy.executors import SingleThreadedExecutor

        node = self._probe()
        full = qualified(self.namespace, name)
        client = node.create_client(ChangeState, f"{full}/change_state")
        executor = SingleThreadedExecutor(context=node.context)
        executor.add_node(node)
        t0 = time.monotonic()
        try:
            if not client.wait_for_service(timeout_sec=LIFECYCLE_CALL_S):
                raise RuntimeError(f"{full}/change_state not available")
            for label in LIFECYCLE_BRING_UP:
                future = client.call_async(ChangeState.Request(transition=Transition(label=label)))
                executor.spin_until_future_complete(future, timeout_sec=LIFECYCLE_CALL_S)
                if not future.done():
                    raise RuntimeError(f"{full}: {label} not answered within {LIFECYCLE_CALL_S:g} s")
                if not future.result().success:
                    raise RuntimeError(f"{full}: {label} refused (see its log)")
        finally:
            executor.remove_node(node)
            executor.shutdown(timeout_sec=1.0)
            node.destroy_client(client)
        self.say(f"{full}: {', '.join(LIFECYCLE_BRING_UP)}: active in {1e3 * (time.monotonic() - t0):.0f} ms")

    def __enter__(self) -> Launcher:
        self.start()
        try:
            self.wait_ready()
        except BaseException:
            self.stop()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- stop -----------------------------------------------------------------------------------------------
    def _signal_all(self, sig: int) -> None:
        for p in self.children.values():
            if p.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(p.pid, sig)
                    os.killpg(p.pid, signal.SIGCONT)  # a stopped node (kill -STOP) takes the signal once it runs

    def _wait_all(self, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while any(p.poll() is None for p in self.children.values()):
            if time.monotonic() > deadline:
                return False
            time.sleep(0.02)
        return True

    def stop(self) -> bool:
        """Stop every child: SIGINT, then SIGTERM, then SIGKILL; returns True if SIGINT sufficed."""
        if self._stopping:
            return True
        self._stopping = True
        clean = True
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            self._signal_all(sig)
            if self._wait_all(self.options.stop_timeout_s):
                break
            clean = False
            self.say(
                f"still running after {signal.Signals(sig).name}: {[n for n in self.children if n not in self.dead()]}"
            )
        for p in self.children.values():  # anything a child left in its group
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(p.pid, signal.SIGKILL)
        for r in self._readers:
            r.join(timeout=1.0)
        codes = {name: p.returncode for name, p in self.children.items()}
        self.say(f"stopped {'cleanly' if clean else 'with escalation'}: exit codes {codes}")
        if self.supervisor is not None:
            self.supervisor.stop()
            self.say(f"supervisor: {self.supervisor.summary()}")
        self._close_probe()  # last, the nodes gone: its destroy is the one step that has hung (see _probe)
        return clean

    def run(self, stop: StopRequest | None = None) -> int:
        """Start, wait until ready, then supervise until SIGINT/SIGTERM or a child's death; returns the exit
        code (0 on a requested stop, 1 on a child's death or failed start).

        ``stop`` given, the caller has made the signals set it (:func:`on_stop_signals`, before its imports); a stop
        already asked for starts nothing. Else the signals set one of its own while this runs."""
        self._bound_close = True
        restore = None
        if stop is None:
            stop = StopRequest()
            restore = on_stop_signals(stop)
        if stop.is_set():
            self.say("stop asked for before the start: nothing started")
            if restore is not None:
                restore()
            return 0
        code = 0
        try:
            self.start()
            try:
                self.wait_ready(cancel=stop)
                self.supervise()
            except RuntimeError as exc:
                if not stop.is_set():
                    self.say(f"start failed: {exc}")
                    code = 1
            while not stop.is_set() and code == 0:
                self.check_peers()
                fatal = self.supervise_once()
                if fatal:
                    self.say(f"{fatal} exited unexpectedly (code {self.children[fatal].returncode})")
                    code = 1
                    break
                stop.wait(0.2)
        finally:
            self.stop()
            if restore is not None:
                restore()
        return code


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


def main(argv: Sequence[str] | None = None, stop: StopRequest | None = None, prog: str = "launch.py") -> int:
    """``scripts/launch.py`` (and ``ift-ros launch``, ``prog``): run the graph in the foreground.

    Started by a supervisor that sets ``IFT_ROS_PARENT_PID`` to its own pid (the tests do), the launcher stops the
    graph when that process is gone, so no graph outlives a killed test run.
    """
    from ift_ros.ros.runtime import start_parent_watchdog

    start_parent_watchdog()
    a = parser(prog).parse_args(argv)
    extra = [x for v in a.param for x in ("-p", v)]
    try:
        for f in a.params_file:
            check_params_file(Path(f), scenario=a.scenario)
    except ParamsFileError as exc:
        print(f"launch.py: --params-file refused: {exc}", file=sys.stderr)
        return 2
    try:
        launcher = Launcher(
            LaunchOptions(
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
        )
    except ValueError as exc:
        print(f"launch.py: {exc}", file=sys.stderr)
        return 2
    return launcher.run(stop)


def run_as_process(stop: StopRequest | None = None, argv: Sequence[str] | None = None, prog: str = "launch.py") -> int:
    """``scripts/launch.py`` (or ``ift-ros launch``) as its own process: :func:`main` on ``argv`` (default the
    command line's), with ``kill -USR1`` writing the stacks of its threads to stderr, and :data:`EXIT_BOUND_S` to end
    once its nodes are stopped (not in :func:`main`, which tests call in their own process). ``stop``: set by SIGINT
    and SIGTERM since before the imports (``scripts/launch.py``, ``ift-ros launch``)."""
    from ift_ros.ros.runtime import bound_exit, dump_stacks_on_signal

    dump_stacks_on_signal()
    code = main(argv, stop=stop, prog=prog)
    bound_exit(EXIT_BOUND_S)
    return code

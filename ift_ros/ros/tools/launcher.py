"""Start the graph: its nodes as processes (or one, or a part of them), wait until it is ready, stop it cleanly.

Each node runs as ``python -m ift_ros.ros.nodes.<node>`` in its own process group (so a terminal's Ctrl-C reaches
only the launcher, which then stops the nodes in order), with ``ROS_DOMAIN_ID`` and ``ROS_AUTOMATIC_DISCOVERY_RANGE``
(``LOCALHOST`` unless ``--discovery`` says otherwise) set for it. Their output is forwarded line by line, prefixed
``[stage]``, ``[controller]``...

``--namespace NS`` starts the graph under ``/NS`` (:mod:`ift_ros.ros.names`). ``--nodes stage,controller`` starts
only those (each host of a graph spread over several starts its part); the nodes they need that are not started
here are its peers (:data:`~ift_ros.ros.tools.graph_nodes.NEEDS`), named when it starts, every
:data:`~ift_ros.ros.tools.readiness.PEER_REPORT_S` while missing, and when they come (``peers up: ...``) or go.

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

:class:`Launcher` puts together the parts, each a module of its own: what is started
(:mod:`~ift_ros.ros.tools.graph_nodes`, :mod:`~ift_ros.ros.tools.launch_options`,
:mod:`~ift_ros.ros.tools.launch_plan`), the child processes (:mod:`~ift_ros.ros.tools.child_processes`), what is
done about a child that died or a node found deaf (:mod:`~ift_ros.ros.tools.child_supervision`), readiness and the
peers (:mod:`~ift_ros.ros.tools.readiness`), and the launcher's own node (:mod:`~ift_ros.ros.tools.probe_node`).
``scripts/launch.py`` and ``ift-ros launch`` run it from :mod:`~ift_ros.ros.tools.launch_cli`.
"""

from __future__ import annotations

import math
import subprocess
import sys
import threading
import time
from typing import TextIO

from ift_ros.ros.interface_profile import check_interface
from ift_ros.ros.names import qualified
from ift_ros.ros.tools.child_processes import ChildProcesses
from ift_ros.ros.tools.child_supervision import ChildSupervision
from ift_ros.ros.tools.discovery import set_discovery
from ift_ros.ros.tools.graph_nodes import LIFECYCLE_NODES
from ift_ros.ros.tools.launch_options import LaunchOptions, check_options
from ift_ros.ros.tools.launch_plan import LaunchPlan
from ift_ros.ros.tools.probe_node import ProbeNode
from ift_ros.ros.tools.readiness import READY_LINE, PeerReport, bring_up, missing_peers, wait_for_services
from ift_ros.ros.tools.stop_request import StopRequest, on_stop_signals


class Launcher:
    """The running graph: child processes, their log forwarding, readiness, supervision, shutdown.

    Parameters
    ----------
    options : LaunchOptions
        Checked here (:func:`~ift_ros.ros.tools.launch_options.check_options`, then the interface DDS is bound to).
    out : file, optional
        Where prefixed log lines go (default ``sys.stdout``).

    Attributes
    ----------
    options : LaunchOptions
    plan : LaunchPlan
        What is started: the nodes, each child's command line and environment, the services readiness waits for, the
        peers.
    supervision : ChildSupervision
        The restarts (``supervision.restarts``: child name -> how often) and, once :meth:`supervise` ran, the
        supervisor.
    time_to_ready_s : float
        From :meth:`start` to ready, s (NaN until :meth:`wait_ready` returned).
    """

    def __init__(self, options: LaunchOptions, *, out: TextIO | None = None) -> None:
        check_options(options)
        self.bound = None
        if options.interface:  # InterfaceError is a ValueError: the graph is not opened
            set_discovery(options.discovery, options.static_peers, {}, interface=options.interface)
            self.bound = check_interface(options.interface, options.static_peers)
        self.options = options
        self.plan = LaunchPlan(options)
        self.out = out or sys.stdout
        self._out_lock = threading.Lock()
        self._children = ChildProcesses(self.say)
        self.supervision = ChildSupervision(
            self._children,
            restart=options.restart,
            max_restarts=options.max_restarts,
            respawn=self._respawn,
            say=self.say,
        )
        self._probe = ProbeNode(options)
        self._peers = PeerReport(self.plan.peers, self.say)
        self.time_to_ready_s = math.nan
        self._stopping = False
        self._t_start = time.monotonic()

    @property
    def children(self) -> dict[str, subprocess.Popen[str]]:
        """Child name -> the process it runs now."""
        return self._children.procs

    def dead(self) -> list[str]:
        """Children that have exited (a recorder or view the launcher gave up on is not counted)."""
        return self._children.dead()

    def say(self, line: str, prefix: str = "launch") -> None:
        """Print one line with a ``[prefix]``."""
        with self._out_lock:
            self.out.write(f"[{prefix}] {line.rstrip()}\n")
            self.out.flush()

    # -- start ----------------------------------------------------------------------------------------------
    def start(self) -> None:
        """Start every child (each in its own process group)."""
        env = self.plan.env()
        o = self.options
        ns = self.plan.namespace
        self._t_start = time.monotonic()
        peers = env.get("ROS_STATIC_PEERS", "")
        self.say(
            f"scenario {o.scenario}, loop mode {o.loop_mode}, domain {o.domain_id}, discovery {o.discovery.upper()}"
            + (f", static peers {peers}" if peers else "")
            + (f", DDS on {self.bound.describe()} only" if self.bound else "")
            + (f", namespace {ns}" if ns != "/" else "")
            + (", single process" if o.single_process else "")
        )
        if o.nodes:
            self.say(
                f"nodes {', '.join(qualified(ns, n) for n in self.plan.nodes)}; "
                + (f"waits for peers {', '.join(self.plan.peers)}" if self.plan.peers else "needs no peer")
            )
        for name, cmd in {**self.plan.commands(), **self.plan.view_command()}.items():
            proc = self._children.spawn(name, cmd, env)
            self.say(f"started {name} (pid {proc.pid})")

    def _respawn(self, name: str, extra: list[str]) -> int:
        """Start the child ``name`` again, into the graph already running, with ``extra`` arguments; its pid."""
        return self._children.spawn(name, self.plan.commands(autostart=True)[name] + extra, self.plan.env()).pid

    def wait_ready(
        self, timeout_s: float | None = None, *, cancel: StopRequest | threading.Event | None = None
    ) -> float:
        """Wait until the started nodes' services (``plan.services``) are visible on the domain, then bring the
        managed nodes up; returns the time since :meth:`start` (s). Peers started elsewhere are not waited for: they
        are named while missing (:meth:`check_peers`).

        Raises
        ------
        RuntimeError
            If a child dies first, the graph is not ready in time, ``cancel`` is set meanwhile (Ctrl-C while the
            nodes wait for a discovery that does not come), or a managed node is not brought up.
        """
        t0 = time.monotonic()
        timeout = self.options.ready_timeout_s if timeout_s is None else timeout_s
        wait_for_services(
            self._probe.get(), self.plan.services, dead=self.dead, timeout_s=timeout, started_s=t0, cancel=cancel
        )
        for name in (n for n in self.plan.nodes if n in LIFECYCLE_NODES and not self.options.single_process):
            bring_up(self._probe.get(), qualified(self.plan.namespace, name), self.say)
        self.time_to_ready_s = time.monotonic() - self._t_start
        part = f", its part: {', '.join(self.plan.nodes)}" if self.options.nodes else ""
        self.say(f"{READY_LINE} {self.time_to_ready_s:.2f} s (domain {self.options.domain_id}{part})")
        self.check_peers()
        return self.time_to_ready_s

    def check_peers(self) -> list[str]:
        """Tell which peers came or went since the last check, and name the missing ones every
        :data:`~ift_ros.ros.tools.readiness.PEER_REPORT_S` while any is; returns the missing ones."""
        if not self.plan.peers:
            return []
        missing = missing_peers(self._probe.get(), self.plan.peers)
        self._peers.update(missing, now_s=time.monotonic(), started_s=self._t_start)
        return missing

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

    # -- supervise ------------------------------------------------------------------------------------------
    def supervise(self) -> None:
        """Start probing the started nodes (:class:`~ift_ros.ros.tools.supervisor.Supervisor`), unless
        ``probe_period_s`` is 0; :meth:`supervise_once` then restarts the deaf ones."""
        o = self.options
        if not o.probe_period_s or self.supervision.supervisor is not None:
            return
        self.supervision.start_probing(
            self._probe.get(),
            self.plan.held,
            namespace=self.plan.namespace,
            probe_period_s=o.probe_period_s,
            deaf_after_s=o.deaf_after_s,
        )

    def supervise_once(self) -> str:
        """Handle deaf, hung and busy nodes and children that died on their own
        (:meth:`~ift_ros.ros.tools.child_supervision.ChildSupervision.once`); returns the name of a child whose death
        ends the graph ("" if none)."""
        return self.supervision.once()

    # -- stop -----------------------------------------------------------------------------------------------
    def stop(self) -> bool:
        """Stop every child: SIGINT, then SIGTERM, then SIGKILL; returns True if SIGINT sufficed."""
        if self._stopping:
            return True
        self._stopping = True
        clean = self._children.stop(self.options.stop_timeout_s)
        self.supervision.stop()
        self._probe.close()  # last, the nodes gone: its destroy is the one step that has hung (see ProbeNode)
        return clean

    def run(self, stop: StopRequest | None = None) -> int:
        """Start, wait until ready, then supervise until SIGINT/SIGTERM or a child's death; returns the exit
        code (0 on a requested stop, 1 on a child's death or failed start).

        ``stop`` given, the caller has made the signals set it (:func:`on_stop_signals`, before its imports); a stop
        already asked for starts nothing. Else the signals set one of its own while this runs."""
        self._probe.bound_close = True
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
                    self.say(f"{fatal} exited unexpectedly (code {self._children.exit_code(fatal)})")
                    code = 1
                    break
                stop.wait(0.2)
        finally:
            self.stop()
            if restore is not None:
                restore()
        return code

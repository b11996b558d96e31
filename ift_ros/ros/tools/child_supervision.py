"""What a launcher does about its running children: a child that died on its own is restarted if it is in
``restart`` and within ``max_restarts`` (the recorder and the live view are otherwise given up on, and the graph goes
on; any other ends the graph), and a node the :class:`~ift_ros.ros.tools.supervisor.Supervisor` finds deaf or hung is
logged with its state, has its threads' stacks written to the log and is killed so that it is restarted the same way;
a busy one is logged and left running.

:class:`ChildSupervision` decides and says; the processes (:class:`~ift_ros.ros.tools.child_processes.ChildProcesses`),
the restart and the supervisor are given, so a test drives it with stand-ins.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol

from ift_ros.ros.tools.graph_nodes import RECORDER, VIEWER
from ift_ros.ros.tools.supervisor import Supervisor, Verdict

RESUMING = ("controller", "graph")
"""The children that hold the controller (alone or in the graph's process): restarted, they resume its last
accepted set (``resume:=true``)."""


class Children(Protocol):
    """What :class:`ChildSupervision` asks of the child processes
    (:class:`~ift_ros.ros.tools.child_processes.ChildProcesses`)."""

    def dead(self) -> list[str]: ...

    def give_up(self, name: str) -> None: ...

    def exit_code(self, name: str) -> int | None: ...

    def pid_of(self, name: str) -> int | None: ...

    def dump_stacks(self, name: str) -> None: ...

    def kill(self, name: str) -> None: ...


class Probing(Protocol):
    """What :class:`ChildSupervision` asks of the supervisor (:class:`~ift_ros.ros.tools.supervisor.Supervisor`)."""

    def verdicts(self) -> list[Verdict]: ...

    def say(self, line: str) -> None: ...

    def summary(self) -> str: ...

    def stop(self) -> None: ...


class ChildSupervision:
    """Restarts, give-ups and the verdicts on deaf, hung and busy nodes, for one launcher's children.

    Parameters
    ----------
    children : Children
        The child processes.
    restart : sequence of str
        The children restarted when they die on their own or are found deaf or hung.
    max_restarts : int
        Restarts per child before it is given up on.
    respawn : callable
        ``respawn(name, extra)`` starts the child ``name`` again, into the graph already running, with the extra
        arguments ``extra``; returns its pid.
    say : callable
        ``say(line)``: one line of the launcher's log.

    Attributes
    ----------
    restarts : dict of str to int
        Child name -> how often it was restarted.
    supervisor : Probing or None
        Probes the nodes once the graph is ready (:meth:`start_probing`); None: no probing.
    """

    def __init__(
        self,
        children: Children,
        *,
        restart: Sequence[str],
        max_restarts: int,
        respawn: Callable[[str, list[str]], int],
        say: Callable[[str], None],
    ) -> None:
        self._children = children
        self._restart = tuple(restart)
        self._max_restarts = max_restarts
        self._respawn = respawn
        self._say = say
        self.restarts: dict[str, int] = {}
        self.supervisor: Probing | None = None

    def start_probing(
        self,
        node: Any,
        nodes: Mapping[str, Sequence[str]],
        *,
        namespace: str,
        probe_period_s: float,
        deaf_after_s: float,
    ) -> None:
        """Probe ``nodes`` (child -> the full names of its nodes) from the launcher's probe node ``node`` (the bounds
        in s: see :class:`~ift_ros.ros.tools.supervisor.Supervisor`), a silent node judged by its process's pid."""
        supervisor = Supervisor(
            node,
            nodes,
            namespace=namespace,
            probe_period_s=probe_period_s,
            deaf_after_s=deaf_after_s,
            pid_of=self._children.pid_of,
        )
        self.supervisor = supervisor
        supervisor.start()

    def stop(self) -> None:
        """Stop probing, and say what the probes did."""
        if self.supervisor is not None:
            self.supervisor.stop()
            self._say(f"supervisor: {self.supervisor.summary()}")

    def _may_restart(self, name: str) -> bool:
        return name in self._restart and self.restarts.get(name, 0) < self._max_restarts

    def once(self) -> str:
        """Handle the verdicts on deaf, hung and busy nodes, then the children that died on their own: restart those
        in ``restart`` within the budget.

        Returns
        -------
        str
            The name of a child whose death ends the graph ("" if none).
        """
        self._handle_verdicts()
        for name in self._children.dead():
            code = self._children.exit_code(name)
            budget = self._max_restarts
            if self._may_restart(name):
                self.restarts[name] = self.restarts.get(name, 0) + 1
                # the controller (alone or in the graph's process) comes back with its last accepted set
                resume = ["-p", "resume:=true"] if name in RESUMING else []
                pid = self._respawn(name, resume)
                self._say(f"{name} died (exit {code}); restarted (pid {pid})")
            elif name == VIEWER:
                self._children.give_up(name)
                self._say(f"{name} died (exit {code}); the graph runs on without the live view")
            elif name == RECORDER:
                self._children.give_up(name)
                why = f"already restarted {budget} times" if name in self._restart else "restart is off"
                self._say(f"{name} died (exit {code}); not restarted ({why}): campaigns are no longer recorded")
            else:
                if name in self._restart:
                    self._say(f"{name} died (exit {code}); not restarted (already restarted {budget} times)")
                return name
        return ""

    def _handle_verdicts(self) -> None:
        """Log each deaf or hung node with its state, have its process write its threads' stacks into the log (not a
        stopped one: it runs no handler), and kill it if it is to be restarted (the dead-child handling that follows
        restarts it). A busy node is logged and left running."""
        if self.supervisor is None:
            return
        for v in self.supervisor.verdicts():
            if self._children.pid_of(v.child) is None:  # its process has ended: the dead-child handling's
                continue
            if not v.restarts:
                self._say(v.describe())
                self.supervisor.say(v.describe())
                continue
            stopped = v.process is not None and v.process.stopped
            budget = self._max_restarts
            restart = self._may_restart(v.child)
            why = (
                ""
                if restart
                else (
                    f"; not restarted (already restarted {budget} times)"
                    if v.child in self._restart
                    else "; not restarted (restart is off)"
                )
            )
            stacks = "a stopped process writes no stacks" if stopped else "its threads' stacks follow"
            line = f"{v.describe()}; {stacks}" + ("; restarting it" if restart else why)
            self._say(line)
            self.supervisor.say(line)
            if not stopped:
                self._children.dump_stacks(v.child)
            if restart:
                self._children.kill(v.child)

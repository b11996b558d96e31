"""A launcher's child processes: each started in a process group of its own (a terminal's Ctrl-C reaches only the
launcher), its output forwarded line by line under its name, and all of them stopped by escalation."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import threading
import time
from collections.abc import Callable
from typing import TextIO

DUMP_WAIT_S = 0.5
"""How long a deaf node is given to write its threads' stacks (``kill -USR1``) before it is killed, s."""

KILL_WAIT_S = 5.0
"""How long a killed child is waited for, s."""


class ChildProcesses:
    """The children by name, the process each runs now.

    Parameters
    ----------
    say : callable
        ``say(line, prefix)``: one line of the launcher's log; a child's output goes there under its name.

    Attributes
    ----------
    procs : dict of str to subprocess.Popen
        Child name -> the process it runs now (a restart replaces it).
    """

    def __init__(self, say: Callable[[str, str], None]) -> None:
        self._say = say
        self.procs: dict[str, subprocess.Popen[str]] = {}
        self._readers: list[threading.Thread] = []
        self._given_up: set[str] = set()

    def _forward(self, name: str, stream: TextIO) -> None:
        for line in stream:
            self._say(line, name)

    def spawn(self, name: str, cmd: list[str], env: dict[str, str]) -> subprocess.Popen[str]:
        """Start ``cmd`` as the child ``name`` (replacing the process it ran) in a new POSIX session (setsid)."""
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
        self.procs[name] = proc
        reader = threading.Thread(target=self._forward, args=(name, proc.stdout), daemon=True, name=f"log-{name}")
        reader.start()
        self._readers.append(reader)
        return proc

    def dead(self) -> list[str]:
        """Children that have exited (one given up on, :meth:`give_up`, is not counted)."""
        return [name for name, p in self.procs.items() if p.poll() is not None and name not in self._given_up]

    def give_up(self, name: str) -> None:
        """No longer count the exited child ``name`` as dead: the graph goes on without it."""
        self._given_up.add(name)

    def exit_code(self, name: str) -> int | None:
        """The exit code of ``name``'s process (None while it runs; ``-N``: ended by signal N)."""
        return self.procs[name].returncode

    def pid_of(self, name: str) -> int | None:
        """The pid of the process ``name`` runs now (None: none runs)."""
        proc = self.procs.get(name)
        return proc.pid if proc is not None and proc.poll() is None else None

    def dump_stacks(self, name: str) -> None:
        """Have ``name``'s process write its threads' stacks to its output (``kill -USR1``: faulthandler in every
        node process), and give it :data:`DUMP_WAIT_S` to."""
        with contextlib.suppress(ProcessLookupError):
            os.kill(self.procs[name].pid, signal.SIGUSR1)
        time.sleep(DUMP_WAIT_S)

    def kill(self, name: str) -> None:
        """SIGKILL to ``name``'s process group (the one signal a stopped process takes), then wait for it up to
        :data:`KILL_WAIT_S`."""
        proc = self.procs[name]
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(KILL_WAIT_S)

    def _signal_all(self, sig: int) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(p.pid, sig)
                    os.killpg(p.pid, signal.SIGCONT)  # a stopped node (kill -STOP) takes the signal once it runs

    def _wait_all(self, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while any(p.poll() is None for p in self.procs.values()):
            if time.monotonic() > deadline:
                return False
            time.sleep(0.02)
        return True

    def stop(self, timeout_s: float) -> bool:
        """Stop every child: SIGINT, then SIGTERM, then SIGKILL, each given ``timeout_s``; then SIGKILL to whatever
        a child left in its group. Says the exit codes; returns True if SIGINT sufficed."""
        clean = True
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            self._signal_all(sig)
            if self._wait_all(timeout_s):
                break
            clean = False
            self._say(
                f"still running after {signal.Signals(sig).name}: {[n for n in self.procs if n not in self.dead()]}",
                "launch",
            )
        for p in self.procs.values():  # anything a child left in its group
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(p.pid, signal.SIGKILL)
        for r in self._readers:
            r.join(timeout=1.0)
        codes = {name: p.returncode for name, p in self.procs.items()}
        self._say(f"stopped {'cleanly' if clean else 'with escalation'}: exit codes {codes}", "launch")
        return clean

"""Tell a hung node process from a busy one by what its process does (``/proc/PID/stat``).

A node that stops beating and answers no probe is one of three things, and only its process can say which:

* **dead**: the process ended (the launcher sees its exit code) or is a zombie: not judged here;
* **busy**: the process still uses CPU time (a long computation that holds the interpreter): left running;
* **hung**: the process lives but makes no progress: stopped (state ``T``: ``kill -STOP``, a terminal's Ctrl-Z), or
  using no CPU time (less than :data:`HUNG_CPU_FRACTION` of a core) while it neither beats nor answers. The
  supervisor restarts it as it restarts a deaf node; a stopped process takes no signal but SIGKILL.

A process stopped by a debugger (state ``t``, tracing stop) is left alone: someone is looking at it.

:class:`ProcessWatch` keeps one process's readings; :func:`judge` is the verdict, from the readings and how long the
node has been silent, with no clock or ``/proc`` of its own (tests feed it synthetic readings).
"""

from __future__ import annotations

import os
from collections import deque
from dataclasses import dataclass, field

HUNG_CPU_FRACTION = 0.005
"""A silent process that used less than this fraction of one core over the bound is hung, not busy (below what an
idle node uses while it beats: about 1 % of a core, docs/supervision.md's probe cost)."""

STOPPED = "T"
"""``/proc/PID/stat`` state of a process stopped by a signal (SIGSTOP, SIGTSTP)."""
TRACED = "t"
"""State of a process stopped by a debugger (ptrace)."""
ENDED = ("Z", "X")
"""States of a process that has ended (zombie, dead)."""

BUSY, HUNG = "busy", "hung"


@dataclass(frozen=True)
class ProcReading:
    """One reading of ``/proc/PID/stat``.

    Attributes
    ----------
    t_s : float
        When it was read (monotonic), s.
    state : str
        The one-letter process state (``R``, ``S``, ``D``, ``T``, ``t``, ``Z``, ...).
    cpu_s : float
        CPU time used so far, user plus system, s.
    """

    t_s: float
    state: str
    cpu_s: float


def parse_stat(text: str, t_s: float, ticks_per_s: float) -> ProcReading:
    """A ``/proc/PID/stat`` line as a :class:`ProcReading` read at ``t_s``; ``ticks_per_s``: ``SC_CLK_TCK``.

    The command name (field 2) is in parentheses and may hold spaces and parentheses itself: the fields are counted
    from the last ``)``.

    Raises
    ------
    ValueError
        For a line that is not a stat line.
    """
    head, sep, rest = text.rpartition(")")
    fields = rest.split()
    if not sep or "(" not in head or len(fields) < 13:
        raise ValueError(f"not a /proc/PID/stat line: {text[:80]!r}")
    utime, stime = int(fields[11]), int(fields[12])  # fields 14 and 15 of proc(5)
    return ProcReading(t_s, fields[0], (utime + stime) / ticks_per_s)


def read_proc(pid: int, t_s: float) -> ProcReading | None:
    """The reading of process ``pid`` now (at ``t_s``), or None if there is no such process."""
    try:
        with open(f"/proc/{pid}/stat", encoding="utf-8", errors="replace") as f:
            text = f.read()
    except OSError:
        return None
    return parse_stat(text, t_s, float(os.sysconf("SC_CLK_TCK")))


@dataclass
class ProcessWatch:
    """One process's readings over the last ``keep_s`` seconds, and since when it has been stopped.

    Attributes
    ----------
    pid : int
    keep_s : float
        How far back readings are kept, s (the bound a verdict looks over).
    stopped_since_s : float or None
        The first reading of the stop that lasts (None: not stopped at the last reading).
    """

    pid: int
    keep_s: float
    stopped_since_s: float | None = None
    readings: deque[ProcReading] = field(default_factory=deque)

    def add(self, reading: ProcReading | None) -> None:
        """Keep ``reading`` (None: the process was not there; readings are dropped)."""
        if reading is None:
            self.readings.clear()
            self.stopped_since_s = None
            return
        if reading.state == STOPPED:
            if self.stopped_since_s is None:
                self.stopped_since_s = reading.t_s
        else:
            self.stopped_since_s = None
        self.readings.append(reading)
        # keep one reading at or before the window's start, so that the window is covered
        while len(self.readings) > 1 and self.readings[1].t_s <= reading.t_s - self.keep_s:
            self.readings.popleft()

    @property
    def last(self) -> ProcReading | None:
        return self.readings[-1] if self.readings else None


@dataclass(frozen=True)
class ProcessVerdict:
    """What a silent node's process is doing.

    Attributes
    ----------
    kind : {"busy", "hung"}
    cause : str
        For the log: ``"stopped (SIGSTOP) for 10.2 s"``, ``"no progress: 0.01 s of CPU time in the last 10.0 s
        (state S)"``, ``"it used 3.10 s of CPU time in the last 10.0 s (state R)"``.
    stopped : bool
        Hung because stopped: it takes no signal but SIGKILL, and writes no stacks.
    """

    kind: str
    cause: str
    stopped: bool = False


def judge(watch: ProcessWatch, *, silent_s: float, bound_s: float) -> ProcessVerdict | None:
    """The verdict on a node whose process ``watch`` follows, silent (no heartbeat, no answer) for ``silent_s``:
    None while it has been silent for less than ``bound_s`` or the readings cannot tell (no process: dead, the
    launcher's; a zombie; a debugger's stop; readings not yet covering ``bound_s``)."""
    last = watch.last
    if last is None or silent_s < bound_s or last.state in ENDED or last.state == TRACED:
        return None
    if last.state == STOPPED:
        assert watch.stopped_since_s is not None
        stopped_s = last.t_s - watch.stopped_since_s
        if stopped_s < bound_s:
            return None
        return ProcessVerdict(HUNG, f"stopped (SIGSTOP) for {min(stopped_s, silent_s):.1f} s", stopped=True)
    first = watch.readings[0]
    span_s = last.t_s - first.t_s
    if span_s < bound_s:
        return None
    used_s = last.cpu_s - first.cpu_s
    if used_s < HUNG_CPU_FRACTION * span_s:
        cause = f"no progress: {used_s:.2f} s of CPU time in the last {span_s:.1f} s (state {last.state})"
        return ProcessVerdict(HUNG, cause)
    return ProcessVerdict(BUSY, f"it used {used_s:.2f} s of CPU time in the last {span_s:.1f} s (state {last.state})")

"""A silent node's process judged from its ``/proc/PID/stat`` readings: stopped for the bound is hung, no CPU time
for the bound is hung, CPU time used is busy, and what cannot tell (too short, a debugger's stop, a zombie, no
process) gives no verdict. The readings are synthetic (hand-worked CPU times), but for the stat line parsed from this
process (checked against ``os.times``) and a real child stopped with SIGSTOP."""

from __future__ import annotations

import os
import signal
import subprocess
import time

import pytest

from ift_ros.ros.tools.hung import (
    BUSY,
    HUNG,
    ProcessWatch,
    ProcReading,
    judge,
    parse_stat,
    read_proc,
)

BOUND_S = 10.0
TICK = 100.0
"""Clock ticks a second in the synthetic lines."""


def _watch(states: str, cpu_s: list[float], period_s: float = 1.0) -> ProcessWatch:
    """A watch fed one reading a period, the i-th in state ``states[i]`` with CPU time ``cpu_s[i]``."""
    w = ProcessWatch(pid=1234, keep_s=BOUND_S)
    for i, (state, cpu) in enumerate(zip(states, cpu_s, strict=True)):
        w.add(ProcReading(100.0 + i * period_s, state, cpu))
    return w


def test_a_stat_line_is_read_past_a_command_name_with_spaces_and_parentheses() -> None:
    line = "4242 (python3 (x) y) T 1 4242 4242 0 -1 4194560 100 0 0 0 250 75 0 0 20 0 9 0 5000 0 0\n"
    r = parse_stat(line, 7.0, TICK)
    assert (r.t_s, r.state, r.cpu_s) == (7.0, "T", 3.25)  # (250 + 75) ticks / 100
    with pytest.raises(ValueError, match="not a /proc/PID/stat line"):
        parse_stat("4242 python3 S 1", 7.0, TICK)


def test_this_process_reads_as_running_with_the_cpu_time_os_times_says() -> None:
    t = os.times()
    r = read_proc(os.getpid(), time.monotonic())
    assert r is not None and r.state in ("R", "S")
    assert r.cpu_s == pytest.approx(t.user + t.system, abs=0.05)


def test_no_such_process_reads_as_none() -> None:
    child = subprocess.Popen(["true"])
    child.wait()
    assert read_proc(child.pid, 0.0) is None


def test_stopped_for_the_bound_is_hung_and_named_stopped() -> None:
    w = _watch("S" + "T" * 11, [1.0] * 12)  # stopped from t = 101 to t = 111
    v = judge(w, silent_s=10.5, bound_s=BOUND_S)
    assert v is not None and v.kind == HUNG and v.stopped
    assert v.cause == "stopped (SIGSTOP) for 10.0 s"


def test_stopped_less_than_the_bound_is_no_verdict_yet() -> None:
    w = _watch("S" * 5 + "T" * 9, [1.0] * 14)  # stopped 8 s, silent 12 s (it had hung before, running)
    assert judge(w, silent_s=12.0, bound_s=BOUND_S) is None


def test_a_stop_that_ended_starts_again_from_its_next_stop() -> None:
    w = _watch("T" * 8 + "S" + "T" * 4, [1.0] * 13)
    assert w.stopped_since_s == 109.0
    assert judge(w, silent_s=30.0, bound_s=BOUND_S) is None


def test_no_cpu_time_for_the_bound_is_hung() -> None:
    w = _watch("S" * 12, [2.0 + 0.001 * i for i in range(12)])  # 0.011 s of CPU in 11 s: 0.1 % of a core
    v = judge(w, silent_s=10.2, bound_s=BOUND_S)
    assert v is not None and v.kind == HUNG and not v.stopped
    assert v.cause == "no progress: 0.01 s of CPU time in the last 10.0 s (state S)"


def test_cpu_time_used_while_silent_is_busy() -> None:
    w = _watch("R" * 12, [2.0 + 0.9 * i for i in range(12)])  # 90 % of a core
    v = judge(w, silent_s=15.0, bound_s=BOUND_S)
    assert v is not None and v.kind == BUSY
    assert v.cause == "it used 9.00 s of CPU time in the last 10.0 s (state R)"


def test_the_cpu_bound_is_half_a_percent_of_a_core() -> None:
    # 10 s window: 0.05 s is the boundary (0.04 hung, 0.06 busy)
    hung = judge(_watch("S" * 11, [0.004 * i for i in range(11)]), silent_s=11.0, bound_s=BOUND_S)
    busy = judge(_watch("S" * 11, [0.006 * i for i in range(11)]), silent_s=11.0, bound_s=BOUND_S)
    assert hung is not None and hung.kind == HUNG
    assert busy is not None and busy.kind == BUSY


@pytest.mark.parametrize(
    ("states", "silent_s", "why"),
    [
        ("S" * 12, 9.9, "silent less than the bound"),
        ("T" * 12, 9.9, "stopped, but silent less than the bound"),
        ("S" * 8, 12.0, "readings over 7 s only (the watch began late)"),
        ("t" * 12, 30.0, "a debugger's stop: someone is looking at it"),
        ("S" * 11 + "Z", 30.0, "a zombie: dead, the launcher's"),
    ],
)
def test_what_cannot_tell_gives_no_verdict(states: str, silent_s: float, why: str) -> None:
    w = _watch(states, [1.0] * len(states))
    assert judge(w, silent_s=silent_s, bound_s=BOUND_S) is None, why


def test_a_process_gone_drops_its_readings() -> None:
    w = _watch("T" * 12, [1.0] * 12)
    w.add(None)
    assert w.last is None and w.stopped_since_s is None
    assert judge(w, silent_s=30.0, bound_s=BOUND_S) is None


def test_the_watch_keeps_one_reading_before_the_window() -> None:
    w = _watch("S" * 30, [0.0] * 30)
    assert w.readings[0].t_s == 119.0 and w.readings[-1].t_s == 129.0


def test_a_real_child_stopped_with_sigstop_reads_as_stopped() -> None:
    child = subprocess.Popen(["sleep", "60"])
    try:

        def state() -> str:
            r = read_proc(child.pid, time.monotonic())
            return r.state if r is not None else ""

        deadline = time.monotonic() + 10.0
        while state() != "S" and time.monotonic() < deadline:
            time.sleep(0.01)
        os.kill(child.pid, signal.SIGSTOP)
        while state() != "T" and time.monotonic() < deadline:
            time.sleep(0.01)
        assert state() == "T"
        os.kill(child.pid, signal.SIGCONT)
        while state() == "T" and time.monotonic() < deadline:
            time.sleep(0.01)
        assert state() in ("S", "R")  # woken: running a moment, then asleep again
    finally:
        child.kill()
        child.wait()

"""The stage's run loop: one experiment on a testbed, paced to the wall clock, its samples handed out as telemetry
in batches, stopped between batches when asked.

Two ways in. :meth:`StageLoop.embedded` runs the compiled loop (the whole trace at once, as a servo target does),
then hands the trace out batch by batch, each held back until its last sample's time has come; a stop cuts the
trace before the first batch not yet handed out (those samples have not happened yet). :meth:`StageLoop.stepped`
runs a loop that reports each sample as it happens (``run(on_sample)``: lockstep), gathers the samples into
batches and paces each one; a stop raises :class:`StoppedError` out of the loop. No ROS here: what sends a batch is the
``publish`` the loop is given.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

from ift_ros.core.emulate.testbed import SimulatedTestbed
from ift_ros.core.emulate.trace import TRACE_SIGNALS, Trace
from ift_ros.core.model.lti import FloatArray
from ift_ros.core.model.trajectories import JerkProfile

Publish = Callable[[int, int, float, Any, Any, Any, Any], bool]
"""``publish(experiment_id, first_index, ts_s, r_m, y_m, e_m, force_n) -> sent``: one telemetry batch (arrays or
lists of one length), True when it was sent (False: nobody listens)."""
OnSample = Callable[[int, float, float, float, float], None]
"""``on_sample(k, r_m, y_m, e_m, force_n)``: called by a stepped loop after sample ``k``."""


def cut(trace: Trace, n: int, message: str) -> Trace:
    """The first ``n`` samples of ``trace``, marked aborted with ``message``."""
    return replace(
        trace, **{name: getattr(trace, name)[:n] for name in TRACE_SIGNALS}, status="aborted", message=message
    )


class Pacer:
    """Holds sample ``k`` back until ``(k + 1) ts / rtf`` after the start (``rtf = 0``: never waits); a wait that
    finds itself more than one period late is a missed deadline (``missed``).

    Parameters
    ----------
    ts_s : float
        Sampling period, s.
    rtf : float
        Real-time factor: 1 runs at the wall clock's pace, 0 as fast as possible.
    """

    def __init__(self, ts_s: float, rtf: float) -> None:
        self.period_s = ts_s / rtf if rtf > 0.0 else 0.0
        self.t0 = time.perf_counter()
        self.missed = 0

    def wait(self, k: int) -> None:
        """Return once sample ``k``'s time has come."""
        if self.period_s:
            delay = self.t0 + (k + 1) * self.period_s - time.perf_counter()
            if delay > 0.0:
                time.sleep(delay)
            elif delay < -self.period_s:
                self.missed += 1


class StoppedError(Exception):
    """A stepped experiment stopped by the loop's stop event after sample ``sample`` (its ``str``)."""

    def __init__(self, sample: int) -> None:
        super().__init__(sample)
        self.sample = sample


@dataclass(frozen=True)
class LoopRun:
    """One experiment as the loop ran it.

    Attributes
    ----------
    trace : Trace
        Cut short when ``stopped``.
    wall_s : float
        Wall-clock time from the loop's start to its end, s.
    telemetry : int
        Telemetry batches sent.
    missed : int
        Missed deadlines (:class:`Pacer`).
    stopped : bool
        Whether the stop event cut the trace.
    """

    trace: Trace
    wall_s: float
    telemetry: int
    missed: int
    stopped: bool


class StageLoop:
    """The run loop of one experiment at a time (see the module docstring).

    Parameters
    ----------
    publish : callable
        Sends one telemetry batch (:data:`Publish`).
    stop : threading.Event
        Set: the experiment in flight stops (at its next batch, embedded; at its next sample, stepped).
    state : callable
        The stage's state, named in the message of a trace a stop cut.
    """

    def __init__(self, publish: Publish, stop: threading.Event, state: Callable[[], str]) -> None:
        self._publish = publish
        self._stop = stop
        self._state = state

    def embedded(
        self,
        testbed: SimulatedTestbed,
        *,
        experiment_id: int,
        kind: str,
        u_aux_m: FloatArray | None,
        duration_s: float | None,
        reference: bool,
        trajectory: JerkProfile | None,
        rtf: float,
        batch: int,
    ) -> LoopRun:
        """Run one experiment on ``testbed`` (arguments as :meth:`SimulatedTestbed.run`) and hand it out in
        telemetry batches of ``batch`` samples, paced at real-time factor ``rtf``."""
        ts = testbed.stage.ts_s
        pacer = Pacer(ts, rtf)
        trace = testbed.run(
            experiment_id=experiment_id,
            kind=kind,
            u_aux_m=u_aux_m,
            duration_s=duration_s,
            reference=reference,
            trajectory=trajectory,
        )
        sent, stopped = 0, False
        for i0 in range(0, len(trace), batch):
            if self._stop.is_set():  # the samples after i0 have not happened yet (paced): cut them
                trace = cut(trace, i0, f"stopped: the stage was deactivated ({self._state()}) at sample {i0}")
                stopped = True
                break
            i1 = min(i0 + batch, len(trace))
            pacer.wait(i1 - 1)
            sent += self._publish(
                experiment_id, i0, ts, trace.r_m[i0:i1], trace.y_m[i0:i1], trace.e_m[i0:i1], trace.force_n[i0:i1]
            )
        return LoopRun(trace, time.perf_counter() - pacer.t0, sent, pacer.missed, stopped)

    def stepped(
        self, run: Callable[[OnSample], Trace], *, experiment_id: int, ts_s: float, rtf: float, batch: int
    ) -> LoopRun:
        """Run one experiment through ``run(on_sample) -> Trace``, which calls ``on_sample`` after each sample;
        the samples go out in telemetry batches of ``batch``, each sample paced at real-time factor ``rtf``.

        Raises
        ------
        StoppedError
            When the stop event is set during the experiment.
        """
        pacer = Pacer(ts_s, rtf)
        buf: list[list[float]] = [[], [], [], []]
        sent = 0

        def on_sample(k: int, r: float, y: float, e: float, f: float) -> None:
            nonlocal sent
            if self._stop.is_set():
                raise StoppedError(k)
            for b, v in zip(buf, (r, y, e, f), strict=True):
                b.append(v)
            if len(buf[0]) >= batch:
                sent += self._publish(experiment_id, k + 1 - len(buf[0]), ts_s, *buf)
                for b in buf:
                    b.clear()
            pacer.wait(k)

        trace = run(on_sample)
        if buf[0]:
            sent += self._publish(experiment_id, len(trace) - len(buf[0]), ts_s, *buf)
        return LoopRun(trace, time.perf_counter() - pacer.t0, sent, pacer.missed, False)

"""Lockstep mode, the stage's half: the loop closed over DDS, one sample at a time.

Per sample ``k`` the stage computes the measured position and the error exactly as the compiled loop
(:func:`ift_ros.core.emulate.simulate.simulate`) does, publishes the error as a ``LoopSample``, waits for the
controller node's ``ControlSample`` (the feedback force), adds the feedforward and advances the plant
(:class:`~ift_ros.core.emulate.simulate.PlantState`). Same inputs, same arithmetic, same order: the trace equals the
embedded one.

The stage's thread that runs the loop also takes the controller's answers itself: its ``wait`` spins the executor
that delivers ``/controller/control`` (:meth:`ift_ros.ros.runtime.Caller.spin_until`), so each sample costs the
two DDS hops and no hand-off between threads. :func:`run_connected` runs an experiment once the controller node
is connected; the stage's run loop (:meth:`ift_ros.core.emulate.stage_loop.StageLoop.stepped`) gives it the
``on_sample`` that paces the samples and sends them as telemetry.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from ift_ros.core.emulate.simulate import (
    ABORT_FOLLOWING_ERROR,
    ABORT_FORCE,
    ABORT_NON_FINITE,
    ABORT_REASONS,
    PlantState,
)
from ift_ros.core.emulate.testbed import SimulatedTestbed
from ift_ros.core.emulate.trace import Trace
from ift_ros.core.model.lti import FloatArray
from ift_ros.core.model.trajectories import JerkProfile
from ift_ros.errors import ExperimentAbortedError
from ift_ros.ros.errors import GraphError

CONNECT_POLL_S = 0.01
"""How often :func:`run_connected` looks whether the controller node is connected, s."""


class ControlLink:
    """The stage's end of the per-sample exchange.

    Parameters
    ----------
    send : callable
        ``send(experiment_id, index, e_m, r_m)`` publishes one ``LoopSample``.
    wait : callable
        ``wait(done, timeout_s) -> bool`` delivers ``ControlSample`` messages (to :meth:`on_control`) in the
        calling thread until ``done()`` or the timeout, and returns ``done()``.
    timeout_s : float
        How long one sample may wait for its answer before the experiment is aborted, s.
    resend_s : float
        A sample whose answer has not come after this long is sent again (the controller answers a repeat
        without stepping its filter), s.
    """

    def __init__(
        self,
        send: Callable[[int, int, float, float], None],
        *,
        wait: Callable[[Callable[[], bool], float], bool],
        timeout_s: float,
        resend_s: float = 0.2,
    ) -> None:
        self._send = send
        self._wait = wait
        self.timeout_s = timeout_s
        self.resend_s = resend_s
        self._want: tuple[int, int] = (-1, -1)
        self._answer = 0.0
        self._have = False

    def on_control(self, experiment_id: int, index: int, u_fb_n: float) -> None:
        """Deliver a ``ControlSample`` (called from the subscription's callback, inside ``wait``)."""
        if (experiment_id, index) == self._want:
            self._answer, self._have = u_fb_n, True

    def _answered(self) -> bool:
        return self._have

    def exchange(self, experiment_id: int, index: int, e_m: float, r_m: float) -> float:
        """Send the error of sample ``index`` and return the controller's force for it (N).

        Raises
        ------
        ExperimentAbortedError
            If no answer comes within ``timeout_s``.
        """
        self._want, self._have = (experiment_id, index), False
        deadline = time.monotonic() + self.timeout_s
        while True:
            self._send(experiment_id, index, e_m, r_m)
            if self._wait(self._answered, min(self.resend_s, max(deadline - time.monotonic(), 0.0))):
                return self._answer
            if time.monotonic() >= deadline:
                raise ExperimentAbortedError(
                    f"lockstep: no control for experiment {experiment_id} sample {index} within {self.timeout_s:g} s"
                )


def run_lockstep(
    testbed: SimulatedTestbed,
    link: ControlLink,
    *,
    experiment_id: int,
    kind: str = "nominal",
    u_aux_m: FloatArray | None = None,
    duration_s: float | None = None,
    reference: bool = True,
    trajectory: JerkProfile | None = None,
    on_sample: Callable[[int, float, float, float, float], None] | None = None,
) -> Trace:
    """Run one experiment with the feedback computed by the controller node (arguments as
    :meth:`SimulatedTestbed.run`).

    ``on_sample(k, r_m, y_m, e_m, force_n)`` is called after each sample (telemetry, pacing).
    """
    stage = testbed.stage
    inputs = testbed.loop_inputs(
        experiment_id=experiment_id,
        u_aux_m=u_aux_m,
        duration_s=duration_s,
        reference=reference,
        trajectory=trajectory,
    )
    t, r, u_aux, u_ff, v, noise = inputs.t_s, inputs.r_m, inputs.u_aux_m, inputs.u_ff_n, inputs.v_m, inputs.noise_m
    n = len(t)
    plant = PlantState(stage.plant, stage.ripple, stage.cable)
    e_lim = stage.interlocks.following_error_limit_m
    f_lim = stage.interlocks.force_limit_n
    y, e, ufb, f = (np.zeros(n) for _ in range(4))
    rl, ual, ufl, vl, nl = (x.tolist() for x in (r, u_aux, u_ff, v, noise))
    code, stop = 0, n
    for k in range(n):  # the order of ift_ros.core.emulate.simulate._loop
        yt = plant.position()
        dn = vl[k] + nl[k]
        yk = yt + dn
        ek = (rl[k] - ual[k] - dn) - yt
        uk = link.exchange(experiment_id, k, ek, rl[k])
        fk = plant.force(uk + ufl[k], yt)
        y[k], e[k], ufb[k], f[k] = yk, ek, uk, fk
        if not (math.isfinite(fk) and math.isfinite(yk)):
            code, stop = ABORT_NON_FINITE, k
        elif abs(ek) > e_lim:
            code, stop = ABORT_FOLLOWING_ERROR, k + 1
        elif abs(fk) > f_lim:
            code, stop = ABORT_FORCE, k + 1
        if code:
            break
        plant.advance(fk)
        if on_sample is not None:
            on_sample(k, rl[k], yk, ek, fk)
    status, message = "ok", ""
    if code:
        k_end = stop if code == ABORT_NON_FINITE else stop - 1
        status, message = "aborted", f"{ABORT_REASONS[code]} at t={t[k_end]:.6f} s (sample {k_end})"
    cut = slice(0, stop)
    return Trace(
        t_s=t[cut].copy(),
        r_m=r[cut],
        y_m=y[cut],
        e_m=e[cut],
        u_aux_m=u_aux[cut],
        u_fb_n=ufb[cut],
        u_ff_n=u_ff[cut],
        force_n=f[cut],
        v_m=v[cut],
        noise_m=noise[cut],
        ts_s=stage.ts_s,
        experiment_id=experiment_id,
        kind=kind,
        status=status,
        message=message,
    )


def run_connected(
    testbed: SimulatedTestbed,
    link: ControlLink,
    *,
    connected: Callable[[], bool],
    experiment_id: int,
    kind: str = "nominal",
    u_aux_m: FloatArray | None = None,
    duration_s: float | None = None,
    reference: bool = True,
    trajectory: JerkProfile | None = None,
    on_sample: Callable[[int, float, float, float, float], None] | None = None,
) -> Trace:
    """:func:`run_lockstep` once ``connected()`` (the controller node listens on ``/stage/loop_sample`` and
    publishes on ``/controller/control``), waited for up to ``link.timeout_s``.

    Raises
    ------
    GraphError
        If the controller node is not connected in time.
    ExperimentAbortedError
        If it stops answering during the experiment.
    """
    deadline = time.monotonic() + link.timeout_s
    while not connected():
        if time.monotonic() > deadline:
            raise GraphError("lockstep: the controller node is not connected (/stage/loop_sample, /controller/control)")
        time.sleep(CONNECT_POLL_S)
    return run_lockstep(
        testbed,
        link,
        experiment_id=experiment_id,
        kind=kind,
        u_aux_m=u_aux_m,
        duration_s=duration_s,
        reference=reference,
        trajectory=trajectory,
        on_sample=on_sample,
    )

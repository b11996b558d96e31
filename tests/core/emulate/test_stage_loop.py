"""The stage's run loop without ROS: its batches, its pacing and its stop worked out by hand, and a stepped run whose
controller is scipy's ``sosfilt`` (one sample at a time) against the compiled embedded loop."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np
import pytest
import scipy.signal as sig

from ift_ros.core.emulate.simulate import ABORT_FOLLOWING_ERROR, ABORT_REASONS, Interlocks, PlantState
from ift_ros.core.emulate.stage_loop import OnSample, Pacer, StageLoop, StoppedError, cut
from ift_ros.core.emulate.testbed import SimulatedTestbed
from ift_ros.core.emulate.trace import TRACE_SIGNALS, Trace
from ift_ros.core.scenario import load_scenario

DURATION_S = 0.0010  # 11 samples at 10 kHz


class Sink:
    """Records each telemetry batch (id, first index, ts_s, length) and its samples in order; ``listening`` says
    whether it was sent."""

    def __init__(self, listening: bool = True, after: Callable[[int], None] | None = None) -> None:
        self.batches: list[tuple[int, int, float, int]] = []
        self.samples: dict[str, list[float]] = {"r_m": [], "y_m": [], "e_m": [], "force_n": []}
        self.listening = listening
        self.after = after

    def __call__(self, experiment_id: int, first: int, ts_s: float, r: Any, y: Any, e: Any, f: Any) -> bool:
        self.batches.append((experiment_id, first, ts_s, len(r)))
        for name, values in zip(self.samples, (r, y, e, f), strict=True):
            self.samples[name] += list(values)
        if self.after is not None:
            self.after(len(self.batches))
        return self.listening


def _testbed() -> SimulatedTestbed:
    return load_scenario("mass_damper_quick").testbed()


def _embedded(loop: StageLoop, tb: SimulatedTestbed, *, rtf: float = 0.0, batch: int = 4, **kw: Any) -> Any:
    return loop.embedded(
        tb,
        experiment_id=kw.get("experiment_id", 3),
        kind="ift_I",
        u_aux_m=None,
        duration_s=kw.get("duration_s", DURATION_S),
        reference=True,
        trajectory=None,
        rtf=rtf,
        batch=batch,
    )


def test_the_pacer_holds_each_sample_to_its_time_and_counts_a_late_one() -> None:
    assert Pacer(1e-4, 0.0).period_s == 0.0
    p = Pacer(1e-3, 0.5)
    assert p.period_s == 2e-3  # ts / rtf
    p.wait(4)  # (4 + 1) * 2 ms = 10 ms after the start
    assert time.perf_counter() - p.t0 >= 10e-3 and p.missed == 0
    late = Pacer(1e-2, 0.5)  # a period of 20 ms
    late.t0 = time.perf_counter() - 20e-3 - 5e-3  # sample 0's time was 5 ms ago: late, by less than a period
    late.wait(0)
    assert late.missed == 0
    late.t0 -= 1.0  # 50 periods late
    late.wait(0)
    assert late.missed == 1


def test_cut_keeps_the_first_samples_of_every_signal_and_marks_it_aborted() -> None:
    tr = _testbed().run(experiment_id=1, duration_s=DURATION_S)
    short = cut(tr, 3, "why")
    assert len(tr) == 11 and len(short) == 3
    for name in TRACE_SIGNALS:
        assert getattr(short, name).tolist() == getattr(tr, name).tolist()[:3]
    assert (short.status, short.message, short.experiment_id, short.kind) == ("aborted", "why", 1, tr.kind)


def test_an_embedded_run_is_the_testbeds_trace_handed_out_in_batches() -> None:
    sink = Sink()
    done = _embedded(StageLoop(sink, threading.Event(), lambda: "active"), _testbed())
    ref = _testbed().run(experiment_id=3, kind="ift_I", duration_s=DURATION_S)
    assert done.trace.equals(ref, rtol=0.0) and not done.stopped and done.missed == 0
    # 11 samples in batches of 4: [0, 4), [4, 8), [8, 11)
    assert sink.batches == [(3, 0, 1e-4, 4), (3, 4, 1e-4, 4), (3, 8, 1e-4, 3)]
    for name, values in sink.samples.items():
        assert values == getattr(ref, name).tolist()
    assert done.telemetry == 3 and done.wall_s > 0.0


def test_a_batch_nobody_listens_to_is_not_counted() -> None:
    done = _embedded(StageLoop(Sink(listening=False), threading.Event(), lambda: "active"), _testbed())
    assert done.telemetry == 0 and len(done.trace) == 11


def test_a_stop_cuts_the_embedded_trace_before_the_first_batch_not_handed_out() -> None:
    stop = threading.Event()
    sink = Sink(after=lambda n: stop.set() if n == 2 else None)  # stopped while the second batch goes out
    done = _embedded(StageLoop(sink, stop, lambda: "inactive"), _testbed())
    assert done.stopped and len(done.trace) == 8 and done.telemetry == 2
    assert (done.trace.status, done.trace.message) == (
        "aborted",
        "stopped: the stage was deactivated (inactive) at sample 8",
    )
    stop.set()
    done = _embedded(StageLoop(Sink(), stop, lambda: "finalized"), _testbed())
    assert len(done.trace) == 0 and done.telemetry == 0 and "(finalized) at sample 0" in done.trace.message


def test_an_interlock_abort_is_no_stop() -> None:
    tb = _testbed()
    tb.stage = replace(tb.stage, interlocks=Interlocks(following_error_limit_m=1e-12))
    done = _embedded(StageLoop(Sink(), threading.Event(), lambda: "active"), tb, duration_s=0.01)
    assert not done.trace.ok and not done.stopped
    assert done.trace.message.startswith(ABORT_REASONS[ABORT_FOLLOWING_ERROR])


def test_a_paced_run_takes_its_length_over_the_real_time_factor() -> None:
    duration_s, rtf = 0.05, 0.5  # 501 samples of 0.1 ms at half speed: the last handed out at 100.2 ms
    done = _embedded(StageLoop(Sink(), threading.Event(), lambda: "active"), _testbed(), rtf=rtf, duration_s=duration_s)
    assert done.wall_s >= 501 * 1e-4 / rtf
    assert done.wall_s < 5.0  # generous: a loaded machine


def _scipy_controller(tb: SimulatedTestbed) -> tuple[Callable[[float], float], Callable[[], None]]:
    """The feedback force, sample by sample, from scipy's ``sosfilt`` on the realisation's sections."""
    sos = tb.realisation.sos
    state = {"zi": np.zeros((sos.shape[0], 2))}

    def step(e_m: float) -> float:
        out, state["zi"] = sig.sosfilt(sos, [e_m], zi=state["zi"])
        return float(out[0])

    def reset() -> None:
        state["zi"] = np.zeros((sos.shape[0], 2))

    return step, reset


def _stepped_run(tb: SimulatedTestbed, experiment_id: int, duration_s: float) -> Callable[[OnSample], Trace]:
    """A lockstep loop with scipy's controller: the stage's side of run_lockstep, written out again."""
    step, _ = _scipy_controller(tb)

    def run(on_sample: OnSample) -> Trace:
        inputs = tb.loop_inputs(experiment_id=experiment_id, duration_s=duration_s)
        plant = PlantState(tb.stage.plant, tb.stage.ripple, tb.stage.cable)
        out = {k: np.zeros(len(inputs.t_s)) for k in ("y_m", "e_m", "u_fb_n", "force_n")}
        for k in range(len(inputs.t_s)):
            yt = plant.position()
            dn = inputs.v_m[k] + inputs.noise_m[k]
            e = (inputs.r_m[k] - inputs.u_aux_m[k] - dn) - yt
            u = step(e)
            f = plant.force(u + inputs.u_ff_n[k], yt)
            out["y_m"][k], out["e_m"][k], out["u_fb_n"][k], out["force_n"][k] = yt + dn, e, u, f
            plant.advance(f)
            on_sample(k, float(inputs.r_m[k]), yt + dn, e, f)
        return Trace(
            t_s=inputs.t_s,
            r_m=inputs.r_m,
            u_aux_m=inputs.u_aux_m,
            u_ff_n=inputs.u_ff_n,
            v_m=inputs.v_m,
            noise_m=inputs.noise_m,
            ts_s=tb.stage.ts_s,
            experiment_id=experiment_id,
            y_m=out["y_m"],
            e_m=out["e_m"],
            u_fb_n=out["u_fb_n"],
            force_n=out["force_n"],
        )

    return run


def test_a_stepped_run_with_scipys_controller_is_the_embedded_trace_in_the_same_batches() -> None:
    duration_s = 0.05  # 501 samples
    embedded_sink, stepped_sink = Sink(), Sink()
    embedded = _embedded(
        StageLoop(embedded_sink, threading.Event(), lambda: "active"), _testbed(), batch=100, duration_s=duration_s
    )
    tb = _testbed()
    stepped = StageLoop(stepped_sink, threading.Event(), lambda: "active").stepped(
        _stepped_run(tb, 3, duration_s), experiment_id=3, ts_s=tb.stage.ts_s, rtf=0.0, batch=100
    )
    assert len(stepped.trace) == len(embedded.trace) == 501
    scale = np.max(np.abs(embedded.trace.e_m))
    assert np.max(np.abs(stepped.trace.e_m - embedded.trace.e_m)) <= 1e-9 * scale
    # six batches, the last of one sample, each holding what the loop reported, in order
    starts = [(3, k, 1e-4, 100) for k in range(0, 500, 100)]
    assert stepped_sink.batches == embedded_sink.batches == [*starts, (3, 500, 1e-4, 1)]
    for name, values in stepped_sink.samples.items():
        assert values == getattr(stepped.trace, name).tolist()
    assert stepped.telemetry == 6 and not stepped.stopped


def test_a_stop_raises_out_of_a_stepped_run_at_the_next_sample() -> None:
    stop = threading.Event()
    sink = Sink(after=lambda n: stop.set())  # stopped while the first batch (samples 0..3) goes out
    tb = _testbed()
    loop = StageLoop(sink, stop, lambda: "inactive")
    with pytest.raises(StoppedError) as caught:
        loop.stepped(_stepped_run(tb, 3, DURATION_S), experiment_id=3, ts_s=tb.stage.ts_s, rtf=0.0, batch=4)
    assert caught.value.sample == 4 and str(caught.value) == "4" and len(sink.batches) == 1

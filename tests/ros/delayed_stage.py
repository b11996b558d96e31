"""A second stage written from ``docs/stage-contract.md`` (contract 1.1) and the interface files alone: another plant
than the example's, ``m x'' + b x' = F(t - ts_s) + d(t)``, a mass-damper whose actuator applies each commanded force
one sample late, under a constant disturbance force ``d`` (a load of 0.2 N) it does not know, measured with 1 nm of
noise. It is unpaced (no ``real_time_factor``, no telemetry), makes the identification excitation,
and fills ``v_m`` with NaN (it knows no output disturbance), as the page allows.

``python -m tests.ros.delayed_stage [--ros-args ...]`` runs it (``-p autostart:=true`` comes up active).
"""

from __future__ import annotations

import math
import os
import sys
import threading
import time
from collections import OrderedDict
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from ift_ros_msgs.msg import ControllerRealisation, Trace
from ift_ros_msgs.srv import ResetStage, RunExperiment, RunExperiments
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

MASS_KG, DAMPING_N_S_M, TS_S = 3.0, 25.0, 1e-4
LOAD_N = 0.2
NOISE_M = 1e-9
MACHINE = {"interlocks.following_error_limit_m": 5e-3, "interlocks.force_limit_n": 200.0}
ALL = ("t_s", "r_m", "y_m", "e_m", "u_aux_m", "u_fb_n", "u_ff_n", "force_n", "v_m", "noise_m")


class RefusedError(Exception):
    """A request this stage does not run (the text says why)."""


def qos(depth: int, reliable: bool = True, latched: bool = False) -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def reference_segments(tr: Any) -> list[tuple[float, float]]:
    """The page's segments (duration, jerk) of the request's ``trajectory``."""
    nums = {
        k: float(getattr(tr, k))
        for k in (
            "scan_velocity_m_s",
            "a_max_m_s2",
            "j_max_m_s3",
            "scan_time_s",
            "lead_time_s",
            "dwell_time_s",
            "settle_time_s",
            "s_max_m_s4",
        )
    }
    for k, x in nums.items():
        if not math.isfinite(x):
            raise RefusedError(f"trajectory.{k}={x}: must be finite")
    if tr.type not in ("scan_and_return", "point_to_point"):
        raise RefusedError(f"trajectory.type={tr.type!r}: scan_and_return or point_to_point")
    for k in ("a_max_m_s2", "j_max_m_s3", "scan_time_s"):
        if nums[k] <= 0.0:
            raise RefusedError(f"trajectory.{k}={nums[k]}: must be > 0")
    for k in ("lead_time_s", "dwell_time_s", "settle_time_s", "s_max_m_s4"):
        if nums[k] < 0.0:
            raise RefusedError(f"trajectory.{k}={nums[k]}: must be >= 0")
    if nums["scan_velocity_m_s"] == 0.0:
        raise RefusedError("trajectory.scan_velocity_m_s=0: must be non-zero")
    other = "settle_time_s" if tr.type == "scan_and_return" else "dwell_time_s"
    if nums[other] != 0.0:
        raise RefusedError(f"trajectory.{other}={nums[other]}: must be 0 for {tr.type}")
    if nums["s_max_m_s4"] > 0.0:
        raise RefusedError("trajectory.s_max_m_s4 > 0: this stage runs constant-jerk references only")
    v, a, j, scan = (nums[k] for k in ("scan_velocity_m_s", "a_max_m_s2", "j_max_m_s3", "scan_time_s"))

    def move(sign: float, rest: float) -> list[tuple[float, float]]:
        tj, ta = a / j, abs(v) / a - a / j
        if abs(v) < a * tj:
            tj, ta = math.sqrt(abs(v) / j), 0.0
        sj = sign * math.copysign(j, v)
        return [(tj, sj), (ta, 0.0), (tj, -sj), (scan, 0.0), (tj, -sj), (ta, 0.0), (tj, sj), (rest, 0.0)]

    lead = [(nums["lead_time_s"], 0.0)]
    if tr.type == "point_to_point":
        return lead + move(1.0, nums["settle_time_s"])
    return lead + move(1.0, nums["dwell_time_s"]) + move(-1.0, nums["dwell_time_s"])


def evaluate(segs: list[tuple[float, float]], t: np.ndarray) -> tuple[np.ndarray, ...]:
    """Position, velocity, acceleration, jerk at ``t`` (each segment's cubic from its start state)."""
    pos, vel, acc, jrk = (np.zeros_like(t) for _ in range(4))
    p = v = a = 0.0
    start = 0.0
    for d, j in segs:
        m = (t >= start) & (t < start + d)
        tau = t[m] - start
        pos[m], vel[m], acc[m], jrk[m] = (
            p + v * tau + a * tau**2 / 2 + j * tau**3 / 6,
            v + a * tau + j * tau**2 / 2,
            a + j * tau,
            j,
        )
        p, v, a = p + v * d + a * d * d / 2 + j * d**3 / 6, v + a * d + j * d * d / 2, a + j * d
        start += d
    after = t >= start
    pos[after], vel[after], acc[after] = p + v * (t[after] - start), v, a
    return pos, vel, acc, jrk


class DelayedStage(LifecycleNode):
    """The stage (module docstring)."""

    def __init__(self) -> None:
        super().__init__("stage")
        ro = ParameterDescriptor(read_only=True)
        self.declare_parameter("contract_version", "1.1", ro)
        self.declare_parameter("autostart", False, ro)
        self.declare_parameter("max_duration_s", 60.0)
        for name, top in MACHINE.items():
            self.declare_parameter(name, top)
        self.add_on_set_parameters_callback(self._on_set)
        self.lifecycle = "unconfigured"
        self.safe_state = ""
        self.trips = 0
        self.last = ""
        self.real: ControllerRealisation | None = None
        self.busy = threading.Lock()
        self.answers: OrderedDict[str, Any] = OrderedDict()
        self.in_flight: set[str] = set()
        self.memo = threading.Lock()
        self.halt = threading.Event()
        cb = ReentrantCallbackGroup()
        self.traces = self.create_publisher(Trace, "~/trace", qos(100))
        self.diag = self.create_publisher(DiagnosticArray, "diagnostics", qos(10))
        self.create_subscription(ControllerRealisation, "controller/realisation", self._load, qos(1, latched=True))
        self.create_service(RunExperiment, "~/run_experiment", self._one, callback_group=cb)
        self.create_service(RunExperiments, "~/run_experiments", self._batch, callback_group=cb)
        self.create_service(ResetStage, "~/reset", self._reset, callback_group=cb)
        alive = self.create_publisher(String, "~/alive", qos(1, reliable=False))
        threading.Thread(target=self._beats, args=(alive, f"{os.getpid()}-{time.time_ns()}"), daemon=True).start()
        if self.get_parameter("autostart").value:
            self.trigger_configure()
            self.trigger_activate()

    # -- liveness, health ---------------------------------------------------------------------------------
    def _beats(self, pub: Any, instance: str) -> None:
        k = 0
        while self.context.ok():
            try:
                pub.publish(String(data=instance))
                if k % 5 == 0:
                    self._health()
            except Exception:
                return
            k += 1
            time.sleep(0.2)

    def _health(self) -> None:
        level = (
            DiagnosticStatus.ERROR
            if self.safe_state
            else (DiagnosticStatus.OK if self.lifecycle == "active" else DiagnosticStatus.WARN)
        )
        values = {
            "state": self.lifecycle,
            "last_experiment": self.last,
            "interlock_trips": str(self.trips),
            "missed_deadlines": "0",
            "controller_version": str(self.real.version if self.real else 0),
            "contract_version": "1.1",
        }
        msg = DiagnosticArray(
            status=[
                DiagnosticStatus(
                    level=level,
                    name=self.get_fully_qualified_name(),
                    message=self.safe_state or self.lifecycle,
                    values=[KeyValue(key=k, value=v) for k, v in values.items()],
                )
            ]
        )
        msg.header.stamp = self.get_clock().now().to_msg()
        self.diag.publish(msg)

    # -- lifecycle, parameters, controller ----------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.lifecycle = "inactive"
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.halt.clear()
        self.lifecycle = "active"
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._stop("inactive")

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.lifecycle = "unconfigured"
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._stop("finalized")

    def _stop(self, to: str) -> TransitionCallbackReturn:
        self.lifecycle = to
        self.halt.set()
        if self.busy.acquire(timeout=10.0):
            self.busy.release()
        return TransitionCallbackReturn.SUCCESS

    def _on_set(self, params: list[Any]) -> SetParametersResult:
        for prm in params:
            if prm.name in MACHINE and not (isinstance(prm.value, float) and 0.0 < prm.value <= MACHINE[prm.name]):
                return SetParametersResult(
                    successful=False, reason=f"{prm.name}: in (0, {MACHINE[prm.name]:g}], the machine's limit"
                )
        return SetParametersResult(successful=True)

    def _load(self, m: ControllerRealisation) -> None:
        sos = np.asarray(m.sos, dtype=float)
        if (
            m.ts_s != TS_S
            or m.n_sections < 1
            or sos.size != 6 * m.n_sections
            or not np.all(np.isfinite(sos))
            or np.any(sos[3::6] != 1.0)
        ):
            self.get_logger().error(f"realisation {m.version} ignored: ts_s {m.ts_s}, sos {sos.size} numbers")
            return
        with self.busy:
            self.real = m

    # -- one experiment ------------------------------------------------------------------------------------
    def _plan(self, req: Any, u_aux: np.ndarray | None) -> tuple[int, np.ndarray, list[tuple[float, float]]]:
        """What needs no experiment to know: N, u_aux, the reference; refuses a bad field."""
        if not 1 <= len(req.kind) <= 64:
            raise RefusedError("kind: 1..64 characters")
        longest = float(self.get_parameter("max_duration_s").value)
        if not (math.isfinite(req.duration_s) and 0.0 <= req.duration_s <= longest):
            raise RefusedError(f"duration_s={req.duration_s}: in [0, {longest:g}] s (max_duration_s)")
        unknown = [s for s in req.signals if s not in ALL]
        if unknown:
            raise RefusedError(f"signals: {unknown} unknown")
        segs = reference_segments(req.trajectory) if req.trajectory.type else []
        if not segs and (req.reference or req.duration_s == 0.0):
            raise RefusedError("trajectory: none given, and this stage has no reference of its own")
        n = round((req.duration_s or sum(d for d, _ in segs)) / TS_S) + 1
        if req.excitation_rms_m != 0.0:
            rms, f_max = float(req.excitation_rms_m), float(req.excitation_f_max_hz)
            if u_aux is not None or len(req.u_aux_m) or req.duration_s <= 0.0:
                raise RefusedError("excitation_rms_m: needs duration_s > 0 and no u_aux_m")
            if not (math.isfinite(rms) and rms > 0.0):
                raise RefusedError(f"excitation_rms_m={rms}: finite and > 0")
            if not (math.isfinite(f_max) and 0.0 < f_max < 0.5 / TS_S):
                raise RefusedError(f"excitation_f_max_hz={f_max}: in (0, {0.5 / TS_S:g}) Hz")
            from scipy.signal import butter, sosfilt

            w = np.random.default_rng([int(req.experiment_id), 0xF4F]).standard_normal(n)
            if f_max < 0.49 / TS_S:
                w = sosfilt(butter(8, f_max, fs=1.0 / TS_S, output="sos"), w)
            u_aux = rms * w / np.std(w)
        if u_aux is None:
            u_aux = np.asarray(req.u_aux_m, dtype=float) if len(req.u_aux_m) else np.zeros(n)
        if u_aux.shape != (n,) or not np.all(np.isfinite(u_aux)):
            raise RefusedError(f"u_aux_m: {n} finite samples")
        return n, u_aux, segs

    def _controller(self, version: int) -> ControllerRealisation:
        until = time.monotonic() + 5.0
        while self.real is None or self.real.version < version:
            if time.monotonic() > until:
                loaded = self.real.version if self.real else "none"
                raise RefusedError(f"controller_version {version}: not loaded in 5 s (loaded: {loaded})")
            time.sleep(0.01)
        return self.real

    def _gate(self) -> None:
        if self.lifecycle != "active":
            name = self.get_fully_qualified_name()
            raise RefusedError(f"the stage is {self.lifecycle}, not active: ros2 lifecycle set {name} activate")
        if self.safe_state:
            raise RefusedError(f"safe state ({self.safe_state}): call stage/reset")

    def _run(self, req: Any, u_aux: np.ndarray | None = None) -> tuple[Trace, float]:
        self._gate()
        n, u_aux, segs = self._plan(req, u_aux)
        real = self._controller(int(req.controller_version))
        with self.busy:
            self._gate()
            t = np.arange(n) * TS_S
            if req.reference:
                r = evaluate(segs, t)[0]
                rh, vh, ah, jh = evaluate(segs, t + TS_S / 2)
                p = real.params
                u_ff = p.ff_acc * ah + p.ff_vel * vh + p.ff_jerk * jh + p.ff_snap * 0.0
                if p.ripple_enabled:
                    h = np.arange(1, len(p.ripple_a) + 1)[:, None]
                    wave = np.asarray(p.ripple_a)[:, None] * np.sin(h * p.ripple_w0_rad_per_m * rh)
                    wave = wave + np.asarray(p.ripple_b)[:, None] * np.cos(h * p.ripple_w0_rad_per_m * rh)
                    u_ff = u_ff + p.ripple_kc * vh * (wave.sum(axis=0) + p.ripple_gamma0 + p.ripple_gamma1 * rh)
            else:
                r, u_ff = np.zeros(n), np.zeros(n)
            noise = NOISE_M * np.random.default_rng([int(req.experiment_id), 7]).standard_normal(n)
            e_max = float(self.get_parameter("interlocks.following_error_limit_m").value)
            f_max = float(self.get_parameter("interlocks.force_limit_n").value)
            sos = np.asarray(real.sos, dtype=float).reshape(-1, 6)
            z = np.zeros((len(sos), 2))
            decay = math.exp(-DAMPING_N_S_M / MASS_KG * TS_S)
            gain_v = (1.0 - decay) / DAMPING_N_S_M
            gain_p = (TS_S - MASS_KG / DAMPING_N_S_M * (1.0 - decay)) / DAMPING_N_S_M
            pos = vel = 0.0
            pending = 0.0  # the force commanded one sample ago: what the actuator applies now
            y, e, ufb, force = (np.zeros(n) for _ in range(4))
            end, status, why = n, "ok", ""
            t0 = time.perf_counter()
            for k in range(n):
                if self.halt.is_set():
                    end, status, why = k, "aborted", f"deactivated: stopped at sample {k}"
                    break
                y[k] = pos + noise[k]
                e[k] = r[k] - u_aux[k] - y[k]
                s = e[k]
                for i in range(len(sos)):
                    b0, b1, b2, _, a1, a2 = sos[i]
                    o = b0 * s + z[i, 0]
                    z[i, 0], z[i, 1] = b1 * s - a1 * o + z[i, 1], b2 * s - a2 * o
                    s = o
                ufb[k], force[k] = s, s + u_ff[k]
                if not (math.isfinite(e[k]) and math.isfinite(force[k])):
                    end, status, why = k, "aborted", f"interlock: non-finite value at sample {k}"
                elif abs(e[k]) > e_max or abs(force[k]) > f_max:
                    which = "following error" if abs(e[k]) > e_max else "force"
                    end, status, why = k + 1, "aborted", f"interlock: {which} beyond its limit at sample {k}"
                if status != "ok":
                    if why.startswith("interlock"):
                        self.safe_state = f"experiment {req.experiment_id} ({req.kind}): {why}"
                        self.trips += 1
                    break
                applied = pending + LOAD_N
                pos, vel = (
                    pos + (MASS_KG / DAMPING_N_S_M) * (1.0 - decay) * vel + gain_p * applied,
                    decay * vel + gain_v * applied,
                )
                pending = force[k]
            wall = time.perf_counter() - t0
        signals = {
            "t_s": t,
            "r_m": r,
            "y_m": y,
            "e_m": e,
            "u_aux_m": u_aux,
            "u_fb_n": ufb,
            "u_ff_n": u_ff,
            "force_n": force,
            "v_m": np.full(n, np.nan),
            "noise_m": noise,
        }
        trace = Trace(
            stamp=self.get_clock().now().to_msg(),
            experiment_id=req.experiment_id,
            kind=req.kind,
            ts_s=TS_S,
            controller_version=real.version,
            status=status,
            message=why,
            **{k: v[:end].tolist() for k, v in signals.items()},
        )
        self.traces.publish(trace)
        self.last = f"{req.experiment_id} ({req.kind}): {status} {why}".strip()
        return trace, wall

    @staticmethod
    def _subset(trace: Trace, names: list[str]) -> Trace:
        out = Trace(
            stamp=trace.stamp,
            experiment_id=trace.experiment_id,
            kind=trace.kind,
            ts_s=trace.ts_s,
            controller_version=trace.controller_version,
            status=trace.status,
            message=trace.message,
        )
        for s in names or ALL:
            setattr(out, s, getattr(trace, s))
        return out

    # -- services --------------------------------------------------------------------------------------------
    def _remembered(self, req: Any, resp: Any, work: Any) -> Any:
        """Each non-empty call_id runs once; every answer, a refusal too, is kept (the last 8)."""
        cid = req.call_id
        if cid:
            with self.memo:
                if cid in self.answers:
                    return self.answers[cid]
                if cid in self.in_flight:
                    resp.pending, resp.success, resp.message = True, False, f"{cid}: running"
                    return resp
                self.in_flight.add(cid)
        try:
            answer = work(req, resp)
        finally:
            with self.memo:
                self.in_flight.discard(cid)
        if cid:
            with self.memo:
                self.answers[cid] = answer
                while len(self.answers) > 8:
                    self.answers.popitem(last=False)
        return answer

    def _one(self, req: Any, resp: Any) -> Any:
        def work(req: Any, resp: Any) -> Any:
            try:
                trace, wall = self._run(req)
            except RefusedError as exc:
                resp.success, resp.message = False, str(exc)
                return resp
            resp.success = trace.status == "ok"
            resp.message = (
                "ran" if resp.success else f"experiment {req.experiment_id} ({req.kind}) aborted: {trace.message}"
            )
            resp.trace = self._subset(trace, list(req.signals))
            resp.wall_time_s = wall
            resp.real_time_factor = len(trace.t_s) * TS_S / max(wall, 1e-9)
            resp.published_topics, resp.published_counts = [self.traces.topic_name], [1]
            return resp

        return self._remembered(req, resp, work)

    def _batch(self, req: Any, resp: Any) -> Any:
        def work(req: Any, resp: Any) -> Any:
            items = list(req.experiments)
            problem = "" if 1 <= len(items) <= 16 else f"experiments: {len(items)}, 1..16 allowed"
            for i, item in enumerate(items):
                if problem:
                    break
                try:
                    if item.u_aux_from >= 0 and (item.u_aux_from >= i or len(item.u_aux_m) or item.excitation_rms_m):
                        raise RefusedError(
                            f"u_aux_from={item.u_aux_from}: an earlier item, u_aux_m empty, no excitation"
                        )
                    self._plan(item, None)
                except RefusedError as exc:
                    problem = f"item {i} (experiment {item.experiment_id}) refused: {exc}"
            if problem:
                resp.success, resp.message = False, problem + "; nothing ran"
                return resp
            done: list[Trace] = []
            resp.success, resp.message = True, f"{len(items)} ran"
            for i, item in enumerate(items):
                try:
                    given = None if item.u_aux_from < 0 else np.asarray(done[item.u_aux_from].e_m)
                    trace, wall = self._run(item, given)
                except RefusedError as exc:
                    resp.success, resp.message = False, f"item {i} (experiment {item.experiment_id}) refused: {exc}"
                    break
                done.append(trace)
                resp.wall_time_s.append(wall)
                if trace.status != "ok":
                    resp.success, resp.message = (
                        False,
                        f"item {i} (experiment {item.experiment_id}) aborted: {trace.message}",
                    )
                    break
            resp.traces = [self._subset(t, list(it.signals)) for t, it in zip(done, items, strict=False)]
            resp.published_topics, resp.published_counts = [self.traces.topic_name], [len(done)]
            return resp

        return self._remembered(req, resp, work)

    def _reset(self, req: Any, resp: Any) -> Any:
        cleared, self.safe_state = self.safe_state, ""
        resp.success, resp.message = True, f"cleared: {cleared or 'nothing'}"
        return resp


def main(args: list[str] | None = None) -> int:
    rclpy.init(args=args if args is not None else sys.argv)
    node = DelayedStage()
    executor = MultiThreadedExecutor(num_threads=4)
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown(timeout_sec=2.0)
        context = node.context
        node.destroy_node()
        if context.ok():
            rclpy.shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

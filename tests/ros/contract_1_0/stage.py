"""A stage of contract 1.0: the example stage of that version of ``docs/stage-contract.md``, run against the 1.0
interface files (``tests/ros/contract_1_0/msgs_spec``, built by :mod:`tests.ros.contract_1_0.build`): its
``RunExperiment`` request has no ``trajectory`` (``call_id`` follows ``excitation_f_max_hz``), its
``ExperimentRequest`` none before ``u_aux_from``, it declares no ``contract_version`` and runs its own reference
(the parameters ``trajectory.*``). A mass-spring-damper in plain NumPy, ``m x'' + b x' + c x = k u``, sampled with
a zero-order hold; it cannot make the FRF excitation and refuses it.

``python -m tests.ros.contract_1_0.stage [--ros-args ...]`` runs it in an environment that imports the 1.0
``ift_ros_msgs`` (:func:`tests.ros.contract_1_0.build.env`); ``-p autostart:=true`` comes up active.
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
from ift_ros_msgs.msg import ControllerRealisation, TelemetryBatch, Trace
from ift_ros_msgs.srv import ResetStage, RunExperiment, RunExperiments
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

SIGNALS = ("t_s", "r_m", "y_m", "e_m", "u_aux_m", "u_fb_n", "u_ff_n", "force_n", "v_m", "noise_m")


def qos(depth: int, *, reliable: bool = True, latched: bool = False) -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def expm(a: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring of a Taylor series (small matrices)."""
    norm = float(np.max(np.sum(np.abs(a), axis=1)))
    s = max(0, math.ceil(math.log2(norm)) + 1) if norm > 0 else 0
    x = a / 2**s
    out, term = np.eye(len(a)), np.eye(len(a))
    for i in range(1, 20):
        term = term @ x / i
        out = out + term
    for _ in range(s):
        out = out @ out
    return out


def scan_and_return(v: float, a: float, j: float, scan: float, dwell: float, lead: float) -> list[tuple[float, float]]:
    """The contract's (duration s, jerk m/s^3) segments."""
    tj, ta = a / j, v / a - a / j
    if v < a * tj:
        tj, ta = math.sqrt(v / j), 0.0
    fwd = [(lead, 0.0), (tj, j), (ta, 0.0), (tj, -j), (scan, 0.0), (tj, -j), (ta, 0.0), (tj, j), (dwell, 0.0)]
    back = [(0.0, 0.0), (tj, -j), (ta, 0.0), (tj, j), (scan, 0.0), (tj, j), (ta, 0.0), (tj, -j), (dwell, 0.0)]
    return fwd + back


def sample(segments: list[tuple[float, float]], t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Position, velocity, acceleration and jerk at times ``t`` (closed form; the final state holds after the end,
    the jerk of a segment from its start, included, to its end, excluded)."""
    t0, p, v, a = [0.0], [0.0], [0.0], [0.0]
    for d, j in segments:
        p.append(p[-1] + v[-1] * d + a[-1] * d**2 / 2 + j * d**3 / 6)
        v.append(v[-1] + a[-1] * d + j * d**2 / 2)
        a.append(a[-1] + j * d)
        t0.append(t0[-1] + d)
    jerk = np.array([j for _, j in segments] + [0.0])
    idx = np.clip(np.searchsorted(np.array(t0), t, side="right") - 1, 0, len(segments))
    tau = np.clip(t - np.array(t0)[idx], 0.0, None)
    jj = np.where(t < 0, 0.0, jerk[idx])
    pa, va, aa = np.array(p)[idx], np.array(v)[idx], np.array(a)[idx]
    return pa + va * tau + aa * tau**2 / 2 + jj * tau**3 / 6, va + aa * tau + jj * tau**2 / 2, aa + jj * tau, jj


class RefusedError(Exception):
    """A request the stage does not run; the message says why."""


class MinimalStage(LifecycleNode):
    """The stage node: see the module docstring and the contract."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("stage", **kwargs)
        p = self.declare_parameter
        self.autostart = p("autostart", False).value
        self.ts_s = p("ts_s", 1e-4).value
        self.plant = {
            k: p(k, v).value
            for k, v in (("mass_kg", 2.0), ("damping_n_s_m", 3.0), ("stiffness_n_m", 0.0), ("gain_n_per_u", 4.0))
        }
        self.traj = {
            k: p(f"trajectory.{k}", v).value
            for k, v in (
                ("scan_velocity_m_s", 0.1),
                ("a_max_m_s2", 1.0),
                ("j_max_m_s3", 100.0),
                ("scan_time_s", 0.2),
                ("dwell_time_s", 0.05),
                ("lead_time_s", 0.02),
            )
        }
        p("sensor_noise_rms_m", 1e-9)
        p("real_time_factor", 1.0)
        p("max_duration_s", 30.0)
        self.machine_limits = {"interlocks.following_error_limit_m": 1e-2, "interlocks.force_limit_n": 100.0}
        for name, value in self.machine_limits.items():
            p(name, value)
        self.add_on_set_parameters_callback(self.on_set)
        m, b, c, k = (self.plant[x] for x in ("mass_kg", "damping_n_s_m", "stiffness_n_m", "gain_n_per_u"))
        aug = np.zeros((3, 3))
        aug[:2, :2] = [[0.0, 1.0], [-c / m, -b / m]]
        aug[1, 2] = k / m
        e = expm(aug * self.ts_s)
        self.ad, self.bd = e[:2, :2], e[:2, 2]
        self.segments = scan_and_return(
            *(
                self.traj[x]
                for x in ("scan_velocity_m_s", "a_max_m_s2", "j_max_m_s3", "scan_time_s", "dwell_time_s", "lead_time_s")
            )
        )
        self.realisation: ControllerRealisation | None = None
        self.state = "unconfigured"
        self.fault = ""
        self.trips = 0
        self.missed = 0
        self.last = ""
        self.lock = threading.Lock()  # one experiment at a time; held while one runs
        self.stop = threading.Event()
        self.answered: OrderedDict[str, Any] = OrderedDict()
        self.running: set[str] = set()
        self.ids = threading.Lock()

        group = ReentrantCallbackGroup()
        self.trace_pub = self.create_publisher(Trace, "~/trace", qos(100))
        self.telemetry_pub = self.create_publisher(TelemetryBatch, "~/telemetry", qos(1000))
        self.diag_pub = self.create_publisher(DiagnosticArray, "diagnostics", qos(10))
        self.create_subscription(
            ControllerRealisation,
            "controller/realisation",
            self.on_realisation,
            qos(1, latched=True),
            callback_group=group,
        )
        self.create_service(RunExperiment, "~/run_experiment", self.on_run, callback_group=group)
        self.create_service(RunExperiments, "~/run_experiments", self.on_run_batch, callback_group=group)
        self.create_service(ResetStage, "~/reset", self.on_reset, callback_group=group)
        alive = self.create_publisher(String, "~/alive", qos(1, reliable=False))
        instance = f"{os.getpid()}-{time.time_ns()}"
        threading.Thread(target=self.beat, args=(alive, instance), daemon=True).start()
        if self.autostart:
            self.trigger_configure()
            self.trigger_activate()

    # -- liveness and health ----------------------------------------------------------------------------------
    def beat(self, pub: Any, instance: str) -> None:
        n = 0
        while self.context.ok():
            try:
                pub.publish(String(data=instance))
                if n % 5 == 0:
                    self.publish_health()
            except Exception:
                return
            n += 1
            time.sleep(0.2)

    def publish_health(self) -> None:
        level = (
            DiagnosticStatus.ERROR
            if self.fault
            else DiagnosticStatus.OK
            if self.state == "active"
            else DiagnosticStatus.WARN
        )
        values = {
            "state": self.state,
            "last_experiment": self.last,
            "interlock_trips": self.trips,
            "missed_deadlines": self.missed,
            "controller_version": self.realisation.version if self.realisation else 0,
        }
        status = DiagnosticStatus(
            level=level,
            name=self.get_fully_qualified_name(),
            message=self.fault or self.state,
            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()],
        )
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(msg)

    # -- lifecycle and parameters -------------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.state = "inactive"
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.stop.clear()
        self.state = "active"
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self.halt("inactive")

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.state = "unconfigured"
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self.halt("finalized")

    def halt(self, state: str) -> TransitionCallbackReturn:
        self.state = state
        self.stop.set()
        if self.lock.acquire(timeout=10.0):  # the experiment in flight stops at its next sample
            self.lock.release()
        return TransitionCallbackReturn.SUCCESS

    def on_set(self, params: list[Any]) -> SetParametersResult:
        for prm in params:
            if prm.name in self.machine_limits:
                top = self.machine_limits[prm.name]
                if not isinstance(prm.value, float) or not 0.0 < prm.value <= top:
                    return SetParametersResult(successful=False, reason=f"{prm.name} must lie in (0, {top:g}]")
            if prm.name == "real_time_factor" and not (isinstance(prm.value, float) and prm.value >= 0.0):
                return SetParametersResult(successful=False, reason="real_time_factor must be >= 0")
        return SetParametersResult(successful=True)

    def on_realisation(self, m: ControllerRealisation) -> None:
        if abs(m.ts_s - self.ts_s) > 1e-15 or m.n_sections < 1 or len(m.sos) != 6 * m.n_sections:
            self.get_logger().error(f"ignored realisation {m.version}: ts_s {m.ts_s} or sos of {len(m.sos)} values")
            return
        with self.lock:  # between experiments only
            self.realisation = m

    # -- experiments ------------------------------------------------------------------------------------------
    def check(self, req: Any, u_aux: np.ndarray | None) -> tuple[int, np.ndarray]:
        """Refuse what the contract says a stage refuses; returns N and the auxiliary input."""
        if self.state != "active":
            raise RefusedError(
                f"the stage is {self.state}, not active (ros2 lifecycle set {self.get_fully_qualified_name()} activate)"
            )
        if self.fault:
            raise RefusedError(f"the stage is in its safe state ({self.fault}); call stage/reset first")
        if not 1 <= len(req.kind) <= 64:
            raise RefusedError("kind must have 1..64 characters")
        longest = self.get_parameter("max_duration_s").value
        if not (math.isfinite(req.duration_s) and 0.0 <= req.duration_s <= longest):
            raise RefusedError(f"duration_s={req.duration_s} must lie in [0, {longest:g}] s")
        bad = [s for s in req.signals if s not in SIGNALS]
        if bad:
            raise RefusedError(f"signals: unknown {bad}")
        if req.excitation_rms_m != 0.0:
            raise RefusedError("excitation_rms_m: this stage cannot make the identification excitation")
        duration = req.duration_s or sum(d for d, _ in self.segments)
        n = round(duration / self.ts_s) + 1
        if u_aux is None:
            u_aux = np.asarray(req.u_aux_m, dtype=float) if len(req.u_aux_m) else np.zeros(n)
        if u_aux.shape != (n,) or not np.all(np.isfinite(u_aux)):
            raise RefusedError(f"u_aux_m must hold {n} finite samples")
        return n, u_aux

    def limits(self) -> tuple[float, float]:
        """The interlocks in force: following error (m), force (N)."""
        p = self.get_parameter
        return p("interlocks.following_error_limit_m").value, p("interlocks.force_limit_n").value

    def wait_version(self, version: int) -> ControllerRealisation:
        deadline = time.monotonic() + 5.0
        while self.realisation is None or self.realisation.version < version:
            if time.monotonic() > deadline or self.stop.is_set():
                have = self.realisation.version if self.realisation else "none"
                raise RefusedError(f"controller realisation {version or 'any'} not loaded (loaded: {have})")
            time.sleep(0.01)
        return self.realisation

    def experiment(self, req: Any, u_aux: np.ndarray | None = None) -> tuple[Trace, float]:
        """Run one experiment (the contract's loop); returns its trace and wall-clock time (s). An interlock or a
        deactivate ends the trace early."""
        n, u_aux = self.check(req, u_aux)
        real = self.wait_version(int(req.controller_version))
        with self.lock:
            if self.state != "active":
                raise RefusedError(f"the stage is {self.state}, not active")
            sos = [tuple(float(c) for c in row) for row in np.asarray(real.sos).reshape(-1, 6)]
            t = np.arange(n) * self.ts_s
            if req.reference:
                r = sample(self.segments, t)[0]
                r_ff, v_ff, a_ff, j_ff = sample(self.segments, t + self.ts_s / 2)
                p = real.params
                s_ff = np.zeros(n)  # constant-jerk segments' snap: 0 (its pulses at segment starts are not applied)
                u_ff = p.ff_acc * a_ff + p.ff_vel * v_ff + p.ff_jerk * j_ff + p.ff_snap * s_ff
                if p.ripple_enabled:
                    h = np.arange(1, len(p.ripple_a) + 1)[:, None]
                    w = p.ripple_w0_rad_per_m * r_ff
                    u_ff = u_ff + p.ripple_kc * v_ff * (
                        np.sum(
                            np.asarray(p.ripple_a)[:, None] * np.sin(h * w)
                            + np.asarray(p.ripple_b)[:, None] * np.cos(h * w),
                            axis=0,
                        )
                        + p.ripple_gamma0
                        + p.ripple_gamma1 * r_ff
                    )
            else:
                r, u_ff = np.zeros(n), np.zeros(n)
            noise = self.get_parameter("sensor_noise_rms_m").value * np.random.default_rng(
                req.experiment_id
            ).standard_normal(n)
            e_lim, f_lim = self.limits()
            rtf = self.get_parameter("real_time_factor").value
            out = {s: np.full(n, np.nan) for s in ("y_m", "e_m", "u_fb_n", "force_n")}
            x, z = np.zeros(2), np.zeros((len(sos), 2))
            status, message, end = "ok", "", n
            t0 = time.perf_counter()
            for k in range(n):
                if self.stop.is_set():
                    status, message, end = "aborted", f"stopped: the stage was deactivated at sample {k}", k
                    break
                y = x[0] + noise[k]
                e = r[k] - u_aux[k] - y
                s = e
                for i, (b0, b1, b2, _, a1, a2) in enumerate(sos):
                    o = b0 * s + z[i, 0]
                    z[i, 0] = b1 * s - a1 * o + z[i, 1]
                    z[i, 1] = b2 * s - a2 * o
                    s = o
                f = s + u_ff[k]
                if not (math.isfinite(e) and math.isfinite(f)) or abs(e) > e_lim or abs(f) > f_lim:
                    why = (
                        "following error above limit"
                        if abs(e) > e_lim
                        else "force above limit"
                        if abs(f) > f_lim
                        else "non-finite value"
                    )
                    status, message, end = "aborted", f"interlock: {why} at sample {k}", k
                    if why != "non-finite value":  # the trace ends with the sample that tripped it
                        out["y_m"][k], out["e_m"][k], out["u_fb_n"][k], out["force_n"][k] = y, e, s, f
                        end = k + 1
                    self.fault = f"experiment {req.experiment_id} ({req.kind}): {message}"
                    self.trips += 1
                    break
                out["y_m"][k], out["e_m"][k], out["u_fb_n"][k], out["force_n"][k] = y, e, s, f
                x = self.ad @ x + self.bd * f
                if rtf > 0 and k % 1000 == 999:  # paced: hold back to the wall clock, tell the telemetry
                    delay = t0 + (k + 1) * self.ts_s / rtf - time.perf_counter()
                    if delay > 0:
                        time.sleep(delay)
                    elif delay < -self.ts_s / rtf:
                        self.missed += 1
                    self.telemetry_pub.publish(
                        TelemetryBatch(
                            stamp=self.get_clock().now().to_msg(),
                            experiment_id=req.experiment_id,
                            first_index=k - 999,
                            ts_s=self.ts_s,
                            r_m=r[k - 999 : k + 1].tolist(),
                            y_m=out["y_m"][k - 999 : k + 1].tolist(),
                            e_m=out["e_m"][k - 999 : k + 1].tolist(),
                            force_n=out["force_n"][k - 999 : k + 1].tolist(),
                        )
                    )
            wall = time.perf_counter() - t0
        signals = {"t_s": t, "r_m": r, "u_aux_m": u_aux, "u_ff_n": u_ff, "v_m": np.zeros(n), "noise_m": noise, **out}
        trace = Trace(
            stamp=self.get_clock().now().to_msg(),
            experiment_id=req.experiment_id,
            kind=req.kind,
            ts_s=self.ts_s,
            controller_version=real.version,
            status=status,
            message=message,
            **{s: signals[s][:end].tolist() for s in SIGNALS},
        )
        self.trace_pub.publish(trace)
        self.last = f"{req.experiment_id} ({req.kind}): {status} {message}"
        return trace, wall

    def only(self, trace: Trace, signals: list[str]) -> Trace:
        out = Trace()
        for f in ("stamp", "experiment_id", "kind", "ts_s", "controller_version", "status", "message"):
            setattr(out, f, getattr(trace, f))
        for s in signals or SIGNALS:
            setattr(out, s, getattr(trace, s))
        return out

    def once(self, req: Any, resp: Any, run: Any) -> Any:
        """Run ``run(req, resp)`` once per non-empty ``call_id``: a repeat gets the first answer (or ``pending``)."""
        cid = req.call_id
        if not cid:
            return run(req, resp)
        with self.ids:
            if cid in self.answered:
                return self.answered[cid]
            if cid in self.running:
                resp.pending, resp.success, resp.message = True, False, f"call {cid} is running"
                return resp
            self.running.add(cid)
        try:
            answer = run(req, resp)
        finally:
            with self.ids:
                self.running.discard(cid)
        with self.ids:
            self.answered[cid] = answer
            while len(self.answered) > 4:
                self.answered.popitem(last=False)
        return answer

    def on_run(self, req: RunExperiment.Request, resp: RunExperiment.Response) -> RunExperiment.Response:
        def run(req: Any, resp: Any) -> Any:
            try:
                trace, wall = self.experiment(req)
            except RefusedError as exc:
                resp.success, resp.message = False, str(exc)
                return resp
            resp.trace = self.only(trace, list(req.signals))
            resp.success = trace.status == "ok"
            resp.message = (
                f"{len(trace.t_s)} samples"
                if resp.success
                else f"experiment {req.experiment_id} ({req.kind}) aborted: {trace.message}"
            )
            resp.wall_time_s = wall
            resp.real_time_factor = len(trace.t_s) * self.ts_s / max(resp.wall_time_s, 1e-9)
            resp.published_topics, resp.published_counts = [self.trace_pub.topic_name], [1]
            return resp

        return self.once(req, resp, run)

    def on_run_batch(self, req: RunExperiments.Request, resp: RunExperiments.Response) -> RunExperiments.Response:
        def run(req: Any, resp: Any) -> Any:
            items = list(req.experiments)
            if not 1 <= len(items) <= 16:
                resp.success, resp.message = False, f"{len(items)} experiments: must be 1..16"
                return resp
            traces: list[Trace] = []
            resp.success, resp.message = True, f"{len(items)} experiments"
            for i, item in enumerate(items):
                u_aux = None
                if item.u_aux_from >= 0:
                    if item.u_aux_from >= i or len(item.u_aux_m):
                        resp.success, resp.message = (
                            False,
                            f"experiment {item.experiment_id}: u_aux_from must name an earlier one",
                        )
                        break
                    u_aux = np.asarray(traces[item.u_aux_from].e_m)
                try:
                    trace, wall = self.experiment(item, u_aux)
                except RefusedError as exc:
                    resp.success, resp.message = False, f"experiment {item.experiment_id} refused: {exc}"
                    break
                traces.append(trace)
                resp.wall_time_s.append(wall)
                if trace.status != "ok":
                    resp.success, resp.message = (
                        False,
                        f"experiment {item.experiment_id} ({item.kind}) aborted: {trace.message}",
                    )
                    break
            resp.traces = [self.only(t, list(it.signals)) for t, it in zip(traces, items, strict=False)]
            resp.published_topics, resp.published_counts = [self.trace_pub.topic_name], [len(traces)]
            return resp

        return self.once(req, resp, run)

    def on_reset(self, req: ResetStage.Request, resp: ResetStage.Response) -> ResetStage.Response:
        cleared, self.fault = self.fault, ""
        resp.success, resp.message = True, f"reset; cleared: {cleared or 'nothing'}"
        return resp


def main(args: list[str] | None = None, stage: type[MinimalStage] = MinimalStage) -> int:
    """Run ``stage`` (the node class) until Ctrl-C or SIGTERM."""
    rclpy.init(args=args if args is not None else sys.argv)
    node = stage()
    executor = MultiThreadedExecutor(num_threads=4)
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown(timeout_sec=2.0)
        node.destroy_node()
        if rclpy.ok():  # type: ignore[attr-defined]
            rclpy.shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

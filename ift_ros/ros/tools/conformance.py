"""``ift-ros conformance``: check whatever answers at the stage's names against ``docs/stage-contract.md``.

A battery of checks (:data:`CHECKS`), run in order against ``/stage`` (or ``/NS/stage``) with a controller node
publishing ``controller/realisation``; each names the section of the contract it holds the stage to (its ``rule``
starts with the section's title) and ends ``pass``, ``fail`` or
``skip`` with a reason. The stage is left as it was found, active: every parameter the battery changes is set
back, a safe state it caused is reset. Every required check must pass; an optional one covers what the contract
lets a stage leave out (an interlock parameter to tighten, diagnostics, a paced run to deactivate) and is skipped
when the stage has not got it, but fails when what it has breaks the rule.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from ift_ros_msgs.msg import ControllerRealisation, ExperimentRequest, TelemetryBatch, Trace
from ift_ros_msgs.srv import ResetStage, RunExperiment, RunExperiments
from lifecycle_msgs.srv import ChangeState, GetAvailableTransitions, GetState
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from std_msgs.msg import String

from ift_ros.core.identify.frf import identification_excitation
from ift_ros.core.model.reference import ReferenceSpec
from ift_ros.core.tune.feedforward import feedforward_force
from ift_ros.errors import IftRosError
from ift_ros.ros import convert
from ift_ros.ros.contract import CONTRACT_VERSION, UNSTATED_VERSION, VERSION_PARAMETER, parse_version, refusal
from ift_ros.ros.names import qualified
from ift_ros.ros.runtime import ALIVE, ALIVE_PERIOD_S, ALIVE_TIMEOUT_S, LATCHED, STREAM, TELEMETRY, TRACES
from ift_ros.ros.runtime.diagnostics import KEYS
from ift_ros.ros.runtime.liveness import answer_grace_s
from ift_ros.ros.tools.client import GraphClient

TRACE_SIGNALS = ("t_s", "r_m", "y_m", "e_m", "u_aux_m", "u_fb_n", "u_ff_n", "force_n", "v_m", "noise_m")
SHORT_S = 0.02
"""Length of the battery's experiments, s (at standstill: ``reference: false``)."""
CALL_S = 30.0
"""Bound of one service call, s."""
DISCOVERY_S = 20.0
"""How long the stage's interfaces may take to be discovered, s."""
BEATS = 6
"""Heartbeats listened to."""
TRIP_LIMIT_M = 1e-7
"""The following-error limit the interlock check tightens to, m; its step ``TRIP_STEP_M`` trips it."""
TRIP_STEP_M = 1e-5
TRIP_AT = 20
"""The sample at which the interlock check's ``u_aux`` steps."""
INFLIGHT_S = 3.0
"""Length of the experiment the deactivate check stops, s."""
REFERENCES = (
    ReferenceSpec("scan_and_return", 0.1, 1.0, 100.0, 0.2, lead_time_s=0.02, dwell_time_s=0.05),
    ReferenceSpec("point_to_point", -0.05, 2.0, 400.0, 0.1, lead_time_s=0.0, settle_time_s=0.02),
)
"""The references the ``reference`` check runs whole (both types, third order; the second moves the negative way
with a triangular acceleration: ``v < a_max^2 / j_max``)."""
SNAP_REFERENCE = ReferenceSpec(
    "point_to_point", 0.05, 2.0, 400.0, 0.1, lead_time_s=0.01, settle_time_s=0.02, s_max_m_s4=2e5
)
"""The fourth-order reference it runs too (the jerk ramps over 2 ms); a stage that runs third-order references only
may refuse it, naming ``s_max_m_s4``."""
REFERENCE_TOL_M = 1e-9
"""How far ``r_m`` may be from the closed-form reference, m (the tuner's bound)."""
VERSION_AHEAD = 1000
"""How far above the loaded realisation's version the ``version_wait`` check asks (a version no one loads)."""
VERSION_WAIT_S = 5.0
VERSION_WAIT_SLACK_S = 0.25
"""A stage waits at least this long for a ``controller_version`` not yet loaded (s), less the slack for the call's
own travel (s)."""
EXCITATION_RMS_M = 1e-7
EXCITATION_S = 0.05
"""The excitation check's experiment: its RMS (m) and length (s); its band edge is a fifth of the sample rate."""
STAGE_KEYS = (*KEYS, VERSION_PARAMETER)
"""The keys of the stage's diagnostics status."""

REQUIRED_SERVICES = {
    "stage/run_experiment": "ift_ros_msgs/srv/RunExperiment",
    "stage/run_experiments": "ift_ros_msgs/srv/RunExperiments",
    "stage/reset": "ift_ros_msgs/srv/ResetStage",
    "stage/get_state": "lifecycle_msgs/srv/GetState",
    "stage/change_state": "lifecycle_msgs/srv/ChangeState",
    "stage/get_available_transitions": "lifecycle_msgs/srv/GetAvailableTransitions",
}
REQUIRED_PUBLISHED = {"stage/trace": "ift_ros_msgs/msg/Trace", "stage/alive": "std_msgs/msg/String"}
REQUIRED_SUBSCRIBED = {"controller/realisation": "ift_ros_msgs/msg/ControllerRealisation"}


class RuleBrokenError(IftRosError):
    """A check's verdict: the stage breaks the rule (the message says how)."""


class UndrivableStageError(RuleBrokenError):
    """The stage speaks a contract version this battery cannot drive (the message names both): the checks after
    it are not run, their requests would be misread (a 1.0 stage takes a 1.1 request's trajectory for its
    ``call_id``)."""


class CheckSkippedError(IftRosError):
    """A check that cannot run against this stage (the message says why); optional checks only."""


@dataclass(frozen=True)
class Result:
    """One check's outcome: ``outcome`` is ``pass``, ``fail`` or ``skip``."""

    name: str
    rule: str
    required: bool
    outcome: str
    reason: str
    seconds: float = 0.0
    ran: bool = True
    """False for a check not run (the stage's interfaces missing, or a version the battery cannot drive)."""


@dataclass(frozen=True)
class Check:
    """A check: ``run(battery)`` returns the pass reason, or raises :class:`RuleBrokenError` (fail) or
    :class:`CheckSkippedError` (skip)."""

    name: str
    rule: str
    required: bool
    run: Callable[[Battery], str] = field(repr=False)


def _fail(why: str) -> RuleBrokenError:
    return RuleBrokenError(why)


class Battery:
    """The state the checks share: the client, the stage's names, what was learnt on the way.

    Parameters
    ----------
    client : GraphClient
        On the stage's domain and namespace.
    """

    def __init__(self, client: GraphClient) -> None:
        self.client = client
        self.node = client.node
        self.stage = qualified(client.namespace, "stage")
        self.traces: list[Trace] = []
        self.telemetry: list[tuple[int, int]] = []
        self.beats: list[tuple[float, str]] = []
        self.diagnostics: list[DiagnosticArray] = []
        self.realisation: ControllerRealisation | None = None
        self._next_id = 900_000_000 + (os.getpid() % 1000) * 1000
        n = self.node
        n.create_subscription(Trace, "stage/trace", self.traces.append, TRACES)
        n.create_subscription(TelemetryBatch, "stage/telemetry", self._on_telemetry, TELEMETRY)
        n.create_subscription(String, "stage/alive", self._on_beat, ALIVE)
        n.create_subscription(DiagnosticArray, "diagnostics", self.diagnostics.append, STREAM)
        n.create_subscription(ControllerRealisation, "controller/realisation", self._on_realisation, LATCHED)

    def _on_realisation(self, m: ControllerRealisation) -> None:
        self.realisation = m

    def _on_telemetry(self, m: Any) -> None:
        self.telemetry.append((int(m.experiment_id), int(m.first_index)))

    def _on_beat(self, m: Any) -> None:
        self.beats.append((time.monotonic(), str(m.data)))

    # -- helpers ------------------------------------------------------------------------------------------
    def new_id(self) -> int:
        self._next_id += 1
        return self._next_id

    def call(self, srv: Any, name: str, request: Any, timeout_s: float = CALL_S) -> Any:
        try:
            return self.client.call(srv, name, request, timeout_s, discovery_timeout_s=DISCOVERY_S)
        except IftRosError as exc:
            raise _fail(f"{name}: {exc}") from None

    def state(self) -> str:
        return str(self.call(GetState, "stage/get_state", GetState.Request()).current_state.label)

    def transition(self, label: str) -> bool:
        """As ``ros2 lifecycle set``: the available transitions, then ``ChangeState`` with the one named ``label``."""
        available = self.call(
            GetAvailableTransitions, "stage/get_available_transitions", GetAvailableTransitions.Request()
        ).available_transitions
        found = [t.transition for t in available if t.transition.label == label]
        if not found:
            return False
        return bool(self.call(ChangeState, "stage/change_state", ChangeState.Request(transition=found[0])).success)

    def bring_up(self) -> str:
        """Bring the stage to active from wherever it is; returns the state it was found in."""
        found = self.state()
        for label in {"unconfigured": ("configure", "activate"), "inactive": ("activate",)}.get(found, ()):
            if not self.transition(label):
                raise _fail(f"{label} refused (from {self.state()})")
        return found

    def version(self) -> int:
        if self.realisation is None and not self.client.spin_until(lambda: self.realisation is not None, 10.0):
            raise _fail("no controller/realisation within 10 s: start the controller (launch.py --nodes controller)")
        assert self.realisation is not None
        return int(self.realisation.version)

    def ts_s(self) -> float:
        self.version()
        assert self.realisation is not None
        return float(self.realisation.ts_s)

    def experiment(self, **fields: Any) -> Any:
        fields.setdefault("experiment_id", self.new_id())
        fields.setdefault("kind", "conformance")
        fields.setdefault("duration_s", SHORT_S)
        fields.setdefault("reference", False)
        return self.call(RunExperiment, "stage/run_experiment", RunExperiment.Request(**fields))

    def good(self, **fields: Any) -> Any:
        resp = self.experiment(**fields)
        if not resp.success:
            raise _fail(f"a valid experiment was refused: {resp.message}")
        return resp

    def parameter(self, name: str) -> Any:
        """The stage's parameter ``name`` (a ``ParameterValue``), None when it does not declare it."""
        values = self.call(GetParameters, "stage/get_parameters", GetParameters.Request(names=[name])).values
        return values[0] if values and values[0].type != ParameterType.PARAMETER_NOT_SET else None

    def set_parameter(self, name: str, value: ParameterValue) -> tuple[bool, str]:
        req = SetParameters.Request(parameters=[ParameterMsg(name=name, value=value)])
        r = self.call(SetParameters, "stage/set_parameters", req).results[0]
        return bool(r.successful), str(r.reason)

    def traces_of(self, experiment_id: int) -> list[Trace]:
        return [t for t in self.traces if int(t.experiment_id) == experiment_id]

    def wait_trace(self, experiment_id: int, timeout_s: float = 10.0) -> bool:
        return self.client.spin_until(lambda: bool(self.traces_of(experiment_id)), timeout_s)


def _double(x: float) -> ParameterValue:
    return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(x))


# -- the checks -----------------------------------------------------------------------------------------------
def check_interfaces(b: Battery) -> str:
    node = b.node
    deadline = time.monotonic() + DISCOVERY_S
    while True:
        services = dict(node.get_service_names_and_types())
        missing = [
            f"{qualified(b.client.namespace, s)} ({t})"
            for s, t in REQUIRED_SERVICES.items()
            if t not in services.get(qualified(b.client.namespace, s), [])
        ]
        pubs = subs = []
        name, ns = b.stage.rsplit("/", 1)[1], b.stage.rsplit("/", 1)[0] or "/"
        if (name, ns) in node.get_node_names_and_namespaces():
            published = dict(node.get_publisher_names_and_types_by_node(name, ns))
            subscribed = dict(node.get_subscriber_names_and_types_by_node(name, ns))
            pubs = [
                f"publishes {qualified(b.client.namespace, t)} ({ty})"
                for t, ty in REQUIRED_PUBLISHED.items()
                if ty not in published.get(qualified(b.client.namespace, t), [])
            ]
            subs = [
                f"subscribes {qualified(b.client.namespace, t)} ({ty})"
                for t, ty in REQUIRED_SUBSCRIBED.items()
                if ty not in subscribed.get(qualified(b.client.namespace, t), [])
            ]
        else:
            pubs = [f"no node {b.stage}"]
        missing += pubs + subs
        if not missing:
            return f"{len(REQUIRED_SERVICES)} services, {len(REQUIRED_PUBLISHED)} topics, controller/realisation"
        if time.monotonic() > deadline:
            raise _fail("missing: " + "; ".join(missing))
        b.client.spin_until(lambda: False, 0.2)


def check_heartbeat(b: Battery) -> str:
    start = len(b.beats)
    bound = BEATS * ALIVE_PERIOD_S * 5
    if not b.client.spin_until(lambda: len(b.beats) - start >= BEATS, bound):
        raise _fail(f"{len(b.beats) - start} beats on stage/alive in {bound:g} s (every {ALIVE_PERIOD_S} s expected)")
    beats = b.beats[start:]
    instances = {d for _, d in beats}
    if len(instances) != 1 or "" in instances:
        raise _fail(f"the beats name {sorted(instances)}: one non-empty process instance expected")
    gaps = np.diff([t for t, _ in beats])
    if gaps.max() >= ALIVE_TIMEOUT_S:
        raise _fail(f"a gap of {gaps.max():.2f} s between beats: callers take the stage as gone at {ALIVE_TIMEOUT_S} s")
    return f"{len(beats)} beats, mean period {gaps.mean():.3f} s, instance {beats[-1][1]}"


def check_lifecycle(b: Battery) -> str:
    found = b.bring_up()
    if b.state() != "active":
        raise _fail(f"not active after bring-up ({b.state()})")
    if not b.transition("deactivate") or b.state() != "inactive":
        raise _fail(f"deactivate did not lead to inactive ({b.state()})")
    resp = b.experiment()
    if resp.success:
        b.transition("activate")
        raise _fail("an experiment ran while the stage was inactive")
    if not resp.message:
        raise _fail("the refusal while inactive gives no reason")
    if not b.transition("activate") or b.state() != "active":
        raise _fail(f"activate did not lead to active ({b.state()})")
    return f"found {found}; active -> inactive (experiment refused: {resp.message[:60]}) -> active"


def check_experiment(b: Battery) -> str:
    version = b.version()
    ts = b.ts_s()
    eid = b.new_id()
    resp = b.good(experiment_id=eid, controller_version=version)
    t = resp.trace
    n = round(SHORT_S / ts) + 1
    lengths = {s: len(getattr(t, s)) for s in TRACE_SIGNALS}
    if set(lengths.values()) != {n}:
        raise _fail(f"signal lengths {lengths}, expected {n} each ({SHORT_S} s at ts_s {ts})")
    if float(t.ts_s) != ts:
        raise _fail(f"trace ts_s {t.ts_s}, the realisation's {ts}")
    tt = np.asarray(t.t_s)
    if not np.allclose(tt, np.arange(n) * ts, rtol=0.0, atol=1e-9):
        raise _fail(f"t_s is not k ts_s (largest deviation {np.max(np.abs(tt - np.arange(n) * ts)):.3g} s)")
    r, y, e, ua = (np.asarray(getattr(t, s)) for s in ("r_m", "y_m", "e_m", "u_aux_m"))
    scale = max(float(np.max(np.abs(y))), float(np.max(np.abs(r))), 1e-12)
    if not np.allclose(e, r - ua - y, rtol=0.0, atol=1e-9 * scale):
        raise _fail("e_m is not r_m - u_aux_m - y_m")
    if (int(t.experiment_id), str(t.kind), str(t.status)) != (eid, "conformance", "ok"):
        raise _fail(f"id/kind/status {(int(t.experiment_id), t.kind, t.status)}, expected {(eid, 'conformance', 'ok')}")
    if int(t.controller_version) != version:
        raise _fail(f"controller_version {t.controller_version}, the realisation loaded is {version}")
    if t.stamp.sec == 0 and t.stamp.nanosec == 0:
        raise _fail("the trace has no stamp")
    if not (math.isfinite(resp.wall_time_s) and resp.wall_time_s > 0.0):
        raise _fail(f"wall_time_s {resp.wall_time_s}")
    return f"{n} samples at {1 / ts:g} Hz, controller v{version}, wall {resp.wall_time_s * 1e3:.1f} ms"


def check_trace_topic(b: Battery) -> str:
    eid = b.new_id()
    resp = b.good(experiment_id=eid, signals=["t_s", "e_m"])
    if not b.wait_trace(eid):
        raise _fail(f"no Trace of experiment {eid} on {b.stage}/trace within 10 s")
    whole = b.traces_of(eid)[0]
    n = len(resp.trace.t_s)
    if any(len(getattr(whole, s)) != n for s in TRACE_SIGNALS):
        raise _fail("the trace on stage/trace does not carry every signal")
    asked = {s for s in TRACE_SIGNALS if len(getattr(resp.trace, s))}
    if asked != {"t_s", "e_m"}:
        raise _fail(f"signals [t_s, e_m] asked for, the answer carries {sorted(asked)}")
    counts = dict(zip(resp.published_topics, resp.published_counts, strict=False))
    relative = [t for t in resp.published_topics if not t.startswith("/")]
    if relative:
        raise _fail(f"published_topics {relative}: full names expected (/stage/trace, /NS/stage/trace)")
    topic = f"{b.stage}/trace"
    if counts.get(topic) != 1:
        raise _fail(f"published_counts says {counts.get(topic)} for {topic}, 1 was published")
    return f"whole trace on {topic}, answer with the 2 signals asked for, counted"


def check_batch(b: Battery) -> str:
    version = b.version()
    item = {"kind": "conformance", "duration_s": SHORT_S, "reference": False, "controller_version": version}
    items = [
        ExperimentRequest(experiment_id=b.new_id(), **item),
        ExperimentRequest(experiment_id=b.new_id(), u_aux_from=0, **item),
    ]
    resp = b.call(RunExperiments, "stage/run_experiments", RunExperiments.Request(experiments=items))
    if not resp.success or len(resp.traces) != 2:
        raise _fail(f"a batch of 2: success {resp.success}, {len(resp.traces)} traces ({resp.message})")
    if list(resp.traces[1].u_aux_m) != list(resp.traces[0].e_m):
        raise _fail("u_aux_from=0: the second experiment's u_aux_m is not the first's e_m")
    own = [ExperimentRequest(experiment_id=b.new_id(), **item), ExperimentRequest(u_aux_from=1, **item)]
    bad = b.call(RunExperiments, "stage/run_experiments", RunExperiments.Request(experiments=own))
    if bad.success or len(bad.traces) > 1 or not bad.message:  # whether item 0 ran is batch_refusal's rule
        raise _fail(f"u_aux_from naming its own item: success {bad.success}, {len(bad.traces)} traces (refuse it)")
    return "2 experiments back to back, the second's u_aux the first's error; a u_aux_from of its own item refused"


def check_version(b: Battery) -> str:
    value = b.parameter(VERSION_PARAMETER)
    if value is None or value.type != ParameterType.PARAMETER_STRING:
        raise UndrivableStageError(refusal(UNSTATED_VERSION, stated=False) or f"no string {VERSION_PARAMETER}")
    stated = str(value.string_value)
    if parse_version(stated) is None:
        raise UndrivableStageError(f"{VERSION_PARAMETER} {stated!r} is not MAJOR.MINOR")
    why = refusal(stated)
    if why:
        raise UndrivableStageError(why)
    ok, _ = b.set_parameter(VERSION_PARAMETER, ParameterValue(type=ParameterType.PARAMETER_STRING, string_value="0.0"))
    if ok:
        b.set_parameter(VERSION_PARAMETER, value)
        raise _fail(f"{VERSION_PARAMETER} could be set: it must be read-only")
    return f"{VERSION_PARAMETER} {stated} (read-only); this battery speaks {CONTRACT_VERSION}"


def check_reference(b: Battery) -> str:
    version = b.version()
    assert b.realisation is not None
    params = convert.realised_params_from_msg(b.realisation)
    ts = b.ts_s()
    worst_r, worst_ff, lengths, ran = 0.0, 0.0, [], []
    snap = "; the snap-limited one refused (third order only)"
    for spec in (*REFERENCES, SNAP_REFERENCE):
        profile = spec.profile()
        resp = b.experiment(
            duration_s=0.0,
            reference=True,
            controller_version=version,
            trajectory=convert.reference_to_msg(spec),
            signals=["t_s", "r_m", "u_ff_n"],
        )
        if not resp.success and spec is SNAP_REFERENCE and "s_max_m_s4" in resp.message:
            break
        if not resp.success:
            raise _fail(f"a valid experiment was refused: {resp.message}")
        if spec is SNAP_REFERENCE:
            snap = ""
        n = round(profile.duration_s / ts) + 1
        t = np.arange(n, dtype=np.float64) * ts
        r, u_ff = np.asarray(resp.trace.r_m), np.asarray(resp.trace.u_ff_n)
        if len(r) != n or len(u_ff) != n:
            raise _fail(f"{spec.type}: {len(r)} samples of r_m, the trajectory's {profile.duration_s:.6g} s is {n}")
        dr = float(np.max(np.abs(r - profile.sample(t).pos_m)))
        if dr > REFERENCE_TOL_M:
            k = int(np.argmax(np.abs(r - profile.sample(t).pos_m)))
            raise _fail(f"{spec.type}: r_m off the trajectory by {dr:.3g} m at sample {k} (> {REFERENCE_TOL_M:g} m)")
        want = feedforward_force(params, profile, t)
        dff = float(np.max(np.abs(u_ff - want)))
        if dff > 1e-9 * max(float(np.max(np.abs(want))), 1e-3):
            k = int(np.argmax(np.abs(u_ff - want)))
            raise _fail(f"{spec.type}: u_ff_n off the feedforward by {dff:.3g} N at sample {k}")
        worst_r, worst_ff = max(worst_r, dr), max(worst_ff, dff)
        lengths.append(n)
        ran.append(f"{spec.type}{' (snap-limited)' if spec.s_max_m_s4 else ''}")
    return (
        f"{', '.join(ran)} whole ({lengths} samples): r_m within {worst_r:.2g} m, u_ff_n within {worst_ff:.2g} N" + snap
    )


def check_excitation(b: Battery) -> str:
    ts = b.ts_s()
    f_max = 0.2 / ts
    eid = b.new_id()
    resp = b.experiment(
        experiment_id=eid,
        duration_s=EXCITATION_S,
        excitation_rms_m=EXCITATION_RMS_M,
        excitation_f_max_hz=f_max,
        signals=["u_aux_m", "y_m"],
    )
    if not resp.success:
        if "excitation" not in resp.message:
            raise _fail(f"the excitation was refused without naming it: {resp.message}")
        raise CheckSkippedError(f"the stage does not make the excitation: {resp.message}")
    want = identification_excitation(eid, duration_s=EXCITATION_S, rms_m=EXCITATION_RMS_M, f_max_hz=f_max, ts_s=ts)
    got = np.asarray(resp.trace.u_aux_m)
    if got.shape != want.shape or not np.allclose(got, want, rtol=0.0, atol=1e-9 * EXCITATION_RMS_M):
        off = float(np.max(np.abs(got - want))) if got.shape == want.shape else math.inf
        raise _fail(f"u_aux_m is not the excitation of experiment {eid} (off by {off:.3g} m; {got.shape} samples)")
    return f"experiment {eid}: {len(got)} samples as the formula makes them"


def _bad_excitations(ts_s: float) -> tuple[tuple[str, dict[str, Any]], ...]:
    """What the page's excitation rules refuse, each as ``(what, request fields)`` (the rest a good excitation)."""
    n = round(EXCITATION_S / ts_s) + 1
    return (
        ("excitation_f_max_hz=0", {"excitation_f_max_hz": 0.0}),
        ("excitation_f_max_hz=-1", {"excitation_f_max_hz": -1.0}),
        (f"excitation_f_max_hz={0.5 / ts_s:g} (Nyquist)", {"excitation_f_max_hz": 0.5 / ts_s}),
        ("excitation_f_max_hz=nan", {"excitation_f_max_hz": math.nan}),
        ("excitation_rms_m<0", {"excitation_rms_m": -EXCITATION_RMS_M}),
        ("excitation_rms_m=nan", {"excitation_rms_m": math.nan}),
        ("an excitation with duration_s=0", {"duration_s": 0.0}),
        ("an excitation with u_aux_m given", {"u_aux_m": [0.0] * n}),
    )


def check_excitation_refusal(b: Battery) -> str:
    ts = b.ts_s()
    good = {"duration_s": EXCITATION_S, "excitation_rms_m": EXCITATION_RMS_M, "excitation_f_max_hz": 0.2 / ts}
    first = b.experiment(**good)
    if not first.success:
        raise CheckSkippedError(f"the stage does not make the excitation: {first.message}")
    bad = _bad_excitations(ts)
    for what, change in bad:
        resp = b.experiment(**{**good, **change})
        if resp.success:
            raise _fail(f"{what} was run, not refused")
        if not resp.message:
            raise _fail(f"{what} was refused without a reason")
        if len(resp.trace.t_s):
            raise _fail(f"{what} was refused with a trace")
    b.good(**good)
    return f"{len(bad)} bad excitations refused with reasons; the next one runs"


BAD_TRAJECTORIES: tuple[tuple[str, dict[str, Any]], ...] = (
    ("trajectory.type='bogus'", {"type": "bogus"}),
    ("trajectory.scan_velocity_m_s=0", {"scan_velocity_m_s": 0.0}),
    ("trajectory.a_max_m_s2=-1", {"a_max_m_s2": -1.0}),
    ("trajectory.j_max_m_s3=nan", {"j_max_m_s3": math.nan}),
    ("trajectory.lead_time_s=-1", {"lead_time_s": -1.0}),
    ("trajectory.settle_time_s=0.1 on scan_and_return", {"settle_time_s": 0.1}),
)


def check_trajectory_refusal(b: Battery) -> str:
    base = convert.reference_to_msg(REFERENCES[0])
    for what, change in BAD_TRAJECTORIES:
        traj = convert.reference_to_msg(REFERENCES[0])
        for k, v in change.items():
            setattr(traj, k, v)
        resp = b.experiment(duration_s=0.0, reference=True, trajectory=traj)
        if resp.success:
            raise _fail(f"{what} was run, not refused")
        if "trajectory" not in resp.message:
            raise _fail(f"{what} was refused without naming the field: {resp.message}")
    b.good(reference=True, trajectory=base, duration_s=SHORT_S)
    return f"{len(BAD_TRAJECTORIES)} bad trajectories refused naming the field; the next experiment runs"


def check_batch_refusal(b: Battery) -> str:
    version = b.version()
    item = {"kind": "conformance", "reference": False, "controller_version": version}
    first = b.new_id()
    items = [
        ExperimentRequest(experiment_id=first, duration_s=SHORT_S, **item),
        ExperimentRequest(experiment_id=b.new_id(), duration_s=-1.0, **item),
    ]
    resp = b.call(RunExperiments, "stage/run_experiments", RunExperiments.Request(experiments=items))
    if resp.success or len(resp.traces):
        raise _fail(
            f"a batch whose item 1 has duration_s -1: success {resp.success}, {len(resp.traces)} traces (none may run)"
        )
    if not resp.message:
        raise _fail("the batch was refused without a reason")
    b.client.spin_until(lambda: bool(b.traces_of(first)), 0.5)
    if b.traces_of(first):
        raise _fail(f"item 0 (experiment {first}) ran although item 1 was refused: nothing of the batch may run")
    good = ExperimentRequest(experiment_id=b.new_id(), duration_s=SHORT_S, **item)
    for what, batch in (
        ("a batch of 0", []),
        ("a batch of 17", [good] * 17),
    ):
        bad = b.call(RunExperiments, "stage/run_experiments", RunExperiments.Request(experiments=batch))
        if bad.success or len(bad.traces) or not bad.message:
            raise _fail(f"{what}: success {bad.success}, {len(bad.traces)} traces, message {bad.message!r}")
    return f"refused whole: {resp.message[:70]}; batches of 0 and 17 refused"


def check_call_id_refusal(b: Battery) -> str:
    eid = b.new_id()
    call_id = f"conformance-refused-{os.getpid()}-{eid}"
    first = b.experiment(experiment_id=eid, call_id=call_id, duration_s=-1.0)
    if first.success:
        raise _fail("duration_s -1 was run, not refused")
    again = b.experiment(experiment_id=eid, call_id=call_id)  # the same call_id, now a valid request
    if again.success or len(again.trace.t_s) or again.message != first.message:
        raise _fail(
            f"a repeat of a refused call_id got {'a run' if again.success else repr(again.message)}: "
            "the first answer (the refusal) must be given again"
        )
    b.good()
    return "the repeat of a refused call_id got the same refusal"


BAD_REQUESTS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("duration_s=-1", {"duration_s": -1.0}),
    ("duration_s=nan", {"duration_s": math.nan}),
    ("duration_s=1e9", {"duration_s": 1e9}),
    ("kind=''", {"kind": ""}),
    ("u_aux_m of 3 samples", {"u_aux_m": [0.0, 0.0, 0.0]}),
    ("u_aux_m with a NaN", {"u_aux_m": "nan-at-1"}),
    ("signals=['bogus']", {"signals": ["bogus"]}),
)


def check_refusal(b: Battery) -> str:
    ts = b.ts_s()
    n = round(SHORT_S / ts) + 1
    state = b.state()
    for what, fields in BAD_REQUESTS:
        if fields.get("u_aux_m") == "nan-at-1":
            fields = {"u_aux_m": [0.0, math.nan, *([0.0] * (n - 2))]}
        resp = b.experiment(**fields)
        if resp.success:
            raise _fail(f"{what} was run, not refused")
        if not resp.message:
            raise _fail(f"{what} was refused without a reason")
        if len(resp.trace.t_s) or len(resp.trace.e_m):
            raise _fail(f"{what} was refused with a trace")
    if b.state() != state:
        raise _fail(f"the refusals changed the lifecycle state ({state} -> {b.state()})")
    b.good()
    return f"{len(BAD_REQUESTS)} bad requests refused with reasons; still {state}, the next experiment runs"


def check_version_wait(b: Battery) -> str:
    loaded = b.version()
    want = loaded + VERSION_AHEAD
    t0 = time.monotonic()
    resp = b.experiment(controller_version=want)
    waited = time.monotonic() - t0
    if resp.success:
        raise _fail(f"controller_version {want} was never loaded ({loaded} is), yet the experiment ran")
    if len(resp.trace.t_s):
        raise _fail(f"controller_version {want}: refused with a trace")
    if str(loaded) not in resp.message:
        raise _fail(f"the refusal does not name the version loaded ({loaded}): {resp.message}")
    if waited < VERSION_WAIT_S - VERSION_WAIT_SLACK_S:
        raise _fail(f"refused after {waited:.2f} s: a stage waits at least {VERSION_WAIT_S:g} s for the version")
    b.good()
    return f"controller_version {want} refused after {waited:.1f} s naming {loaded}; the next experiment runs"


def check_call_id(b: Battery) -> str:
    eid = b.new_id()
    call_id = f"conformance-{os.getpid()}-{eid}"
    first = b.good(experiment_id=eid, call_id=call_id)
    # a stage may answer `pending` to a repeat while its first answer may still be crossing a slow link: wait that out
    b.client.spin_until(lambda: False, answer_grace_s(convert.answer_bytes(first)) + 0.1)
    again = b.experiment(experiment_id=eid, call_id=call_id)
    if not again.success:
        raise _fail(f"the repeat was not answered as the first: {again.message}")
    if list(again.trace.y_m) != list(first.trace.y_m) or again.trace.stamp != first.trace.stamp:
        raise _fail("the repeat's trace differs from the first answer's (the experiment ran again)")
    b.wait_trace(eid)
    b.client.spin_until(lambda: False, 0.5)  # a second run's trace would follow within this
    runs = len(b.traces_of(eid))
    if runs > 1:
        raise _fail(f"{runs} traces of experiment {eid} on stage/trace: a repeated call_id must run once")
    return "the repeat got the first answer" + ("; one trace published" if runs else "")


def check_interlock(b: Battery) -> str:
    name = "interlocks.following_error_limit_m"
    before = b.parameter(name)
    if before is None:
        raise CheckSkippedError(f"the stage declares no {name}: no interlock can be provoked")
    ok, why = b.set_parameter(name, _double(TRIP_LIMIT_M))
    if not ok:
        raise CheckSkippedError(f"{name} cannot be tightened to {TRIP_LIMIT_M:g}: {why}")
    try:
        ts = b.ts_s()
        n = round(SHORT_S / ts) + 1
        step = [0.0] * TRIP_AT + [TRIP_STEP_M] * (n - TRIP_AT)
        resp = b.experiment(u_aux_m=step, controller_version=b.version())
        t = resp.trace
        if resp.success or t.status != "aborted":
            raise _fail(
                f"|e| ~ {TRIP_STEP_M:g} m above a limit of {TRIP_LIMIT_M:g} m: success {resp.success}, "
                f"status {t.status!r}"
            )
        if not (resp.message and t.message):
            raise _fail("the abort names no reason")
        e = np.asarray(t.e_m)
        # it trips at the step at the latest (a stage's own disturbance may trip it before)
        if (
            not 0 < len(e) <= TRIP_AT + 1
            or not np.all(np.isfinite(e))
            or abs(e[-1]) <= TRIP_LIMIT_M
            or (len(e) > 1 and np.max(np.abs(e[:-1])) > TRIP_LIMIT_M)
        ):
            raise _fail(
                f"the aborted trace holds {len(e)} samples (the step at {TRIP_AT}): it must end with the sample that "
                "tripped the interlock (|e| beyond the limit), every earlier one within it"
            )
        refused = b.experiment()
        if refused.success:
            raise _fail("after the trip, an experiment ran: the stage must stay in its safe state until reset")
        reset = b.call(ResetStage, "stage/reset", ResetStage.Request())
        if not reset.success:
            raise _fail(f"stage/reset refused: {reset.message}")
    finally:
        b.set_parameter(name, before)
        b.call(ResetStage, "stage/reset", ResetStage.Request())
    b.good()
    return f"aborted at sample {len(e)}: {t.message[:50]}; refused until reset"


def check_deactivate_in_flight(b: Battery) -> str:
    rtf = b.parameter("real_time_factor")
    if rtf is not None and rtf.double_value != 1.0:
        b.set_parameter("real_time_factor", _double(1.0))
    try:
        ts = b.ts_s()
        eid = b.new_id()
        client = b.node.create_client(RunExperiment, "stage/run_experiment")
        future = client.call_async(
            RunExperiment.Request(experiment_id=eid, kind="conformance", duration_s=INFLIGHT_S, reference=False)
        )
        started = b.client.spin_until(lambda: any(i == eid for i, _ in b.telemetry) or future.done(), INFLIGHT_S)
        if not started:  # no telemetry: a stage may leave it out; then half a second into it
            b.client.spin_until(future.done, 0.5)
        if future.done():
            raise CheckSkippedError(
                f"the {INFLIGHT_S:g} s experiment ended before it could be deactivated (not paced?)"
            )
        t0 = time.monotonic()
        if not b.transition("deactivate"):
            raise _fail("deactivate refused during an experiment")
        if not b.client.spin_until(future.done, CALL_S):
            raise _fail(f"no answer {CALL_S:g} s after the deactivate")
        resp = future.result()
        b.node.destroy_client(client)
        after_s = time.monotonic() - t0
        if resp.success:
            raise _fail("the experiment ran to its end although the stage was deactivated")
        if "deactivat" not in resp.message:
            raise _fail(f"the answer does not say the stage was deactivated: {resp.message}")
        if len(resp.trace.t_s) >= round(INFLIGHT_S / ts) + 1:
            raise _fail("the trace is whole: it must end where the experiment stopped")
    finally:
        if b.state() == "inactive":
            b.transition("activate")
        if rtf is not None and rtf.double_value != 1.0:
            b.set_parameter("real_time_factor", rtf)
    b.good()
    return f"stopped at sample {len(resp.trace.t_s)}, answered {after_s:.2f} s after the deactivate"


def check_diagnostics(b: Battery) -> str:
    def mine() -> list[Any]:
        return [s for a in b.diagnostics for s in a.status if s.name == b.stage]

    if not b.client.spin_until(lambda: bool(mine()), 5.0):
        raise CheckSkippedError(f"no DiagnosticStatus named {b.stage} on diagnostics within 5 s")
    status = mine()[-1]
    keys = {kv.key for kv in status.values}
    missing = [k for k in STAGE_KEYS if k not in keys]
    if missing:
        raise _fail(f"the status lacks {missing}")
    level = status.level[0] if isinstance(status.level, bytes) else int(status.level)
    if level not in (0, 1, 2):
        raise _fail(f"level {level}: OK (0), WARN (1) or ERROR (2)")
    return f"level {level}: {status.message}"


CHECKS: tuple[Check, ...] = (
    Check("interfaces", "Required interfaces: names and types", True, check_interfaces),
    Check("version", "Contract version: stated, read-only, drivable", True, check_version),
    Check("heartbeat", "Liveness: stage/alive every 0.2 s, one instance", True, check_heartbeat),
    Check("lifecycle", "Lifecycle: experiments only when active", True, check_lifecycle),
    Check("experiment", "An experiment: shape, timing, loop identity, version", True, check_experiment),
    Check(
        "reference",
        "The reference: whole, r_m to 1e-9 m, u_ff_n",
        True,
        check_reference,
    ),
    Check("trace_topic", "An experiment: stage/trace, signals, published_*", True, check_trace_topic),
    Check("batch", "A batch: in order, u_aux_from", True, check_batch),
    Check("batch_refusal", "A batch: a bad item refuses it whole", True, check_batch_refusal),
    Check("refusal", "What a stage refuses: reason given, nothing changed", True, check_refusal),
    Check("trajectory_refusal", "What a stage refuses: a bad trajectory", True, check_trajectory_refusal),
    Check("version_wait", "What a stage refuses: a controller_version not loaded in time", True, check_version_wait),
    Check("call_id", "Repeated call_id: answered once", True, check_call_id),
    Check("call_id_refusal", "Repeated call_id: a refusal remembered too", True, check_call_id_refusal),
    Check(
        "excitation",
        "The identification excitation: formula, f_max_hz",
        False,
        check_excitation,
    ),
    Check(
        "excitation_refusal",
        "The identification excitation: f_max_hz, rms_m, duration_s, u_aux_m",
        False,
        check_excitation_refusal,
    ),
    Check("interlock", "Interlocks and the safe state", False, check_interlock),
    Check("deactivate", "Lifecycle: deactivate stops an experiment in flight", False, check_deactivate_in_flight),
    Check("diagnostics", "Diagnostics: the stage's status, its keys and level", False, check_diagnostics),
)
"""The battery, in the order it runs (each check may rely on the earlier ones: the stage found and active)."""


def run_battery(client: GraphClient, checks: Sequence[Check] = CHECKS) -> list[Result]:
    """Run ``checks`` against the stage ``client`` sees. A failed ``interfaces`` check stops the ones after it (they
    need the stage to answer), and so does a stage of a contract version the battery cannot drive
    (:class:`UndrivableStageError`: its requests would be misread); each of those is failed (required) or skipped
    (optional), saying why it did not run."""
    b = Battery(client)
    results: list[Result] = []
    for check in checks:
        t0 = time.monotonic()
        stop = ""
        try:
            outcome, reason = "pass", check.run(b)
        except CheckSkippedError as exc:
            outcome, reason = ("skip" if not check.required else "fail"), str(exc)
        except UndrivableStageError as exc:
            outcome, reason = "fail", str(exc)
            stop = f"not run: this battery speaks contract {CONTRACT_VERSION} and cannot drive the stage ({check.name})"
        except RuleBrokenError as exc:
            outcome, reason = "fail", str(exc)
        except Exception as exc:  # a stage that answers nonsense: the check fails, the battery goes on
            outcome, reason = "fail", f"{type(exc).__name__}: {exc}"
        results.append(Result(check.name, check.rule, check.required, outcome, reason, time.monotonic() - t0))
        if check.name == "interfaces" and outcome == "fail":
            stop = "the stage's interfaces are missing"
        if stop:
            results += [
                Result(c.name, c.rule, c.required, "fail" if c.required else "skip", stop, ran=False)
                for c in checks[len(results) :]
            ]
            break
    return results


def passed(results: Sequence[Result]) -> bool:
    """True when every required check passed and no optional one failed (an optional check is skipped when the
    stage leaves out what it needs; what the stage has must follow the contract)."""
    return all(r.outcome == "pass" for r in results if r.required) and not any(r.outcome == "fail" for r in results)


def table_rows(results: Sequence[Result]) -> list[list[str]]:
    return [
        [r.name, "required" if r.required else "optional", r.outcome, f"{r.seconds:.2f}", r.rule, r.reason]
        for r in results
    ]


TABLE_HEAD = ("check", "", "result", "s", "rule", "reason")

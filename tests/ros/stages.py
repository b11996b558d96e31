"""Stages for the conformance tests: the example of ``examples/minimal_stage.py`` as it is, and broken copies of it,
each breaking one rule of ``docs/stage-contract.md`` (:data:`BROKEN`: the check that must catch it).

``python -m tests.ros.stages KIND [--ros-args ...]`` runs one (``ok``, a key of :data:`BROKEN`, or ``delayed``: the
second stage written from the page, :mod:`tests.ros.delayed_stage`).
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[2]
EXAMPLE = REPO / "examples" / "minimal_stage.py"


def example() -> Any:
    """The example module, loaded from its file (it is no package)."""
    spec = importlib.util.spec_from_file_location("minimal_stage", EXAMPLE)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["minimal_stage"] = module
    spec.loader.exec_module(module)
    return module


def broken_classes(ms: Any) -> dict[str, type]:
    """Check name -> a stage that breaks the rule that check names."""
    from ift_ros_msgs.srv import RunExperiments

    class NoBatchService(ms.MinimalStage):  # interfaces: run_experiments missing (served under another name)
        def create_service(self, srv_type: Any, name: str, *a: Any, **kw: Any) -> Any:
            if srv_type is RunExperiments:
                name = "~/run_batch"
            return super().create_service(srv_type, name, *a, **kw)

    class SlowHeart(ms.MinimalStage):  # heartbeat: every 2 s
        def beat(self, pub: Any, instance: str) -> None:
            while self.context.ok():
                pub.publish(ms.String(data=instance))
                time.sleep(2.0)

    class IgnoresLifecycle(ms.MinimalStage):  # lifecycle: runs while inactive (stops the one in flight, though)
        def halt(self, state: str) -> Any:
            done = super().halt(state)
            self.stop.clear()
            return done

        def check(self, req: Any, u_aux: Any) -> Any:
            state, self.state = self.state, "active"  # type: ignore[has-type]
            try:
                return super().check(req, u_aux)
            finally:
                self.state = state

        def experiment(self, req: Any, u_aux: Any = None) -> Any:
            state, self.state = self.state, "active"  # type: ignore[has-type]
            try:
                return super().experiment(req, u_aux)
            finally:
                self.state = state

    class OneSampleShort(ms.MinimalStage):  # experiment: N = round(d / ts) samples, not + 1, at standstill
        def check(self, req: Any, u_aux: Any) -> Any:
            if req.reference or req.excitation_rms_m:
                return super().check(req, u_aux)
            n, u, segs = super().check(req, None if u_aux is None else np.append(u_aux, 0.0))
            return n - 1, u[:-1], segs

    class NoTraceTopic(ms.MinimalStage):  # trace_topic: nothing on stage/trace
        def experiment(self, req: Any, u_aux: Any = None) -> Any:
            publish, self.trace_pub.publish = self.trace_pub.publish, lambda m: None
            try:
                return super().experiment(req, u_aux)
            finally:
                self.trace_pub.publish = publish

    class BatchIgnoresUauxFrom(ms.MinimalStage):  # batch: u_aux_from ignored
        def on_run_batch(self, req: Any, resp: Any) -> Any:
            for item in req.experiments:
                item.u_aux_from = -1
            return super().on_run_batch(req, resp)

    class RunsAnyKind(ms.MinimalStage):  # refusal: an empty kind is run
        def check(self, req: Any, u_aux: Any) -> Any:
            if not req.kind:
                req.kind = "x"
            return super().check(req, u_aux)

    class RunsEveryRepeat(ms.MinimalStage):  # call_id: a repeat of an experiment that ran runs again
        def once(self, req: Any, resp: Any, run: Any) -> Any:
            answer = super().once(req, resp, run)
            if req.call_id and answer.success:
                with self.ids:
                    self.answered.pop(req.call_id, None)
            return answer

    class NoInterlock(ms.MinimalStage):  # interlock: the limits are never enforced
        def limits(self) -> tuple[float, float]:
            return np.inf, np.inf

    class DeactivateLetsItRun(ms.MinimalStage):  # deactivate: the experiment in flight runs on to its end
        def halt(self, state: str) -> Any:
            self.state = state
            return ms.TransitionCallbackReturn.SUCCESS

    class StatesNoVersion(ms.MinimalStage):  # version: no contract_version parameter (a 1.0 stage)
        def declare_parameter(self, name: str, *a: Any, **kw: Any) -> Any:
            return None if name == "contract_version" else super().declare_parameter(name, *a, **kw)

    class HalfSampleAhead(ms.MinimalStage):  # reference: r read at t_k + ts_s/2 (where the feedforward reads it)
        def check(self, req: Any, u_aux: Any) -> Any:
            n, u, segs = super().check(req, u_aux)
            if not segs:
                return n, u, segs
            half = self.ts_s / 2
            if segs[0][0] < half:  # no lead to take the half sample from
                return n, u, segs
            return n, u, [(segs[0][0] - half, 0.0), *segs[1:], (half, 0.0)]

    class RunsGoodItemsFirst(ms.MinimalStage):  # batch_refusal: items run one by one until one is refused
        def on_run_batch(self, req: Any, resp: Any) -> Any:
            traces: list[Any] = []
            resp.success, resp.message = True, "ran"
            for item in req.experiments:
                if 0 <= item.u_aux_from < len(traces):  # else the batch of one refuses it
                    item.u_aux_m, item.u_aux_from = list(traces[item.u_aux_from].e_m), -1
                one = super().on_run_batch(RunExperiments.Request(experiments=[item]), RunExperiments.Response())
                traces += list(one.traces)
                if not one.success:
                    resp.success, resp.message = False, one.message
                    break
            resp.traces = traces
            resp.published_topics, resp.published_counts = [self.trace_pub.topic_name], [len(traces)]
            return resp

    class TakesAnyAcceleration(ms.MinimalStage):  # trajectory_refusal: a negative a_max_m_s2 is run as |a_max|
        def check(self, req: Any, u_aux: Any) -> Any:
            req.trajectory.a_max_m_s2 = abs(req.trajectory.a_max_m_s2)
            return super().check(req, u_aux)

    class SeedsByIdAlone(ms.MinimalStage):  # excitation: seeded by the experiment id alone, not [id, 0xF4F]
        def excitation(self, experiment_id: int, n: int, rms_m: float, f_max_hz: float) -> Any:
            from scipy import signal

            super().excitation(experiment_id, n, rms_m, f_max_hz)  # its refusals
            w = signal.sosfilt(
                signal.butter(8, f_max_hz, fs=1.0 / self.ts_s, output="sos"),
                np.random.default_rng(experiment_id).standard_normal(n),
            )
            return rms_m * w / np.std(w)

    class ForgetsRefusals(ms.MinimalStage):  # call_id_refusal: a refused call_id runs when it comes again
        def once(self, req: Any, resp: Any, run: Any) -> Any:
            answer = super().once(req, resp, run)
            if req.call_id and not answer.success and not answer.pending:
                with self.ids:
                    self.answered.pop(req.call_id, None)
            return answer

    class TakesAnyRms(ms.MinimalStage):  # excitation_refusal: a negative excitation_rms_m is run as |rms|
        def check(self, req: Any, u_aux: Any) -> Any:
            req.excitation_rms_m = abs(req.excitation_rms_m)
            return super().check(req, u_aux)

    class RunsAnyVersion(ms.MinimalStage):  # version_wait: a controller_version never loaded is not waited for
        def wait_version(self, version: int) -> Any:
            return super().wait_version(0)

    class StatusWithoutMissedDeadlines(ms.MinimalStage):  # diagnostics: a key of the status left out
        def publish_health(self) -> None:
            publish = self.diag_pub.publish

            def without(msg: Any) -> None:
                for status in msg.status:
                    status.values = [kv for kv in status.values if kv.key != "missed_deadlines"]
                publish(msg)

            self.diag_pub.publish = without
            try:
                super().publish_health()
            finally:
                self.diag_pub.publish = publish

    return {
        "diagnostics": StatusWithoutMissedDeadlines,
        "excitation_refusal": TakesAnyRms,
        "version_wait": RunsAnyVersion,
        "call_id_refusal": ForgetsRefusals,
        "version": StatesNoVersion,
        "reference": HalfSampleAhead,
        "batch_refusal": RunsGoodItemsFirst,
        "trajectory_refusal": TakesAnyAcceleration,
        "excitation": SeedsByIdAlone,
        "interfaces": NoBatchService,
        "heartbeat": SlowHeart,
        "lifecycle": IgnoresLifecycle,
        "experiment": OneSampleShort,
        "trace_topic": NoTraceTopic,
        "batch": BatchIgnoresUauxFrom,
        "refusal": RunsAnyKind,
        "call_id": RunsEveryRepeat,
        "interlock": NoInterlock,
        "deactivate": DeactivateLetsItRun,
    }


BROKEN = (
    "excitation_refusal",
    "version_wait",
    "call_id_refusal",
    "version",
    "reference",
    "batch_refusal",
    "trajectory_refusal",
    "excitation",
    "interfaces",
    "heartbeat",
    "lifecycle",
    "experiment",
    "trace_topic",
    "batch",
    "refusal",
    "call_id",
    "interlock",
    "deactivate",
    "diagnostics",
)
"""The broken stages, by the check that must catch each."""


@contextmanager
def _process(module: str, args: list[str], env: dict[str, str]) -> Iterator[subprocess.Popen[str]]:
    """``python -m module args`` from the checkout, stopped on exit (killed after 10 s), its last output printed."""
    proc = subprocess.Popen(
        [sys.executable, "-m", module, *args],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        yield proc
    finally:
        proc.terminate()
        try:
            proc.wait(10.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5.0)
        assert proc.stdout is not None
        with suppress(Exception):
            print(proc.stdout.read()[-3000:])


@contextmanager
def stage_process(domain_id: int, kind: str, namespace: str = "", *params: str) -> Iterator[subprocess.Popen[str]]:
    """``tests/ros/stages.py KIND`` (the example, or a broken copy) as a process, active from the start;
    ``params`` are ``name:=value`` parameters."""
    args = ["--ros-args", "-p", "autostart:=true", *(["-r", f"__ns:={namespace}"] if namespace else [])]
    args += [x for p in params for x in ("-p", p)]
    from ift_ros.testing.graphs import graph_env

    with _process("tests.ros.stages", [kind, *args], graph_env(domain_id)) as proc:
        yield proc


@contextmanager
def stage_1_0_process(domain_id: int, *params: str) -> Iterator[subprocess.Popen[str]]:
    """The stage of contract 1.0 (:mod:`tests.ros.contract_1_0.stage`) as a process importing the 1.0 interface
    package (built first when it is not: :mod:`tests.ros.contract_1_0.build`), active from the start; ``params``
    are ``name:=value`` parameters."""
    from ift_ros.testing.graphs import graph_env
    from tests.ros.contract_1_0 import build

    args = ["--ros-args", "-p", "autostart:=true", *(x for p in params for x in ("-p", p))]
    with _process("tests.ros.contract_1_0.stage", args, build.env(graph_env(domain_id))) as proc:
        yield proc


@contextmanager
def realisation(domain_id: int, scenario: str, namespaces: list[str]) -> Iterator[None]:
    """A latched ``controller/realisation`` of ``scenario``'s controller in each namespace (what ``/controller``
    publishes), without a controller node."""
    import rclpy
    from ift_ros_msgs.msg import ControllerRealisation
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    from ift_ros.core.model.controllers import realise
    from ift_ros.core.scenario import load_scenario
    from ift_ros.ros import convert
    from ift_ros.ros.runtime import LATCHED

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
    msg = convert.realisation_to_msg(realise(load_scenario(scenario).controller), version=1)
    nodes = []
    for i, ns in enumerate(namespaces):
        node = rclpy.create_node(f"fake_controller_{i}", namespace=ns or "/", context=ctx)
        node.create_publisher(ControllerRealisation, "controller/realisation", LATCHED).publish(msg)
        nodes.append(node)
    try:
        yield
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.shutdown(context=ctx)


def main(argv: list[str]) -> int:
    kind = argv[1]
    if kind == "delayed":  # the second stage written from the page (tests/ros/delayed_stage.py)
        from tests.ros.delayed_stage import main as delayed

        return delayed(argv)
    ms = example()
    return int(ms.main(argv, ms.MinimalStage if kind == "ok" else broken_classes(ms)[kind]))


if __name__ == "__main__":
    raise SystemExit(main(sys.argv))

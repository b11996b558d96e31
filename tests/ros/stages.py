"""Stages for the conformance tests: the example of ``examples/minimal_stage.py`` as it is, and broken copies of it,
each breaking one rule of ``docs/stage-contract.md`` (:data:`BROKEN`: the check that must catch it).

``python -m tests.ros.stages KIND [--ros-args ...]`` runs one (``ok`` or a key of :data:`BROKEN`).
"""

from __future__ import annotations

import importlib.util
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "minimal_stage.py"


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

    class OneSampleShort(ms.MinimalStage):  # experiment: N = round(d / ts) samples, not + 1
        def check(self, req: Any, u_aux: Any) -> Any:
            n, u = super().check(req, None if u_aux is None else np.append(u_aux, 0.0))
            return n - 1, u[:-1]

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

    class RunsEveryRepeat(ms.MinimalStage):  # call_id: every repeat runs again
        def once(self, req: Any, resp: Any, run: Any) -> Any:
            return run(req, resp)

    class NoInterlock(ms.MinimalStage):  # interlock: the limits are never enforced
        def limits(self) -> tuple[float, float]:
            return np.inf, np.inf

    class DeactivateLetsItRun(ms.MinimalStage):  # deactivate: the experiment in flight runs on to its end
        def halt(self, state: str) -> Any:
            self.state = state
            return ms.TransitionCallbackReturn.SUCCESS

    return {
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
)
"""The broken stages, by the check that must catch each."""


def main(argv: list[str]) -> int:
    ms = example()
    kind = argv[1]
    return int(ms.main(argv, ms.MinimalStage if kind == "ok" else broken_classes(ms)[kind]))


if __name__ == "__main__":
    raise SystemExit(main(sys.argv))

"""The stage's state and its experiments without ROS: a StageRunner driven with its own options, log, heartbeat and
telemetry; the refusals, the version wait, the trip and the stop by their messages, the heartbeat's bound worked
out by hand, and the lockstep path (scipy's ``sosfilt`` as the controller, through a ControlLink) against the
embedded loop."""

from __future__ import annotations

import math
import subprocess
import sys
from dataclasses import replace
from typing import Any

import numpy as np
import pytest
import scipy.signal as sig

from ift_ros.core.emulate.stage_loop import OnSample
from ift_ros.core.emulate.testbed import SimulatedTestbed
from ift_ros.core.emulate.trace import Trace
from ift_ros.core.model.controllers import realise
from ift_ros.core.scenario import load_scenario
from ift_ros.errors import ExperimentAbortedError, InvalidParameterError
from ift_ros.ros.errors import GraphError
from ift_ros.ros.nodes import lockstep
from ift_ros.ros.nodes.options import StageOptions
from ift_ros.ros.nodes.stage_runner import StageRunner

pytestmark = pytest.mark.ros

SCENARIO = "mass_damper_quick"


class Log:
    def __init__(self) -> None:
        self.lines: list[tuple[str, str]] = []

    def debug(self, message: str) -> None:
        self.lines.append(("debug", message))

    def info(self, message: str) -> None:
        self.lines.append(("info", message))

    def warning(self, message: str) -> None:
        self.lines.append(("warning", message))

    def error(self, message: str) -> None:
        self.lines.append(("error", message))


class Rig:
    """A StageRunner with everything the node would hand it made here; ``controller`` answers lockstep samples
    with scipy's ``sosfilt`` on the loaded realisation's sections."""

    def __init__(self, **options: Any) -> None:
        self.options = StageOptions(scenario=SCENARIO, **options)
        self.limits: dict[str, float] = {}
        self.log = Log()
        self.heartbeat: list[tuple[str, float]] = []
        self.batches: list[tuple[int, int]] = []
        self.connected = True
        self.link = lockstep.ControlLink(self._send, wait=lambda done, _t: done(), timeout_s=1.0)
        self.runner = StageRunner(
            load_scenario(SCENARIO),
            options=lambda: self.options,
            interlocks=lambda: self.limits,
            log=self.log,
            busy=lambda state, for_s: self.heartbeat.append((state, for_s)),
            idle=lambda: self.heartbeat.append(("idle", 0.0)),
            publish=self._publish,
            lockstep=self._lockstep,
            name="/ns/stage",
        )
        self._zi = np.zeros((0, 2))

    def _publish(self, experiment_id: int, first: int, ts_s: float, r: Any, y: Any, e: Any, f: Any) -> bool:
        self.batches.append((first, len(r)))
        return True

    def _send(self, experiment_id: int, index: int, e_m: float, r_m: float) -> None:
        sos = self.runner.testbed.realisation.sos
        if index == 0:
            self._zi = np.zeros((sos.shape[0], 2))
        out, self._zi = sig.sosfilt(sos, [e_m], zi=self._zi)
        self.link.on_control(experiment_id, index, float(out[0]))

    def _lockstep(self, testbed: SimulatedTestbed, on_sample: OnSample, **experiment: Any) -> Trace:
        return lockstep.run_connected(
            testbed, self.link, connected=lambda: self.connected, on_sample=on_sample, **experiment
        )

    def up(self, version: int = 1) -> StageRunner:
        """Configured, active, the scenario's controller loaded as ``version``."""
        self.runner.configure()
        self.runner.activate()
        self.runner.load(realise(self.runner.testbed.controller), version)
        return self.runner


def test_an_experiment_runs_only_when_active_and_says_how_to_activate() -> None:
    rig = Rig()
    with pytest.raises(ExperimentAbortedError, match=r"stage is unconfigured, not active: .*set /ns/stage activate"):
        rig.runner.run(experiment_id=1, duration_s=0.01)
    rig.runner.configure()
    with pytest.raises(ExperimentAbortedError, match="the stage is inactive, not active"):
        rig.runner.run(experiment_id=1, duration_s=0.01)
    assert rig.runner.testbed.experiments_run == 0 and rig.heartbeat == []


def test_a_bad_kind_or_duration_is_refused_before_the_state_is_looked_at() -> None:
    rig = Rig(max_duration_s=1.0)
    with pytest.raises(InvalidParameterError, match="duration_s"):
        rig.runner.run(experiment_id=1, duration_s=1.5)
    with pytest.raises(InvalidParameterError, match="kind"):
        rig.runner.run(experiment_id=1, kind="")


def test_it_waits_for_the_controller_version_asked_for_and_names_it() -> None:
    rig = Rig(controller_timeout_s=0.05)
    rig.runner.configure()
    rig.runner.activate()
    with pytest.raises(GraphError, match=r"controller realisation any not received within 0.05 s \(loaded: none\)"):
        rig.runner.run(experiment_id=1, duration_s=0.01)
    rig.runner.load(realise(rig.runner.testbed.controller), 2)
    with pytest.raises(GraphError, match=r"controller realisation 3 not received within 0.05 s \(loaded: 2\)"):
        rig.runner.run(experiment_id=1, duration_s=0.01, controller_version=3)
    trace, _, _ = rig.runner.run(experiment_id=1, duration_s=0.01, controller_version=2)
    assert trace.ok and trace.controller_version == 2


def test_an_older_or_the_same_realisation_is_kept_out_and_another_period_refused() -> None:
    rig = Rig()
    runner = rig.up(version=5)
    applied = runner.testbed.version
    real = realise(runner.testbed.controller)
    runner.load(real, 4)
    runner.load(real, 5)
    assert runner.version == 5 and runner.testbed.version == applied
    assert ("error", "ignored controller realisation 4: older than the loaded 5 (a restarted /controller that lost "
            "its set?); keeping 5") in rig.log.lines  # fmt: skip
    assert ("info", "controller realisation 5 again: the one loaded, kept") in rig.log.lines
    other = realise(replace(runner.testbed.controller, ts_s=2e-4))
    with pytest.raises(GraphError, match=r"realisation ts_s=0\.0002 differs from the stage's 0\.0001"):
        runner.load(other, 6)
    runner.load(real, 6)
    assert runner.version == 6 and runner.testbed.version == applied + 1


def test_the_heartbeat_says_busy_for_the_experiments_expected_time_then_idle() -> None:
    rig = Rig(real_time_factor=0.0)
    runner = rig.up()
    runner.run(experiment_id=7, duration_s=0.01)  # 101 samples: 10.1 ms, unpaced: the margin alone
    assert rig.heartbeat == [("experiment:7", 1.0), ("idle", 0.0)]
    # paced at 0.5: 20.2 ms and the 1 s margin; lockstep: ~1 ms a sample, 101 ms
    rig.options = replace(rig.options, real_time_factor=0.5)
    assert runner.expected_s(0.01) == pytest.approx(1.0202, rel=1e-12)
    rig.options = replace(rig.options, real_time_factor=0.0, loop_mode="lockstep")
    assert runner.expected_s(0.01) == pytest.approx(1.101, rel=1e-12)


def test_an_interlock_trips_the_safe_state_until_reset() -> None:
    rig = Rig()
    runner = rig.up()
    rig.limits = {"following_error_limit_m": 1e-9}  # tightened: the first samples' error is above it
    trace, _, _ = runner.run(experiment_id=3, kind="ift_I", duration_s=0.01)
    assert not trace.ok and runner.trips == 1
    assert runner.fault == f"experiment 3 (ift_I) aborted: {trace.message}"
    assert ("error", f"INTERLOCK: {runner.fault}; safe state until /stage/reset") in rig.log.lines
    with pytest.raises(ExperimentAbortedError, match=r"safe state \(experiment 3 .*call /stage/reset"):
        runner.run(experiment_id=4, duration_s=0.01)
    rig.limits = {}
    assert runner.reset().startswith("experiment 3 (ift_I) aborted") and runner.fault == ""
    assert runner.run(experiment_id=4, duration_s=0.01)[0].ok and runner.trips == 1


def test_the_interlocks_are_tightened_only() -> None:
    rig = Rig()
    runner = rig.up()
    machine = runner.machine_limits.following_error_limit_m
    rig.limits = {"following_error_limit_m": machine / 2}
    runner.apply_interlocks()
    assert runner.testbed.stage.interlocks.following_error_limit_m == machine / 2
    rig.limits = {"following_error_limit_m": machine * 2}
    with pytest.raises(InvalidParameterError, match="following_error_limit_m"):
        runner.apply_interlocks()


def test_a_stop_during_an_experiment_cuts_it_without_a_trip() -> None:
    rig = Rig(telemetry_batch=20)
    runner = rig.up()
    publish = rig._publish

    def stop_after_the_second(experiment_id: int, first: int, *rest: Any) -> bool:
        sent = publish(experiment_id, first, *rest)
        if len(rig.batches) == 2:
            runner.stopping("inactive")  # as deactivate does, from the experiment's own thread here
        return sent

    runner._loop._publish = stop_after_the_second  # type: ignore[assignment]
    trace, _, n = runner.run(experiment_id=5, duration_s=0.01)
    assert (len(trace), n, trace.status) == (40, 2, "aborted")
    assert trace.message == "stopped: the stage was deactivated (inactive) at sample 40"
    assert runner.fault == "" and runner.trips == 0 and runner.state == "inactive"
    assert rig.log.lines[-1] == ("info", "inactive: experiments refused")


def test_a_lockstep_run_with_scipys_controller_is_the_embedded_one() -> None:
    rig = Rig(telemetry_batch=50)
    runner = rig.up()
    embedded, _, n_embedded = runner.run(experiment_id=9, kind="ift_I", duration_s=0.02)
    batches, rig.batches = rig.batches, []
    rig.options = replace(rig.options, loop_mode="lockstep")
    stepped, _, n_stepped = runner.run(experiment_id=9, kind="ift_I", duration_s=0.02)
    assert len(stepped) == len(embedded) == 201 and stepped.ok and stepped.kind == "ift_I"
    assert np.max(np.abs(stepped.y_m - embedded.y_m)) <= 1e-9 * np.max(np.abs(embedded.y_m))
    assert rig.batches == batches == [(0, 50), (50, 50), (100, 50), (150, 50), (200, 1)]
    assert n_stepped == n_embedded == 5 and stepped.controller_version == 1


def test_a_lockstep_controller_that_stops_answering_trips_the_stage() -> None:
    rig = Rig(loop_mode="lockstep", lockstep_timeout_s=0.01)
    runner = rig.up()
    rig.link = lockstep.ControlLink(lambda *_: None, wait=lambda done, _t: done(), timeout_s=0.01)
    with pytest.raises(ExperimentAbortedError, match="lockstep: no control for experiment 2 sample 0"):
        runner.run(experiment_id=2, kind="ift_I", duration_s=0.01)
    assert runner.trips == 1 and runner.fault.startswith("experiment 2 (ift_I) aborted: lockstep: no control")


def test_lockstep_waits_for_the_controller_node_and_refuses_without_a_trip() -> None:
    rig = Rig(loop_mode="lockstep")
    runner = rig.up()
    rig.connected, rig.link.timeout_s = False, 0.05
    with pytest.raises(GraphError, match=r"lockstep: the controller node is not connected \(/stage/loop_sample"):
        runner.run(experiment_id=2, duration_s=0.01)
    assert runner.trips == 0 and runner.fault == "" and rig.batches == []


def test_an_experiment_that_may_run_inline() -> None:
    rig = Rig()
    assert not rig.runner.runs_inline(0)  # no controller yet
    runner = rig.up(version=2)
    assert runner.runs_inline(0) and runner.runs_inline(2) and not runner.runs_inline(3)
    rig.options = replace(rig.options, real_time_factor=1.0)
    assert not runner.runs_inline(0)
    rig.options = replace(rig.options, real_time_factor=0.0, loop_mode="lockstep")
    assert not runner.runs_inline(0)
    assert math.isclose(runner.options().real_time_factor, 0.0)


def test_the_stages_plain_classes_import_no_rclpy() -> None:
    code = (
        "import sys, ift_ros.ros.nodes.stage_runner, ift_ros.ros.nodes.stage_experiments, "
        "ift_ros.core.emulate.stage_loop; print(sorted(m for m in sys.modules if m.split('.')[0] == 'rclpy'))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120)
    assert out.stdout.strip() == "[]"

"""The launcher's supervisor on its own, in one process: a node that beats and answers is never judged deaf; one
that beats but whose executor takes no requests is, once, within ``deaf_after_s`` plus a probe period; one that
says it is busy for a known time gets that time first; a new instance of a node is judged afresh; bad bounds are
refused; a node that stops beating in a stopped process is hung, in one that uses CPU time busy. The nodes are plain
rclpy nodes with the project's heartbeat (no launcher, no graph)."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import String

pytestmark = pytest.mark.ros

from ift_ros.ros.runtime.liveness import ALIVE_PERIOD_S, ALIVE_TOPIC, announce_alive  # noqa: E402
from ift_ros.ros.runtime.qos import ALIVE  # noqa: E402
from ift_ros.ros.tools.supervisor import Supervisor, Verdict  # noqa: E402
from ift_ros.testing.domains import fresh_domain_id  # noqa: E402

PERIOD_S = 0.2
DEAF_AFTER_S = 1.0


class Rig:
    """Nodes on one fresh domain: ``listening`` (spun: it answers), ``deaf`` (never spun: it beats from its heartbeat
    thread, answers nothing), and the supervisor's node, spun by the supervisor."""

    def __init__(self) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=fresh_domain_id(), signal_handler_options=SignalHandlerOptions.NO)
        self.listening = rclpy.create_node("listening", context=self.context)
        self.deaf = rclpy.create_node("deaf", context=self.context)
        self.hearts = {"listening": announce_alive(self.listening), "deaf": announce_alive(self.deaf)}
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self.listening)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()
        self.probe = rclpy.create_node("probe", context=self.context)
        nodes = {"listening": ["/listening"], "deaf": ["/deaf"]}
        self.supervisor = Supervisor(self.probe, nodes, probe_period_s=PERIOD_S, deaf_after_s=DEAF_AFTER_S)
        self.supervisor.start()
        self.t0 = time.monotonic()

    def _spin(self) -> None:
        with contextlib.suppress(ExternalShutdownException):
            self._executor.spin()

    def wait_verdict(self, timeout_s: float) -> tuple[Verdict | None, float]:
        """The next verdict and when it came (s after the rig started), or (None, timeout)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            found = self.supervisor.verdicts()
            if found:
                assert len(found) == 1, found
                return found[0], time.monotonic() - self.t0
            time.sleep(0.05)  # polling the supervisor's own list; the verdicts come from its timer
        return None, timeout_s

    def close(self) -> None:
        self.supervisor.stop()
        self._executor.shutdown(timeout_sec=1.0)
        for n in (self.listening, self.deaf, self.probe):
            n.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture
def rig() -> Iterator[Rig]:
    r = Rig()
    try:
        yield r
    finally:
        r.close()


def test_a_node_that_beats_but_answers_nothing_is_deaf_once(rig: Rig) -> None:
    verdict, _ = rig.wait_verdict(10.0)
    assert verdict is not None, "the deaf node was not found"
    assert (verdict.child, verdict.node, verdict.beat.state) == ("deaf", "/deaf", "idle")
    assert DEAF_AFTER_S < verdict.silent_s <= DEAF_AFTER_S + 2 * PERIOD_S + 0.5  # judged on the first tick past
    assert verdict.probes >= 1
    assert "/deaf is deaf: it beats" in verdict.describe()
    again, _ = rig.wait_verdict(4 * DEAF_AFTER_S)  # each instance once; the listening node never
    assert again is None
    assert rig.supervisor.answered >= 4 * DEAF_AFTER_S / PERIOD_S / 2  # the listening node's probes


def test_a_busy_node_gets_the_time_its_work_takes_first(rig: Rig) -> None:
    rig.hearts["deaf"].busy("experiment:7", 3.0)  # beats say: busy 3 s more
    verdict, at_s = rig.wait_verdict(10.0)
    assert verdict is not None and verdict.beat.state in ("experiment:7", "idle"), verdict
    assert at_s > 3.0 + DEAF_AFTER_S - 0.5, f"judged deaf {at_s:.2f} s in, while it said it was busy"


def test_a_new_instance_is_judged_afresh(rig: Rig, monkeypatch: pytest.MonkeyPatch) -> None:
    first, _ = rig.wait_verdict(10.0)
    assert first is not None
    from ift_ros.ros.runtime import liveness

    # the beats now name another process instance, as a restarted node's do
    monkeypatch.setattr(liveness, "INSTANCE", f"{first.beat.instance}-restarted")
    second, _ = rig.wait_verdict(10.0)
    assert second is not None and second.node == "/deaf", second
    assert second.beat.instance == f"{first.beat.instance}-restarted"
    assert second.silent_s <= DEAF_AFTER_S + 2 * PERIOD_S + 0.5  # counted from when the new instance was heard


@pytest.mark.parametrize(("period", "deaf_after"), [(0.0, 1.0), (1.0, 1.0), (2.0, 1.0), (-1.0, 5.0)])
def test_bad_bounds_are_refused(period: float, deaf_after: float) -> None:
    context = Context()
    rclpy.init(context=context, domain_id=fresh_domain_id(), signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("probe", context=context)
    try:
        with pytest.raises(ValueError, match="need 0 < probe_period_s < deaf_after_s"):
            Supervisor(node, {}, probe_period_s=period, deaf_after_s=deaf_after)
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)


SILENT_BOUND_S = 2.0
"""``deaf_after_s`` of :class:`SilentRig`: above ``ALIVE_TIMEOUT_S``, so that the node has stopped beating (not
beating and deaf) when its bound runs out, as with the launcher's default bound."""


class SilentRig:
    """A node ``/silent`` whose beats the test sends itself (then stops), held by a child process ``child`` (a real
    one: ``sleep``, or a busy loop) that the supervisor reads through ``pid_of``."""

    def __init__(self, child: subprocess.Popen[bytes]) -> None:
        self.child = child
        self.context = Context()
        rclpy.init(context=self.context, domain_id=fresh_domain_id(), signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("silent_beats", context=self.context)
        self.beats = self.node.create_publisher(String, f"/silent/{ALIVE_TOPIC}", ALIVE)
        self.probe = rclpy.create_node("probe", context=self.context)
        self.supervisor = Supervisor(
            self.probe,
            {"silent": ["/silent"]},
            probe_period_s=PERIOD_S,
            deaf_after_s=SILENT_BOUND_S,
            pid_of=lambda name: child.pid if name == "silent" and child.poll() is None else None,
        )
        self.supervisor.start()

    def beat_then_stop(self) -> float:
        """Beat until the supervisor has heard it, then stop; returns when the last beat was sent."""
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            self.beats.publish(String(data="silent-instance-1 idle"))
            if self.supervisor._watched[0].instance:
                break
            time.sleep(ALIVE_PERIOD_S)  # a beat's period, as a node's heartbeat thread waits
        assert self.supervisor._watched[0].instance == "silent-instance-1"
        return time.monotonic()

    def close(self) -> None:
        self.supervisor.stop()
        for n in (self.node, self.probe):
            n.destroy_node()
        rclpy.shutdown(context=self.context)
        self.child.kill()
        self.child.wait()


def _wait_verdict(supervisor: Supervisor, timeout_s: float) -> Verdict | None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        found = supervisor.verdicts()
        if found:
            assert len(found) == 1, found
            return found[0]
        time.sleep(0.05)  # polling the supervisor's own list; the verdicts come from its timer
    return None


def test_a_node_that_stops_beating_in_a_stopped_process_is_hung() -> None:
    rig = SilentRig(subprocess.Popen(["sleep", "60"]))
    try:
        os.kill(rig.child.pid, signal.SIGSTOP)
        last = rig.beat_then_stop()
        verdict = _wait_verdict(rig.supervisor, 10.0)
        assert verdict is not None and verdict.kind == "hung" and verdict.restarts, verdict
        assert verdict.process is not None and verdict.process.stopped
        assert time.monotonic() - last >= SILENT_BOUND_S
        assert verdict.describe().startswith("/silent is hung: stopped (SIGSTOP) for "), verdict.describe()
        assert _wait_verdict(rig.supervisor, 2 * SILENT_BOUND_S) is None  # once
    finally:
        rig.close()


def test_a_node_never_heard_in_a_stopped_process_is_hung() -> None:
    """Stopped before the supervisor heard its first beat (right after the graph is ready): silent since the
    supervision began."""
    rig = SilentRig(subprocess.Popen(["sleep", "60"]))
    try:
        os.kill(rig.child.pid, signal.SIGSTOP)
        verdict = _wait_verdict(rig.supervisor, 10.0)
        assert verdict is not None and verdict.kind == "hung" and verdict.restarts, verdict
        assert "(none heard since the supervision began)" in verdict.describe(), verdict.describe()
    finally:
        rig.close()


def test_a_node_never_heard_in_a_process_using_cpu_is_not_judged() -> None:
    """A node still starting uses CPU time: not busy, not hung, until it beats."""
    rig = SilentRig(subprocess.Popen([sys.executable, "-c", "while True: pass"]))
    try:
        assert _wait_verdict(rig.supervisor, 2 * SILENT_BOUND_S) is None
    finally:
        rig.close()


def test_a_node_that_stops_beating_in_a_process_using_cpu_is_busy_and_left() -> None:
    rig = SilentRig(subprocess.Popen([sys.executable, "-c", "while True: pass"]))
    try:
        rig.beat_then_stop()
        verdict = _wait_verdict(rig.supervisor, 10.0)
        assert verdict is not None and verdict.kind == "busy" and not verdict.restarts, verdict
        assert "left running" in verdict.describe() and "of CPU time in the last" in verdict.describe()
    finally:
        rig.close()

"""ift_ros.ros.runtime.process: a node process that SIGINT stops shuts down within its bound even when something
holds it up (and then says what, with its threads' stacks); ``kill -USR1`` dumps the stacks and the node goes on."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from ift_ros.testing.graphs import graph_env

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[3]

NODE_PROGRAM = """
import sys, threading, time
from rclpy.node import Node
from ift_ros.ros.runtime import run_nodes

class Stuck(Node):
    def __init__(self):
        super().__init__("stuck_node")
        self._said = self.create_timer(0.01, self._spinning)

    def _spinning(self):
        print("spinning", flush=True)
        self.destroy_timer(self._said)
        if sys.argv[1] == "mangled":  # what pybind11 makes of a Ctrl-C that hits inside rclpy's C++ layer
            self.create_timer(0.2, self._mangled)
        if sys.argv[1] == "silent":  # a shutdown as rclpy's signal thread makes it: no executor is woken
            threading.Thread(target=self._shut_down_silently, daemon=True).start()

    def _mangled(self):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as ki:
            raise TypeError("Unable to convert function return value to a Python type!") from ki

    def _shut_down_silently(self):
        time.sleep(0.3)  # the executor is back in its wait
        with self.context.handle:
            self.context.handle.shutdown()

    def destroy_node(self):  # what a hang at shutdown looks like: a call that never returns
        if sys.argv[1] == "stuck":
            threading.Event().wait()
        return super().destroy_node()

sys.exit(run_nodes([Stuck], ["prog"], shutdown_bound_s=1.0))
"""


class NodeProcess:
    """The program above, started as a node process on its own domain; its output is collected."""

    def __init__(self, mode: str, domain_id: int) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-c", NODE_PROGRAM, mode],
            cwd=ROOT,
            env=graph_env(domain_id),
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        self.lines: list[str] = []
        self._built = threading.Event()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        assert self._built.wait(30.0), "\n".join(self.lines)

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))
            if line.startswith("spinning"):
                self._built.set()
        self._built.set()

    @property
    def text(self) -> str:
        return "\n".join(self.lines)

    def wait_for(self, text: str, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if text in self.text:
                return True
            time.sleep(0.02)
        return False

    def ends_alone(self, timeout_s: float) -> int:
        """Its exit code once it ends with no signal sent (within ``timeout_s``, else TimeoutExpired); ended anyway."""
        try:
            return self.proc.wait(timeout_s)
        finally:
            self.end()

    def end(self) -> int:
        """SIGINT it and wait (kill it if it hangs); returns its exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            return self.proc.wait(20.0)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
            self._reader.join(5.0)


def test_a_shutdown_held_up_ends_within_its_bound_and_shows_the_stacks(domain_id: int) -> None:
    node = NodeProcess("stuck", domain_id)
    t0 = time.monotonic()
    code = node.end()
    took_s = time.monotonic() - t0
    assert code == 1, node.text
    assert took_s < 10.0, f"{took_s:.1f} s"  # the bound is 1 s; generous for a loaded machine
    assert "destroy_node" in node.text, node.text  # the stack names what held the shutdown up


def test_a_clean_shutdown_exits_0_and_usr1_dumps_stacks_without_stopping(domain_id: int) -> None:
    node = NodeProcess("clean", domain_id)
    node.proc.send_signal(signal.SIGUSR1)
    assert node.wait_for("run_nodes", 10.0), node.text  # the main thread's stack, inside the spin
    assert node.proc.poll() is None, "USR1 must not stop the node"
    assert node.end() == 0, node.text


def test_a_ctrl_c_that_rclpy_turned_into_another_error_is_a_clean_shutdown(domain_id: int) -> None:
    node = NodeProcess("mangled", domain_id)
    assert node.ends_alone(20.0) == 0, node.text


def test_a_context_shut_down_without_waking_the_executor_still_ends_the_spin(domain_id: int) -> None:
    """rclpy's signal thread triggers the executor's guard conditions before it shuts the context down: an executor
    that woke in between waits again, and nothing wakes it for the shutdown (a lost SIGINT, 1 in about 100 under
    load; every SIGTERM can meet it). Here the shutdown comes that way on purpose."""
    node = NodeProcess("silent", domain_id)
    assert node.ends_alone(10.0) == 0, node.text


ORPHAN = """
import time
from ift_ros.ros.runtime import start_parent_watchdog
start_parent_watchdog()
print("started", flush=True)
time.sleep(5)
"""


def test_a_node_whose_launcher_died_while_it_started_does_not_start() -> None:
    """``IFT_ROS_PARENT_PID`` names a process that is gone (the launcher died while this one imported): it ends at
    once, naming it, instead of running unmanaged; with the variable naming a live process that is not its parent
    (inherited), it runs on."""
    dead_pid = subprocess.Popen([sys.executable, "-c", "pass"])  # a pid that has ended
    dead_pid.wait()
    env = {**graph_env(0), "IFT_ROS_PARENT_PID": str(dead_pid.pid)}
    ended = subprocess.run([sys.executable, "-c", ORPHAN], env=env, capture_output=True, text=True, timeout=30)
    assert ended.returncode == 1 and "started" not in ended.stdout, ended.stdout + ended.stderr
    assert f"IFT_ROS_PARENT_PID={dead_pid.pid}" in ended.stderr and "is gone" in ended.stderr
    live = subprocess.Popen(
        [sys.executable, "-c", ORPHAN],
        env={**graph_env(0), "IFT_ROS_PARENT_PID": "1"},  # alive, not its parent: no watchdog, no exit
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert live.stdout is not None and live.stdout.readline().strip() == "started"
        assert live.poll() is None
    finally:
        live.kill()
        live.wait(5.0)

"""Test helpers: the launcher as a subprocess, the CLI as a client process, in-process node graphs.

Every wait is bounded; :class:`LaunchedGraph` kills whatever it started (launcher and node pids) on exit.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any

from ift_ros import ros_env

ROOT = Path(__file__).resolve().parents[2]
"""The source checkout this package is in (the launcher and the scripts are not installed)."""
LAUNCH = ROOT / "scripts" / "launch.py"
CLI_LAUNCH = (sys.executable, "-m", "ift_ros.cli", "launch")
"""``ift-ros launch``, the same launcher from the console script (``entry`` of :class:`LaunchedGraph`)."""


def pid_alive(pid: int) -> bool:
    """True if ``pid`` exists and is not a zombie."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


def checkout_path(env: dict[str, str] | None = None) -> str:
    """``PYTHONPATH`` with the checkout of this ``ift_ros`` first: a child process imports the same ``ift_ros`` as
    this one, also where the venv's installed one is another checkout's (a git worktree sharing a venv)."""
    paths = (os.environ if env is None else env).get("PYTHONPATH", "").split(os.pathsep)
    return os.pathsep.join([str(ROOT), *(p for p in paths if p and p != str(ROOT))])


def graph_env(domain_id: int) -> dict[str, str]:
    """The environment of a graph's or a client's process: ``domain_id``, discovery on this host, this checkout."""
    return ros_env.child_env(
        {
            "ROS_DOMAIN_ID": str(domain_id),
            "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
            "PYTHONUNBUFFERED": "1",
            "PYTHONPATH": checkout_path(),
        }
    )


class LaunchedGraph:
    """``scripts/launch.py`` running as a subprocess; its output is collected line by line. ``prefix`` runs it
    through another command (``ip netns exec NS``, which execs the launcher: the pid stays the launcher's).
    ``wait_ready=False`` returns as soon as the launcher is started (:meth:`wait_ready` waits later). ``entry``: the
    command that starts it (default ``scripts/launch.py``; :data:`CLI_LAUNCH`)."""

    def __init__(
        self,
        domain_id: int,
        *args: str,
        ready_timeout_s: float = 90.0,
        prefix: Sequence[str] = (),
        env: dict[str, str] | None = None,
        wait_ready: bool = True,
        entry: Sequence[str] = (),
    ) -> None:
        self.domain_id = domain_id
        if "--bags-dir" not in args and "--no-record" not in args:  # tests never write into the repository's bags/
            self._bags = tempfile.TemporaryDirectory(prefix="ift_ros_bags_")
            args = (*args, "--bags-dir", self._bags.name)
        self.proc = subprocess.Popen(
            [*prefix, *(entry or (sys.executable, str(LAUNCH))), "--domain-id", str(domain_id), *args],
            env={**graph_env(domain_id), **(env or {}), "IFT_ROS_PARENT_PID": str(os.getpid())},  # none outlives this
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            start_new_session=True,
        )
        self.lines: list[str] = []
        self.times: list[float] = []
        """``time.monotonic()`` when each line of ``lines`` was read."""
        self._ready = threading.Event()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        self.time_to_ready_s = float("nan")
        if wait_ready:
            self.wait_ready(ready_timeout_s)

    def wait_ready(self, timeout_s: float = 90.0) -> float:
        """Wait for the launcher's ``graph ready in`` line; returns the time it says (kills the graph if none)."""
        if not self._ready.wait(timeout_s):
            self.kill()
            raise AssertionError("graph not ready:\n" + "\n".join(self.lines[-40:]))
        m = re.search(r"graph ready in ([0-9.]+) s", self.text)
        assert m, self.text
        self.time_to_ready_s = float(m.group(1))
        return self.time_to_ready_s

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.times.append(time.monotonic())
            self.lines.append(line.rstrip("\n"))
            if "graph ready in" in line or "start failed" in line:
                self._ready.set()
        self._ready.set()

    @property
    def text(self) -> str:
        return "\n".join(self.lines)

    @property
    def node_pids(self) -> dict[str, int]:
        """Node name -> pid, from the launcher's ``started NAME (pid N)`` and ``NAME died (exit X); restarted
        (pid N)`` lines (the latest wins)."""
        pat = r"started (\w+) \(pid (\d+)\)|\[launch\] (\w+) died \(exit -?\d+\); restarted \(pid (\d+)\)"
        pids: dict[str, int] = {}
        for m in re.finditer(pat, self.text):
            pids[m.group(1) or m.group(3)] = int(m.group(2) or m.group(4))
        return pids

    @property
    def all_pids(self) -> list[int]:
        """Every node pid the launcher reported, restarted ones included."""
        return [int(m.group(1)) for m in re.finditer(r"\(pid (\d+)\)", self.text)]

    def wait_for_line(self, text: str, timeout_s: float, *, after: int = 0) -> str:
        """Wait until a line from index ``after`` on contains ``text``; returns it ("" on timeout)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for line in self.lines[after:]:
                if text in line:
                    return line
            time.sleep(0.02)
        return ""

    def stop(self, sig: int = signal.SIGINT, timeout_s: float = 30.0) -> int:
        """Signal the launcher, wait for it; returns its exit code (kills everything if it hangs)."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            code = self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.dump_stacks()
            self.kill()
            raise AssertionError(
                "launcher did not stop (the stacks of its threads and of its nodes' follow the graph's log):\n"
                + "\n".join(self.lines[-300:])
            ) from None
        self._reader.join(5.0)
        return code

    def dump_stacks(self, quiet_s: float = 1.0, timeout_s: float = 5.0) -> None:
        """Ask the launcher and every node still running for the stacks of their threads (``kill -USR1``, see
        :data:`ift_ros.ros.runtime.process.DUMP_SIGNAL`), and wait until their output has been quiet for
        ``quiet_s``: what held a stuck graph up ends in :attr:`lines`."""
        for pid in [self.proc.pid, *self.all_pids]:
            if pid_alive(pid):
                with suppress(ProcessLookupError, PermissionError):
                    os.kill(pid, signal.SIGUSR1)
        deadline = time.monotonic() + timeout_s
        seen = len(self.lines)
        quiet_since = time.monotonic()
        while time.monotonic() < deadline and time.monotonic() - quiet_since < quiet_s:
            time.sleep(0.05)
            if len(self.lines) != seen:
                seen, quiet_since = len(self.lines), time.monotonic()

    def kill(self) -> None:
        """Last resort: SIGKILL the launcher and every node it reported."""
        for pid in [self.proc.pid, *self.all_pids]:
            with suppress(ProcessLookupError, PermissionError):
                os.killpg(pid, signal.SIGKILL)
        with suppress(subprocess.TimeoutExpired):
            self.proc.wait(5.0)


@contextmanager
def launched(
    domain_id: int,
    *args: str,
    prefix: Sequence[str] = (),
    env: dict[str, str] | None = None,
    wait_ready: bool = True,
    entry: Sequence[str] = (),
) -> Iterator[LaunchedGraph]:
    """A launched graph that is stopped (SIGINT) afterwards, and checked to leave no process behind (``env``: more
    environment for the launcher and its nodes; ``wait_ready``, ``entry``: see :class:`LaunchedGraph`)."""
    g = LaunchedGraph(domain_id, *args, prefix=prefix, env=env, wait_ready=wait_ready, entry=entry)
    try:
        yield g
    finally:
        code = g.stop()
        if os.environ.get("IFT_ROS_GRAPH_LOG"):  # scripts/stress keeps each failed run's graph output
            with open(os.environ["IFT_ROS_GRAPH_LOG"], "a", encoding="utf-8") as log:
                log.write("\n".join(f"{t:.3f} {line}" for t, line in zip(g.times, g.lines, strict=False)) + "\n")
        deadline = time.monotonic() + 10.0
        while any(pid_alive(p) for p in g.all_pids) and time.monotonic() < deadline:
            time.sleep(0.05)
        alive = [f"{n} (pid {p})" for n, p in g.node_pids.items() if pid_alive(p)]
        alive += [f"pid {p}" for p in g.all_pids if pid_alive(p) and p not in g.node_pids.values()]
        if alive:
            g.kill()
        assert not alive, f"left behind: {alive}"
        assert code == 0, f"launcher exit code {code}:\n" + "\n".join(g.lines[-30:])


def cli_tune(
    domain_id: int, *args: str, timeout_s: float = 300.0, tmp: Path, prefix: Sequence[str] = ()
) -> tuple[int, dict[str, Any], str]:
    """``ift-ros tune --json`` as a separate client process (through ``prefix``, e.g. ``ip netns exec NS``);
    returns (exit code, result, output)."""
    out = tmp / f"tune-{time.monotonic_ns()}.json"
    cli = [sys.executable, "-m", "ift_ros.cli", "tune", "--domain-id", str(domain_id), "--json", str(out)]
    proc = subprocess.run(
        [*prefix, *cli, *args],
        env=graph_env(domain_id),
        capture_output=True,
        text=True,
        timeout=timeout_s,
    )
    result = json.loads(out.read_text()) if out.exists() else {}
    return proc.returncode, result, proc.stdout + proc.stderr


def _sigint_as_in_a_terminal() -> None:
    """In the child: SIGINT raises KeyboardInterrupt, as in a program started from a terminal. A test run started in
    the background by a shell without job control has SIGINT ignored, which its children inherit (a clean-clone CI
    run started that way failed the Ctrl-C tests: the client never saw the signal)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def start_cli_tune(domain_id: int, *args: str, tmp: Path) -> tuple[subprocess.Popen[str], Path]:
    """Start ``ift-ros tune`` in the background; returns the process and where its JSON result will be."""
    out = tmp / f"tune-{time.monotonic_ns()}.json"
    proc = subprocess.Popen(
        [sys.executable, "-m", "ift_ros.cli", "tune", "--domain-id", str(domain_id), "--json", str(out), *args],
        env=graph_env(domain_id),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        preexec_fn=_sigint_as_in_a_terminal,
    )
    return proc, out


class InProcessGraph:
    """Nodes in this process on their own context and domain, spun by one executor in a thread.

    ``client`` is a :class:`~ift_ros.ros.tools.client.GraphClient`-like node on the same context for service calls.
    """

    def __init__(self, domain_id: int, node_classes: Sequence[type], overrides: dict[str, Any] | None = None) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter import Parameter
        from rclpy.signals import SignalHandlerOptions

        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
        params = [Parameter(k, value=v) for k, v in (overrides or {}).items()]
        self.nodes = [cls(context=self.context, parameter_overrides=params) for cls in node_classes]
        from ift_ros.ros.runtime import Caller

        self.client = rclpy.create_node(f"test_client_{os.getpid()}", context=self.context)
        self.caller = Caller(self.client)
        self.executor = SingleThreadedExecutor(context=self.context)
        for n in [*self.nodes, self.client]:
            self.executor.add_node(n)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        from rclpy.executors import ExternalShutdownException

        with suppress(ExternalShutdownException):
            while not self._stop.is_set():
                self.executor.spin_once(timeout_sec=0.1)

    def node(self, cls: type) -> Any:
        return next(n for n in self.nodes if isinstance(n, cls))

    def call(self, srv_type: Any, name: str, request: Any, timeout_s: float = 30.0) -> Any:
        """Call a service from the test thread (which takes the answer itself)."""
        client = self.caller.client(srv_type, name)
        try:
            return self.caller.call(client, request, timeout_s)
        finally:
            self.caller.node.destroy_client(client)

    def __enter__(self) -> InProcessGraph:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        import rclpy

        # The spin thread ends first, its callback done, and only then does the executor shut down: rclpy 7.1.6's
        # Executor.shutdown destroys its guard condition without waiting for a callback in flight, whose handler
        # then triggers it (InvalidHandle in the spin thread).
        self._stop.set()
        self._thread.join(30.0)
        self.executor.shutdown(timeout_sec=2.0)
        self.caller.destroy()
        for n in [*self.nodes, self.client]:
            n.destroy_node()
        if self.context.ok():
            rclpy.shutdown(context=self.context)


def wait_until(pred: Any, timeout_s: float, poll_s: float = 0.01) -> bool:
    deadline = time.monotonic() + timeout_s
    while not pred():
        if time.monotonic() > deadline:
            return bool(pred())
        time.sleep(poll_s)
    return True


def full_graph(domain_id: int, bags_dir: Path, overrides: dict[str, Any] | None = None) -> InProcessGraph:
    """Stage, controller, orchestrator, tuner and recorder in this process (``bags_dir`` for the recorder)."""
    from ift_ros.ros.nodes.controller import ControllerNode
    from ift_ros.ros.nodes.orchestrator import OrchestratorNode
    from ift_ros.ros.nodes.recorder import RecorderNode
    from ift_ros.ros.nodes.stage import StageNode
    from ift_ros.ros.nodes.tuner import TunerNode

    values = {"bags_dir": str(bags_dir), **(overrides or {})}
    return InProcessGraph(domain_id, [StageNode, ControllerNode, OrchestratorNode, TunerNode, RecorderNode], values)


def set_params(graph: InProcessGraph, node: str, **values: Any) -> list[Any]:
    """``/<node>/set_parameters`` (one result per parameter, in order)."""
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    req = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
    return list(graph.call(SetParameters, f"{node}/set_parameters", req).results)


def set_param(graph: InProcessGraph, node: str, name: str, value: Any) -> Any:
    """Set one parameter of ``/<node>``; returns its ``SetParametersResult``."""
    return set_params(graph, node, **{name: value})[0]


def concurrent_tunes(graph: InProcessGraph, n: int = 5, timeout_s: float = 120.0) -> list[tuple[float, Any]]:
    """``n`` clients call ``/tuner/tune`` (feedforward x3) at once, each from a thread of its own; returns
    (seconds from the start to the answer, the answer) in the order the answers came."""
    from ift_ros_msgs.srv import Tune

    from ift_ros.ros.runtime import Caller
    from ift_ros.ros.tools.client import tune_request

    answers: list[tuple[float, Any]] = []
    lock = threading.Lock()
    # one caller each: a caller serves one waiting thread at a time
    callers = [Caller(graph.client, suffix=f"tune{i}") for i in range(n)]
    clients = {id(c): c.client(Tune, "tuner/tune") for c in callers}
    for c in callers:
        c.spin_until(clients[id(c)].service_is_ready, 10.0)

    def ask(caller: Caller) -> None:
        resp = caller.call(clients[id(caller)], tune_request(mode="feedforward", iterations=3), timeout_s)
        with lock:
            answers.append((time.perf_counter() - t0, resp))

    t0 = time.perf_counter()
    threads = [threading.Thread(target=ask, args=(c,)) for c in callers]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout_s + 30.0)
    for c in callers:
        c.destroy()
    return answers

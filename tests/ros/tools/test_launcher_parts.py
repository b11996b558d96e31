"""The launcher's namespace and node-subset options, without starting a graph: what each child is given, what
readiness waits for, which peers are named, and that bad input is refused with the option named."""

from __future__ import annotations

import pytest

from ift_ros.errors import InvalidParameterError
from ift_ros.ros import names
from ift_ros.ros.tools.launch_cli import main
from ift_ros.ros.tools.launch_options import LaunchOptions
from ift_ros.ros.tools.launcher import Launcher
from ift_ros.ros.tools.stop_request import StopRequest

pytestmark = pytest.mark.ros


def test_without_options_the_graph_is_as_before() -> None:
    la = Launcher(LaunchOptions())
    assert la.plan.nodes == ("stage", "controller", "orchestrator", "tuner", "recorder") and la.plan.peers == ()
    assert "/stage/run_experiment" in la.plan.services and "/recorder/start" in la.plan.services
    assert all("__ns" not in " ".join(cmd) for cmd in la.plan.commands().values())
    assert Launcher(LaunchOptions(record=False)).plan.nodes == ("stage", "controller", "orchestrator", "tuner")


def test_a_namespace_reaches_every_node_and_what_readiness_waits_for() -> None:
    la = Launcher(LaunchOptions(namespace="x"))
    for cmd in la.plan.commands().values():
        args = " ".join(cmd)
        assert "-r __ns:=/x" in args and "-r /parameter_events:=/x/parameter_events" in args
    assert all(s.startswith("/x/") for s in la.plan.services) and "/x/tuner/tune" in la.plan.services
    single = Launcher(LaunchOptions(namespace="/lab/y/", single_process=True)).plan.commands()["graph"]
    assert "__ns:=/lab/y" in " ".join(single)


def test_a_subset_names_the_peers_it_needs() -> None:
    ws = Launcher(LaunchOptions(nodes=("tuner", "orchestrator", "recorder"), namespace="x"))
    assert ws.plan.nodes == ("orchestrator", "tuner", "recorder")  # in graph order
    assert ws.plan.peers == ("/x/stage", "/x/controller")
    assert set(ws.plan.commands()) == {"orchestrator", "tuner", "recorder"}
    assert not any(s.startswith(("/x/stage/", "/x/controller/")) for s in ws.plan.services)
    rt = Launcher(LaunchOptions(nodes=("stage", "controller")))
    assert rt.plan.peers == () and set(rt.plan.commands()) == {"stage", "controller"}
    assert Launcher(LaunchOptions(nodes=("stage",))).plan.peers == ("/controller",)
    tuner = Launcher(LaunchOptions(nodes=("tuner",), record=False))
    assert tuner.plan.peers == ("/stage", "/controller", "/orchestrator")


@pytest.mark.parametrize(
    ("options", "named"),
    [
        (LaunchOptions(namespace="1x"), "namespace"),
        (LaunchOptions(namespace="x//y"), "namespace"),
        (LaunchOptions(namespace="~x"), "namespace"),
        (LaunchOptions(namespace="stage"), "namespace"),
        (LaunchOptions(nodes=("stage", "planner")), "nodes"),
        (LaunchOptions(nodes=("stage", "stage")), "nodes"),
        (LaunchOptions(nodes=("stage",), single_process=True), "nodes"),
        (LaunchOptions(nodes=("recorder",), record=False), "nodes"),
    ],
)
def test_bad_options_are_refused_naming_the_option(options: LaunchOptions, named: str) -> None:
    with pytest.raises(ValueError, match=named):
        Launcher(options)


def test_the_command_line_refuses_a_bad_namespace_before_starting_anything(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--namespace", "x y", "--no-record"]) == 2
    assert "namespace" in capsys.readouterr().err


def test_names_under_a_namespace() -> None:
    assert names.normalize_namespace("") == "/" and names.normalize_namespace("x/") == "/x"
    assert names.qualified("/", "stage") == "/stage" and names.qualified("/x", "tuner/tune") == "/x/tuner/tune"
    assert names.namespace_of("/x/stage/trace") == "/x" and names.namespace_of("/stage/trace") == "/"
    assert names.namespace_of("/lab/x/parameter_events") == "/lab/x" and names.namespace_of("/rosout") == ""
    assert names.relative_to("/x", "/x/stage/trace") == "stage/trace"
    with pytest.raises(InvalidParameterError):
        names.relative_to("/x", "/y/stage/trace")
    assert names.under("/", "/y/a") and names.under("/x", "/x/a") and not names.under("/x", "/xy/a")


def test_replay_retargets_a_bags_namespace() -> None:
    from ift_ros.ros.tools.replay import ReplayOptions, retarget

    assert retarget("/x/stage/trace", None) == "/x/stage/trace"  # as recorded
    assert retarget("/x/stage/trace", "y") == "/y/stage/trace"
    assert retarget("/stage/trace", "/lab/y") == "/lab/y/stage/trace"
    assert retarget("/x/parameter_events", "/") == "/parameter_events"
    assert retarget("/rosout", "y") == "/y/rosout"
    with pytest.raises(InvalidParameterError, match="namespace"):
        ReplayOptions(namespace="9")


def test_a_stop_ends_the_wait_for_readiness(domain_id: int) -> None:
    """Ctrl-C while the nodes cannot find each other (a peer host or a discovery server that is not there) stops the
    launcher at once, not after the ready timeout."""
    import io
    import threading
    import time

    la = Launcher(LaunchOptions(domain_id=domain_id, ready_timeout_s=60.0), out=io.StringIO())
    stop = StopRequest()  # what the launcher's signal handler sets
    threading.Timer(0.3, stop.set).start()
    t0 = time.monotonic()
    try:
        with pytest.raises(RuntimeError, match="stopped during start-up"):
            la.wait_ready(cancel=stop)  # nothing was started: every service is missing
        assert time.monotonic() - t0 < 5.0
    finally:
        la.stop()


def test_a_stop_request_wakes_a_wait_and_times_out_otherwise() -> None:
    import threading
    import time

    stop = StopRequest()
    t0 = time.monotonic()
    assert not stop.wait(0.1) and time.monotonic() - t0 >= 0.1
    threading.Timer(0.05, stop.set).start()
    assert stop.wait(30.0) and stop.is_set()
    assert time.monotonic() - t0 < 10.0


def test_a_stop_asked_for_before_the_start_starts_nothing() -> None:
    import io

    out = io.StringIO()
    la = Launcher(LaunchOptions(), out=out)
    stop = StopRequest()
    stop.set()  # Ctrl-C while scripts/launch.py was still importing
    assert la.run(stop) == 0
    assert la.children == {} and "nothing started" in out.getvalue()


def test_a_ctrl_c_during_the_start_stops_the_launcher(domain_id: int) -> None:
    """SIGINT once the launcher has said what it starts (its stop handler is in place: it is installed before the
    imports that precede that line), and once it has started the graph process (the nodes are still starting): each
    time it ends, code 0, and leaves no node behind."""
    import re
    import signal
    import subprocess
    import sys
    import time

    from ift_ros.testing.graphs import LAUNCH, graph_env, pid_alive

    for after in ("[launch] scenario", "[launch] started graph"):
        proc = subprocess.Popen(
            [sys.executable, str(LAUNCH), "--domain-id", str(domain_id), "--no-record", "--single-process"],
            env=graph_env(domain_id),
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            start_new_session=True,
        )
        assert proc.stdout is not None
        lines = []
        for line in proc.stdout:  # bounded: the launcher says both lines within seconds, or exits
            lines.append(line)
            if line.startswith(after):
                break
        proc.send_signal(signal.SIGINT)
        try:
            rest, _ = proc.communicate(timeout=60.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            rest, _ = proc.communicate()
            raise AssertionError(
                f"the launcher did not stop after a Ctrl-C at {after!r}:\n{''.join(lines)}{rest}"
            ) from None
        out = "".join(lines) + rest
        assert proc.returncode == 0, out
        pids = [int(p) for p in re.findall(r"\(pid (\d+)\)", out)]
        deadline = time.monotonic() + 10.0
        while any(pid_alive(p) for p in pids) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not any(pid_alive(p) for p in pids), out


def test_the_view_is_its_own_process_on_loopback_unless_told() -> None:
    assert Launcher(LaunchOptions()).plan.view_command() == {}
    cmd = " ".join(Launcher(LaunchOptions(view_port=0, single_process=True)).plan.view_command()["viewer"])
    assert "ift_ros.ros.nodes.viewer" in cmd and "port:=0" in cmd and "host:=127.0.0.1" in cmd
    la = Launcher(LaunchOptions(view_port=9000, view_host="0.0.0.0", namespace="x"))
    cmd = " ".join(la.plan.view_command()["viewer"])
    assert "port:=9000" in cmd and "host:=0.0.0.0" in cmd and "__ns:=/x" in cmd


def test_a_bad_view_port_is_refused_and_nothing_starts(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--view", "70000"], stop=StopRequest()) == 2
    assert "view_port 70000" in capsys.readouterr().err

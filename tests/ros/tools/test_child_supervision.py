"""What the launcher does about its children, decided without a graph: the children, the restart and the supervisor
are stand-ins, and every line and action expected is written out by hand."""

from __future__ import annotations

import pytest

from ift_ros.ros.runtime.liveness import Beat
from ift_ros.ros.tools.child_supervision import ChildSupervision
from ift_ros.ros.tools.hung import ProcessVerdict
from ift_ros.ros.tools.supervisor import Verdict

pytestmark = pytest.mark.ros

PID = 4242
"""The pid every restarted stand-in child gets."""


class Children:
    """Stand-in child processes: name -> exit code (None: it runs); what was asked of them, in order."""

    def __init__(self, **exits: int | None) -> None:
        self.exits = dict(exits)
        self.given_up: set[str] = set()
        self.asked: list[tuple[str, str]] = []

    def dead(self) -> list[str]:
        return [n for n, code in self.exits.items() if code is not None and n not in self.given_up]

    def give_up(self, name: str) -> None:
        self.given_up.add(name)

    def exit_code(self, name: str) -> int | None:
        return self.exits[name]

    def pid_of(self, name: str) -> int | None:
        return None if self.exits[name] is not None else 1000

    def dump_stacks(self, name: str) -> None:
        self.asked.append(("stacks", name))

    def kill(self, name: str) -> None:
        self.asked.append(("kill", name))
        self.exits[name] = -9


class Probes:
    """A stand-in supervisor: the verdicts it found, and the lines it was given to publish."""

    def __init__(self, *verdicts: Verdict) -> None:
        self.found = list(verdicts)
        self.said: list[str] = []

    def verdicts(self) -> list[Verdict]:
        out, self.found = self.found, []
        return out

    def say(self, line: str) -> None:
        self.said.append(line)

    def summary(self) -> str:
        return "probes answered 0"

    def stop(self) -> None:
        pass


def rig(children: Children, restart: tuple[str, ...], max_restarts: int = 1) -> tuple[ChildSupervision, list[str]]:
    """The supervision of ``children``; what it says goes into the list returned beside it."""
    lines: list[str] = []

    def respawn(name: str, extra: list[str]) -> int:
        children.asked.append(("respawn " + " ".join([name, *extra]), name))
        children.exits[name] = None
        return PID

    return ChildSupervision(
        children, restart=restart, max_restarts=max_restarts, respawn=respawn, say=lines.append
    ), lines


def test_a_death_restarts_within_the_budget_then_ends_the_graph_or_is_given_up_on() -> None:
    kids = Children(stage=None, controller=-9, recorder=1, tuner=None, viewer=None)
    sup, lines = rig(kids, restart=("recorder", "controller"), max_restarts=1)
    assert sup.once() == ""
    assert lines == ["controller died (exit -9); restarted (pid 4242)", "recorder died (exit 1); restarted (pid 4242)"]
    # the controller comes back with its last accepted set, the recorder as it started
    assert kids.asked == [("respawn controller -p resume:=true", "controller"), ("respawn recorder", "recorder")]
    assert sup.restarts == {"controller": 1, "recorder": 1}

    lines.clear()
    kids.exits.update(recorder=1, viewer=0)  # past its budget the recorder is given up on, the view always
    assert sup.once() == ""
    assert lines == [
        "recorder died (exit 1); not restarted (already restarted 1 times): campaigns are no longer recorded",
        "viewer died (exit 0); the graph runs on without the live view",
    ]
    assert sup.once() == "" and len(lines) == 2  # given up on: said once

    lines.clear()
    kids.exits["controller"] = -11  # past its budget: the graph ends
    assert sup.once() == "controller"
    assert lines == ["controller died (exit -11); not restarted (already restarted 1 times)"]

    lines.clear()
    kids.exits.update(controller=None, tuner=0)  # not in restart: it ends the graph, and the launcher says so
    assert sup.once() == "tuner" and lines == []


def test_a_recorder_not_in_restart_is_given_up_on_at_once() -> None:
    kids = Children(recorder=0)
    sup, lines = rig(kids, restart=())
    assert sup.once() == ""
    assert lines == ["recorder died (exit 0); not restarted (restart is off): campaigns are no longer recorded"]
    assert kids.asked == [] and sup.restarts == {}


def test_a_deaf_node_writes_its_stacks_is_killed_and_restarted_in_the_same_pass() -> None:
    kids = Children(stage=None)
    sup, lines = rig(kids, restart=("stage",))
    deaf = Verdict("stage", "/stage", Beat("i1"), silent_s=10.34, probes=10)
    sup.supervisor = probes = Probes(deaf)
    assert sup.once() == ""
    said = (
        "/stage is deaf: it beats (instance i1, state idle) but answered no probe for 10.3 s (10 probes); "
        "its threads' stacks follow; restarting it"
    )
    assert lines == [said, "stage died (exit -9); restarted (pid 4242)"]
    assert probes.said == [said]
    assert kids.asked == [("stacks", "stage"), ("kill", "stage"), ("respawn stage", "stage")]


def test_hung_busy_and_spent_nodes_are_said_and_only_the_restartable_killed() -> None:
    kids = Children(controller=None, tuner=None, orchestrator=None, stage=-9)
    sup, lines = rig(kids, restart=("orchestrator",))
    sup.restarts["orchestrator"] = 1  # its budget spent
    stopped = ProcessVerdict("hung", "stopped (SIGSTOP) for 10.2 s", stopped=True)
    busy = ProcessVerdict("busy", "it used 3.10 s of CPU time in the last 10.0 s (state R)")
    sup.supervisor = probes = Probes(
        Verdict("controller", "/controller", Beat("i2"), silent_s=10.5, probes=3, process=stopped),
        Verdict("tuner", "/tuner", Beat(""), silent_s=12.0, probes=4, process=busy),
        Verdict("orchestrator", "/orchestrator", Beat("i3", "campaign:c1"), silent_s=11.0, probes=11),
        Verdict("stage", "/stage", Beat("i4"), silent_s=11.0, probes=11),  # its process has ended: not judged here
    )
    assert sup.once() == "stage"
    hung = (
        "/controller is hung: stopped (SIGSTOP) for 10.2 s; no heartbeat and no answer for 10.5 s (last state idle); "
        "a stopped process writes no stacks; not restarted (restart is off)"
    )
    left = (
        "/tuner is busy: no heartbeat and no answer for 12.0 s (none heard since the supervision began), but it used "
        "3.10 s of CPU time in the last 10.0 s (state R); left running"
    )
    spent = (
        "/orchestrator is deaf: it beats (instance i3, state campaign:c1) but answered no probe for 11.0 s "
        "(11 probes); its threads' stacks follow; not restarted (already restarted 1 times)"
    )
    assert lines == [hung, left, spent] and probes.said == [hung, left, spent]
    assert kids.asked == [("stacks", "orchestrator")]  # a stopped process takes no SIGUSR1; nothing is killed


def test_stop_says_what_the_probes_did() -> None:
    sup, lines = rig(Children(), restart=())
    sup.stop()
    assert lines == []
    sup.supervisor = Probes()
    sup.stop()
    assert lines == ["supervisor: probes answered 0"]

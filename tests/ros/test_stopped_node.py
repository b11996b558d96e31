"""A hung node, through the launched graph: the controller stopped with SIGSTOP at idle neither beats nor answers,
its process lives (state ``T``) and uses no CPU time; the supervisor names it hung, stopped, with the launcher's
default bounds, kills it (SIGKILL: a stopped process takes no other signal) and restarts it into its last accepted
set, within 15 s of the stop; a campaign then succeeds. Measured times are printed (``-s``)."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros

from ift_ros.ros.tools.client import GraphClient  # noqa: E402
from ift_ros.ros.tools.hung import read_proc  # noqa: E402
from ift_ros.ros.tools.supervisor import DEAF_AFTER_S  # noqa: E402
from ift_ros.testing.graphs import cli_tune, launched, pid_alive, wait_until  # noqa: E402
from tests.ros.node_parameters import get_parameters  # noqa: E402

RESTARTED_WITHIN_S = 15.0
"""From the SIGSTOP to the launcher's ``restarted`` line, s: the default bound (10 s) plus the probe period and the
kill."""


def test_a_controller_stopped_at_idle_is_restarted_and_a_campaign_then_succeeds(domain_id: int, tmp_path: Path) -> None:
    with launched(domain_id, "--scenario", "mass_damper", "--restart", "controller") as g:
        with GraphClient(domain_id=domain_id) as client:
            kp = get_parameters(client, "controller", "kp")
            victim = g.node_pids["controller"]
            mark = len(g.lines)
            t0 = time.monotonic()
            os.kill(victim, signal.SIGSTOP)

            def stopped() -> bool:  # the signal is delivered once the process is next scheduled
                reading = read_proc(victim, time.monotonic())
                return reading is not None and reading.state == "T"

            assert wait_until(stopped, 5.0)
            found = g.wait_for_line("/controller is hung: stopped (SIGSTOP) for", DEAF_AFTER_S + 10.0, after=mark)
            assert found, g.text[-3000:]
            t_found = g.times[g.lines.index(found)] - t0
            restarted = g.wait_for_line("[launch] controller died (exit -9); restarted (pid", 10.0, after=mark)
            assert restarted, g.text[-3000:]
            t_restarted = g.times[g.lines.index(restarted)] - t0
            up = g.wait_for_line("[controller]", 30.0, after=g.lines.index(restarted))
            assert up, g.text[-3000:]
            print(
                f"\ncontroller stopped at idle: found hung {t_found:.2f} s after the SIGSTOP, restarted "
                f"{t_restarted:.2f} s after it: {found}"
            )
            assert DEAF_AFTER_S - 1.0 < t_found < RESTARTED_WITHIN_S, found
            assert t_restarted < RESTARTED_WITHIN_S, restarted
            assert "no heartbeat and no answer for" in found and "a stopped process writes no stacks" in found
            assert "restarting it" in found, found
            assert not pid_alive(victim)
            assert g.node_pids["controller"] != victim
            assert not [line for line in g.lines[mark:] if "is deaf" in line or "is busy" in line]
            assert get_parameters(client, "controller", "kp") == kp  # its last accepted set
        code, res, out = cli_tune(domain_id, "--mode", "feedforward", "--iterations", "2", tmp=tmp_path)
        assert code == 0, out
        assert res["success"] and len(res["history"]) == 2, res.get("message")

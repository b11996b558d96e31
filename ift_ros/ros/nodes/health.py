"""What each node of the graph reports on ``diagnostics`` (:class:`~ift_ros.ros.runtime.Diagnostics`): one function
per node, reading only what is safe to read from another thread.
"""

from __future__ import annotations

from typing import Any

from ift_ros.ros.contract import CONTRACT_VERSION, VERSION_PARAMETER
from ift_ros.ros.nodes.stage_experiments import ExperimentRunner
from ift_ros.ros.nodes.stage_runner import StageRunner
from ift_ros.ros.runtime import Health


def stage_health(runner: StageRunner, experiments: ExperimentRunner, loop_mode: str) -> Health:
    """``/stage``: ERROR in the safe state, WARN when not active; the last experiment, the trips, the missed
    deadlines, the controller version loaded, the contract it speaks, its loop mode and last real-time factor."""
    fault = runner.fault
    level = "ERROR" if fault else ("OK" if runner.state == "active" else "WARN")
    return Health(
        level,
        f"safe state: {fault}" if fault else runner.state,
        {
            "state": runner.state,
            "last_experiment": experiments.last_experiment,
            "interlock_trips": runner.trips,
            "missed_deadlines": runner.missed,
            "controller_version": runner.version,
            VERSION_PARAMETER: CONTRACT_VERSION,
            "loop_mode": loop_mode,
            "real_time_factor": f"{experiments.last_real_time_factor:.3g}",
        },
    )


def controller_health(node: Any) -> Health:
    """``/controller``: the version in force, the campaign holding it, the FRF its gate judges on."""
    campaign = str(node.get_parameter("campaign.id").value)
    frf = node.frf
    return Health(
        "OK",
        f"controller v{node.version}" + (f", held by campaign {campaign}" if campaign else ""),
        {
            "state": f"campaign {campaign}" if campaign else "idle",
            "controller_version": node.version,
            "gate_frf": frf.experiment_id if frf is not None else "none",
        },
    )


def orchestrator_health(node: Any) -> Health:
    """``/orchestrator``: whether the stage beats."""
    peer = node._stage_peer
    beating = peer.alive
    return Health(
        "OK" if beating else "WARN",
        "stage beating" if beating else "stage not heard",
        {"state": "ready" if beating else "waiting for the stage", "stage_heartbeat_age_s": f"{peer.age_s():.2f}"},
    )


def tuner_health(node: Any) -> Health:
    """``/tuner``: the campaign running, the last experiment it asked for, the controller version it runs."""
    running = node.running
    ids = node.rig.experiment_ids
    return Health(
        "OK",
        f"campaign {running} running" if running else "idle",
        {
            "state": f"campaign {running}" if running else "idle",
            "last_experiment": ids[-1] if ids else "",
            "controller_version": node.rig.version,
        },
    )


def recorder_health(node: Any) -> Health:
    """``/recorder``: the bag open, messages dropped."""
    writer = node._writer
    dropped = int(node.dropped)
    return Health(
        "WARN" if dropped else "OK",
        f"recording {writer.directory}" if writer is not None else "idle",
        {"state": "recording" if writer is not None else "idle", "dropped": dropped},
    )

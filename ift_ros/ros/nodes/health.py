"""What each node of the graph reports on ``diagnostics`` (:class:`~ift_ros.ros.runtime.Diagnostics`): one function
per node, reading only what is safe to read from another thread. The stage's is its own (:meth:`StageNode.health`).
"""

from __future__ import annotations

from typing import Any

from ift_ros.ros.runtime import Health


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

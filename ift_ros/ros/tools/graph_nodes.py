"""The graph's nodes as a launcher knows them: their names, the services that show each is up, whom each needs, and
which are managed (lifecycle) nodes.

A node joins the graph here (and as its module in :mod:`ift_ros.ros.nodes`); what a launch starts of them is
:class:`~ift_ros.ros.tools.launch_plan.LaunchPlan`'s to work out.
"""

from __future__ import annotations

NODES = ("stage", "controller", "orchestrator", "tuner")
"""Node names; each is also its module in :mod:`ift_ros.ros.nodes`."""
RECORDER = "recorder"
"""The recorder node, started unless ``record=False``."""
VIEWER = "viewer"
"""The live view (:mod:`ift_ros.ros.nodes.viewer`), a process of its own, started with ``view_port``."""

NODE_SERVICES = {
    "stage": ("stage/run_experiment", "stage/reset", "stage/change_state"),
    "controller": ("controller/set_parameters_atomically", "controller/get_parameters"),
    "orchestrator": ("orchestrator/run_experiment", "orchestrator/run_ift_triple", "orchestrator/identify_frf"),
    "tuner": ("tuner/tune",),
    RECORDER: ("recorder/start", "recorder/stop"),
}
"""Each node's services (relative to the graph's namespace) that must be visible before it counts as up."""

NEEDS = {
    "stage": ("controller",),
    "controller": (),
    "orchestrator": ("stage",),
    "tuner": ("orchestrator", "controller", "stage", RECORDER),
    RECORDER: (),
}
"""Whom each node calls or listens to (the stage runs the controller's realisation; the tuner records through the
recorder): a launcher that starts only some nodes (``--nodes``) names those of them started elsewhere."""

LIFECYCLE_NODES = ("stage",)
"""The managed nodes: started unconfigured, brought to active by the launcher."""

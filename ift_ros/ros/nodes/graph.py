"""All four nodes in one process and one executor (the launcher's ``--single-process``).

``python -m ift_ros.ros.nodes.graph --ros-args -p scenario:=wafer_stage -p loop_mode:=lockstep``: the ``--ros-args``
parameters apply to every node (each declares what it uses).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from ift_ros.ros.nodes.controller import ControllerNode
from ift_ros.ros.nodes.orchestrator import OrchestratorNode
from ift_ros.ros.nodes.recorder import RecorderNode
from ift_ros.ros.nodes.stage import StageNode
from ift_ros.ros.nodes.tuner import TunerNode
from ift_ros.ros.runtime import run_nodes

NODE_CLASSES = (StageNode, ControllerNode, OrchestratorNode, TunerNode)
"""The graph's nodes, in start order (the recorder joins unless ``-p record:=false``)."""


def main(args: Sequence[str] | None = None) -> int:
    """Run the whole graph in this process until Ctrl-C or SIGTERM."""
    argv = list(args) if args is not None else sys.argv
    record = "record:=false" not in argv
    return run_nodes((*NODE_CLASSES, RecorderNode) if record else NODE_CLASSES, args)


if __name__ == "__main__":
    raise SystemExit(main())

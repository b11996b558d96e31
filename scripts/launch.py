#!/usr/bin/env python3
"""Start the ift-ros ROS 2 graph: ``.venv/bin/python scripts/launch.py [--scenario NAME] [--loop-mode lockstep]
[--domain-id N] [--single-process] [--discovery SUBNET]``; Ctrl-C (or SIGTERM) stops every node.

Its command line is :mod:`ift_ros.ros.tools.launch_cli`, the launcher :mod:`ift_ros.ros.tools.launcher` (both
importable by tests and the CLI).
"""

from __future__ import annotations

import sys

from ift_ros.ros.tools.stop_request import StopRequest, on_stop_signals  # first: a Ctrl-C from here on is kept

if __name__ == "__main__":
    stop = StopRequest()
    on_stop_signals(stop)
    from ift_ros.ros.tools.launch_cli import run_as_process

    sys.exit(run_as_process(stop))

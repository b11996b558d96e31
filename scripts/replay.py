#!/usr/bin/env python3
"""Re-publish a recorded bag with its recorded timing and QoS: ``.venv/bin/python scripts/replay.py BAG
[--rate R] [--topics ...] [--start-offset S] [--loop [--loops N]] [--wait-subscribers S] [--ack-timeout S]``.

The same as ``ift-ros replay``; the logic is :mod:`ift_ros.ros.tools.replay`.
"""

from __future__ import annotations

import sys

from ift_ros.ros.tools.replay import main

if __name__ == "__main__":
    sys.exit(main())

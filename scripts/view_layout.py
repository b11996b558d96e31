#!/usr/bin/env python3
"""Write the Foxglove layout of the live view and the bags: ``.venv/bin/python scripts/view_layout.py [--namespace
NS] [--out FILE]`` (default ``share/ift_ros/foxglove_layout.json``, the root namespace's)."""

from __future__ import annotations

import argparse
from pathlib import Path

from ift_ros.ros.view_layout import LAYOUT_PATH, layout_json


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--namespace", default="/", help="the graph's namespace (default: none)")
    p.add_argument("--out", type=Path, default=LAYOUT_PATH, help=f"default {LAYOUT_PATH}")
    a = p.parse_args()
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(layout_json(a.namespace))
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Re-record the shipped example bag ``bags/example_feedforward`` with the current code.

Launches the graph for ``mass_damper_quick`` (paper 2's mass-damper, a 1 s scan-and-return) with the recorder,
runs a 3-iteration feedforward campaign through ``/tuner/tune``, checks that ``ift-ros retune`` reproduces it bit
for bit on this machine, and replaces ``bags/example_feedforward`` with it (the mcap renamed to
``example_feedforward_0.mcap``). Run it when a message definition or a tuner decision changes, and commit the bag:
``tests/ros/tools/test_example_bag.py`` fails until then.

``.venv/bin/python scripts/record_example_bag.py [--domain-id N] [--out DIR]``
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
from pathlib import Path

import yaml

from ift_ros.ros.tools.bag_campaign import retune
from ift_ros.ros.tools.client import GraphClient, set_discovery, tune_request
from ift_ros.ros.tools.launch_options import LaunchOptions
from ift_ros.ros.tools.launcher import Launcher

ROOT = Path(__file__).resolve().parents[1]
NAME = "example_feedforward"
SCENARIO = "mass_damper_quick"
ITERATIONS = 3


def rename_bag(src: Path, dst: Path, name: str) -> None:
    """Copy the rosbag2 directory ``src`` to ``dst`` as the bag ``name`` (files and metadata renamed)."""
    meta = yaml.safe_load((src / "metadata.yaml").read_text())
    info = meta["rosbag2_bagfile_information"]
    files = info["relative_file_paths"]
    if len(files) != 1:
        raise SystemExit(f"{src}: {len(files)} storage files, expected 1")
    new_file = f"{name}_0.mcap"
    tmp = dst.with_name(dst.name + ".new")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    shutil.copyfile(src / files[0], tmp / new_file)
    info["relative_file_paths"] = [new_file]
    for f in info.get("files", []):
        f["path"] = new_file
    (tmp / "metadata.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))
    shutil.rmtree(dst, ignore_errors=True)
    tmp.rename(dst)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--domain-id", type=int, default=1 + os.getpid() % 100)
    p.add_argument("--out", type=Path, default=ROOT / "bags" / NAME, help="where the bag goes (default: the shipped)")
    a = p.parse_args(argv)
    set_discovery("LOCALHOST")
    with tempfile.TemporaryDirectory(prefix="ift_ros_example_bag_") as bags:
        opts = LaunchOptions(scenario=SCENARIO, domain_id=a.domain_id, record=True, bags_dir=bags)
        with open(os.devnull, "w") as log, Launcher(opts, out=log), GraphClient(domain_id=a.domain_id) as client:
            resp = client.tune(tune_request(mode="feedforward", iterations=ITERATIONS), timeout_s=600.0)
        if not resp.success or not resp.bag_path:
            print(f"campaign failed: {resp.message}", file=sys.stderr)
            return 1
        r = retune(Path(resp.bag_path))
        print(r.summary())
        if not r.exact:
            print("the fresh bag does not retune bit for bit on the machine that recorded it", file=sys.stderr)
            return 1
        rename_bag(Path(resp.bag_path), a.out, NAME)
    r = retune(a.out)
    print(f"{a.out}: {r.summary()}")
    return 0 if r.exact else 1


if __name__ == "__main__":
    raise SystemExit(main())

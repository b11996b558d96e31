"""Run shipped campaigns offline and write their reports to ``out/report_demo/<scenario>/``.

* ``wafer_stage``: paper 1's constrained feedback IFT (always).
* ``mass_damper``: paper 2's feedforward tuning, when that scenario is shipped.
* ``mass_damper_ripple``: paper 2's force-ripple compensation tuning, when shipped.

Usage: ``.venv/bin/python scripts/report_demo.py [--iterations N] [--out DIR]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

from ift_ros.core.scenario import load_scenario, shipped_scenarios
from ift_ros.core.tune.campaign import CampaignLog, run_campaign
from ift_ros.report import CampaignRecord, write_report

DEMOS = (("wafer_stage", "feedback"), ("mass_damper", "feedforward"), ("mass_damper_ripple", "ripple"))
"""(scenario, expected mode); only shipped scenarios are run."""


def run_demo(name: str, out_root: Path, iterations: int | None) -> Path:
    """Run scenario ``name``'s campaign and write its report under ``out_root / name``."""
    sc = load_scenario(name)
    settings = sc.campaign if iterations is None else dataclasses.replace(sc.campaign, iterations=iterations)
    log = CampaignLog()
    res = run_campaign(sc.rig(), settings, log=log)
    record = CampaignRecord.from_campaign(res, log, sc, settings=settings)
    return write_report(record, out_root / name)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=None, help="override the scenarios' iteration count")
    parser.add_argument("--out", type=Path, default=Path("out/report_demo"), help="output directory")
    args = parser.parse_args(argv)
    shipped = set(shipped_scenarios())
    for name, mode in DEMOS:
        if name not in shipped:
            print(f"{name}: not shipped, skipped ({mode} demo)")
            continue
        t0 = time.perf_counter()
        page = run_demo(name, args.out, args.iterations)
        print(f"{name} ({mode}): {page} in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

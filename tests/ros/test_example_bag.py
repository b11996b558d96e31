"""The bag shipped in bags/ works right after cloning: it is small, complete, re-tunes exactly and reports."""

from __future__ import annotations

from pathlib import Path

import pytest

from ift_ros.bag.reader import scan_bag
from ift_ros.ros.tools.bag_campaign import campaign_record, retune

pytestmark = pytest.mark.ros

EXAMPLE = Path(__file__).resolve().parents[2] / "bags" / "example_feedforward"


def test_shipped_bag_is_small_and_complete() -> None:
    size = sum(p.stat().st_size for p in EXAMPLE.iterdir())
    assert size < 4_000_000
    scan = scan_bag(EXAMPLE)
    assert scan.complete and not scan.problem
    assert {"/stage/trace", "/tuner/progress", "/tuner/campaign", "/controller/params"} <= set(scan.topics)


def test_shipped_bag_retunes_exactly_and_reports(tmp_path: Path) -> None:
    r = retune(EXAMPLE)
    assert r.exact and r.iterations == 3
    assert abs(r.recomputed_rho[-1][0] / (5.3 / 12) - 1) < 0.01 and abs(r.recomputed_rho[-1][1] / 0.6 - 1) < 0.01
    from ift_ros.report import write_report

    page = write_report(campaign_record(EXAMPLE), tmp_path)
    assert page.is_file() and len(list(tmp_path.glob("*.png"))) == 3

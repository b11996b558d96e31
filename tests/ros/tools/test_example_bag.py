"""The bag shipped in bags/ works right after cloning: it is small, complete, recorded with the code's own
interfaces, re-tunes to the recorded decisions and reports.

It is recorded on one machine and re-tuned on every other (CI included): the cross-machine check of
:func:`ift_ros.core.study.crosscheck.compare`'s rule. When a message definition or a tuner decision changes,
re-record it (``scripts/record_example_bag.py``) and commit it; until then these tests fail.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from ift_ros.bag.msgdefs import definition
from ift_ros.bag.reader import scan_bag
from ift_ros.ros.tools.bag_campaign import campaign_record, load_campaign, retune

pytestmark = pytest.mark.ros

EXAMPLE = Path(__file__).resolve().parents[3] / "bags" / "example_feedforward"


def test_shipped_bag_is_small_and_complete() -> None:
    size = sum(p.stat().st_size for p in EXAMPLE.iterdir())
    assert size < 4_000_000
    scan = scan_bag(EXAMPLE)
    assert scan.complete and not scan.problem
    assert {"/stage/trace", "/tuner/progress", "/tuner/campaign", "/controller/params"} <= set(scan.topics)


def test_shipped_bag_has_the_code_s_interfaces() -> None:
    """Every recorded type is the installed one: same type hash (RIHS01) and the same definition text."""
    scan = scan_bag(EXAMPLE)
    for topic, (msgtype, _qos, rihs01) in scan.topics.items():
        installed = definition(msgtype)
        assert rihs01 == installed.rihs01, f"{topic}: {msgtype} recorded as {rihs01}, installed {installed.rihs01}"
        assert scan.schemas[msgtype] == installed.text, f"{topic}: {msgtype}'s definition changed"


def test_shipped_bag_retunes_to_its_decisions_and_reports(tmp_path: Path) -> None:
    rc = load_campaign(EXAMPLE)
    assert rc.final_state == "done" and len(rc.records) == 3
    r = retune(EXAMPLE)
    print(r.summary())
    assert r.reproduces, r.summary()  # bit for bit on the machine that recorded it, within 1e-9 on the others
    assert r.iterations == 3 and [s.accepted for s in r.result.steps] == [True, True, True]
    assert abs(r.recomputed_rho[-1][0] / (5.3 / 12) - 1) < 0.01 and abs(r.recomputed_rho[-1][1] / 0.6 - 1) < 0.01
    from ift_ros.report import write_report

    page = write_report(campaign_record(EXAMPLE), tmp_path)
    assert page.is_file() and len(list(tmp_path.glob("*.png"))) == 3

"""What the controller says of a refused set and of a set in force, compared with texts written out by hand."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from ift_ros.core.tune.safety import SafetyVerdict
from ift_ros.ros.nodes.controller_words import gate_refusal, summary

pytestmark = pytest.mark.ros


def _verdict(g_db: float) -> SafetyVerdict:
    stability = SimpleNamespace(modulus_margin=0.12345)
    return SafetyVerdict(False, g_db, stability, "unstable on the measured FRF: winding 1")  # type: ignore[arg-type]


def test_the_gate_refusal_names_the_reason_the_margin_g_the_frf_and_the_version_kept() -> None:
    assert gate_refusal(_verdict(1.23456), frf_experiment_id=3, version=7) == (
        "refused by the safety gate (safety.enforce is on): unstable on the measured FRF: winding 1; "
        "modulus margin 0.123, g = 1.235 dB, judged on FRF 3; the controller keeps version 7"
    )
    assert "g = n/a (safety.check_bound off)," in gate_refusal(_verdict(float("nan")), frf_experiment_id=3, version=7)


def test_the_summary_gives_six_significant_digits_with_units() -> None:
    p = SimpleNamespace(kp=1234567.0, fd_hz=100.0, fi_hz=12.5, ff_acc=0.5, ff_vel=0.0, ff_jerk=1e-7, ff_snap=-2.0)
    assert summary(p) == (  # type: ignore[arg-type]
        "kp=1.23457e+06 N/m, fd=100 Hz, fi=12.5 Hz, ff_acc=0.5, ff_vel=0, ff_jerk=1e-07, ff_snap=-2"
    )

"""The autotune report names what the placement put where: notches on modes and shaping filters apart."""

from __future__ import annotations

from ift_ros.core.identify.resonances import Resonance
from ift_ros.core.identify.rigid_body import RigidBody
from ift_ros.core.model.controllers import ControllerParams, LowPass, Notch
from ift_ros.core.tune.autotune import AutotuneResult
from ift_ros.core.tune.placement import LoopDesign, Placement
from ift_ros.report.autotune import autotune_dict, autotune_tables

START = ControllerParams(kp=9e5, fd_hz=20.0, fi_hz=6.0, lowpass=LowPass(300.0, 0.7), ts_s=1e-4)
ON_MODE = Notch(1533.0, 0.012, 1533.0, 0.15)
SHAPING = Notch(104.0, 0.05, 115.0, 0.65)
PLACED = ControllerParams(kp=8e4, fd_hz=0.5, fi_hz=0.1, lowpass=LowPass(2250.0, 0.3), notches=(ON_MODE, SHAPING))


def _result() -> AutotuneResult:
    mode = Resonance(1533.0, 0.012, 21.9, 541.0, 1.0, 12, True)
    placement = Placement(RigidBody(20.2, 6.0, 300.0, 0.01), (mode,), (0,), LoopDesign(PLACED, -9.0, -0.5, 300.0, 1))
    return AutotuneResult(
        None, placement, START, PLACED, PLACED, 2.4e-14, 6.5e-14, 6.3e-19, {"start": 2.97, "placed": 5.5},
        (), (PLACED,), "completed",
    )  # fmt: skip


def test_the_shaping_filters_are_labelled_apart_from_the_notches_on_modes() -> None:
    tables = {title.split(" (")[0]: rows for title, _, rows in autotune_tables(_result(), sb_db=6.0)}
    by_stage = {row[0]: row[5] for row in tables["controllers"]}
    assert by_stage == {"start": "-", "placed": "1533/1533 Hz, 104/115 Hz (shaping)",
                        "final": "1533/1533 Hz, 104/115 Hz (shaping)"}  # fmt: skip
    assert autotune_dict(_result(), sb_db=6.0)["shaping_filters"] == 1

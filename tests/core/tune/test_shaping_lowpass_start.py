"""The shaping filters start again with the low-pass out of their way where the loop's low-pass is resonant.

On case 5 of the modal study seeded 0 the disturbance design's low-pass peaks just below the disturbance's band
(164 Hz, damping 0.1), and filters started with it stay in that low-bandwidth basin. The yardstick is the family
oracle's pick on that stage (``family_oracle`` with the true plant, the ``fd2`` box, seed 0, 10 generations,
population 6, 2 finishes; its feedback below): the placement, which reads only the FRF and the measured noise,
must reach at least the predicted error the pick has under the placement's own objective.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from ift_ros.core.model.controllers import ControllerParams, LowPass, Notch, realise
from ift_ros.core.scenario import load_scenario
from ift_ros.core.study.cases import modal_case_scenario
from ift_ros.core.tune import shaping
from ift_ros.core.tune.autotune import AUTOTUNE_MODE, autotune_placement
from ift_ros.core.tune.disturbance_weights import disturbance_weights
from ift_ros.core.tune.placement import Placement

PICK_PID = (117758.48135346809, 2.0, 0.11077663804015188)
PICK_LOWPASS = LowPass(2249.9999999996608, 0.19511101844964193)
PICK_FILTERS = (
    Notch(1427.7678457034506, 0.006159984072381041, 1297.970768821431, 0.039743109781757525),
    Notch(135.08949411578456, 0.0010532383814796638, 148.59844352734947, 0.35107743690712695),
)
"""The family oracle's pick on case 5: ``kp, fd_hz, fi_hz``, low-pass and filters (``J_e`` 5.88e-19 m^2 with its
least-squares feedforward)."""


def _placement() -> tuple[Placement, ControllerParams, float]:
    sc, _ = modal_case_scenario(load_scenario("modal_stage_low_mode"), 0, 5)
    campaign = replace(sc.campaign, mode=AUTOTUNE_MODE)
    rig = sc.rig()
    start = rig.current_controller()
    frf = rig.identify_frf(experiment_id=1)
    placed = autotune_placement(frf, start, campaign)
    assert frf.noise is not None and placed.frf is not None
    w = disturbance_weights(frf.noise, placed.frf, start, placed.rigid.mass_kg)
    kp, fd_hz, fi_hz = PICK_PID
    pick = replace(start, kp=kp, fd_hz=fd_hz, fi_hz=fi_hz, lowpass=PICK_LOWPASS, notches=PICK_FILTERS)
    s_db = -20.0 * np.log10(np.abs(1.0 + realise(pick).response(w.f_hz) * w.plant))
    return placed, start, w.predicted_db(s_db)


@pytest.mark.slow
def test_the_placement_reaches_the_oracle_picks_predicted_error_on_a_resonant_lowpass_case(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    placed, _, pick_db = _placement()
    assert placed.design.objective_db <= pick_db  # -2.85 dB against the pick's -2.79 dB
    assert placed.params.lowpass.f_hz > 1000.0  # the low-pass out of the filters' way
    assert placed.design.shaping == 2
    # without the starts the placement stays in the resonant low-pass's basin (-1.27 dB)
    monkeypatch.setattr(shaping, "LOWPASS_APART", np.inf)
    stuck, _, _ = _placement()
    assert stuck.design.objective_db > pick_db + 1.0

"""The modal study: stages drawn whole within their stated ranges, a safe start python-control calls stable inside
the bound, and a study of a modal scenario that runs autotune on the drawn stage."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import pytest

from ift_ros.core.scenario import load_scenario
from ift_ros.core.study.cases import (
    ModalVariations,
    PlantVariations,
    draw_modal_stage,
    perturbed_plant,
    safe_start,
    sample_case,
)
from ift_ros.core.study.study import run_study
from ift_ros.errors import InvalidParameterError
from ift_ros.testing.judge import judge

TS = 1e-4
V = ModalVariations()


def test_stages_stay_in_their_ranges_and_depend_on_seed_and_index_only() -> None:
    import numpy as np

    for i in range(60):
        st = draw_modal_stage(np.random.default_rng([3, i, 1]), V, TS)
        assert 5.0 <= st.mass_kg <= 40.0 and st.delay_s in (0.0, TS)
        assert 1 <= len(st.modes) <= 3  # a third mode at or above 4 kHz is left out
        assert 400.0 <= st.modes[0].f_hz <= 1200.0
        for a, b in zip(st.modes, st.modes[1:], strict=False):
            assert 1.4 <= b.f_hz / a.f_hz <= 2.5 and b.f_hz < 4000.0
        for m in st.modes:
            assert 0.005 <= m.damping <= 0.03 and 0.1 <= m.gain <= 0.6
    kw: dict[str, Any] = {"variations": PlantVariations(), "n_components": 2, "modal": V, "ts_s": TS}
    c1, c2 = sample_case(7, seed=1, **kw), sample_case(7, seed=1, **kw)
    assert c1 == c2 and c1.modal is not None
    assert sample_case(7, seed=2, **kw).modal != c1.modal and sample_case(8, seed=1, **kw).modal != c1.modal
    plain = sample_case(7, seed=1, variations=PlantVariations(), n_components=2)
    assert dataclasses.replace(c1, modal=None) == plain  # the stage's draw leaves the disturbance's alone


def test_safe_start_is_stable_inside_the_bound_by_python_control() -> None:
    import numpy as np

    sc = load_scenario("modal_stage_low_mode")
    bound = sc.campaign.feedback.bound
    for i in range(8):
        st = draw_modal_stage(np.random.default_rng([0, i, 1]), V, TS)
        p = safe_start(st, sc.controller, bound)
        v = judge(st, p)
        assert v.stable and v.max_s_db <= bound.constant_db - 1.0 + 0.02  # the two grids' peak search: 0.02 dB
        assert not p.notches and 3.0 * p.fd_hz <= st.modes[0].f_hz / 10.0 * (1.0 + 1e-12)
        assert p.ff_acc == pytest.approx(0.997 * st.mass_kg)


def test_a_modal_study_runs_autotune_on_the_drawn_stage_from_the_safe_start() -> None:
    sc = load_scenario("modal_stage_low_mode")
    campaign = dataclasses.replace(sc.campaign, iterations=2)
    res = run_study(sc, 2, seed=0, campaign=campaign, workers=0)
    assert res.modal == V and res.mode == "autotune" and res.to_dict()["modal"]["damping"] == (0.005, 0.03)
    bound = campaign.feedback.bound
    for c in res.cases:
        assert c.case.modal is not None
        assert perturbed_plant(sc.stage.plant, c.case).description["mass_kg"] == c.case.modal.mass_kg
        start = safe_start(c.case.modal, sc.controller, bound)
        assert c.initial.max_s_db == pytest.approx(judge(c.case.modal, start).max_s_db, abs=0.02)
        assert c.applied_max_s_db and c.unsafe_applied == 0 and c.improvement > 1.0
        n_ff = campaign.autotune.feedforward_before + campaign.autotune.feedforward_after
        # FRF, the start's, one per feedforward iteration, two triples, the final; no evaluation runs
        assert c.experiments == 1 + 1 + n_ff + 3 * 2 + 1
        assert math.isfinite(c.cost_before_m2)
    assert res.summary.improved == 2


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"mass_kg": (0.0, 1.0)}, "mass_kg"),
        ({"damping": (0.01, 1.5)}, "damping"),
        ({"spacing": (0.9, 2.0)}, "spacing"),
        ({"modes": (0, 2)}, "modes"),
        ({"delay_samples": (0, 11)}, "delay_samples"),
        ({"collocated_probability": 1.5}, "collocated_probability"),
        ({"max_mode_hz": 1000.0}, "max_mode_hz"),
    ],
)
def test_bad_ranges_are_refused_by_name(kwargs: dict[str, Any], name: str) -> None:
    with pytest.raises(InvalidParameterError) as e:
        ModalVariations(**kwargs)
    assert e.value.name == name


def test_a_case_as_a_scenario_is_the_studys_case() -> None:
    """``modal_case_scenario``: the case's plant is its modal stage (the response python-control's judge builds
    from the stage alone), its start the safe start inside the bound, its disturbance seeded as the case, and the
    template's reference and settings."""
    import numpy as np

    from ift_ros.core.study.cases import modal_case_scenario
    from ift_ros.testing.judge import plant_response

    template = load_scenario("modal_stage_low_mode")
    sc, modal = modal_case_scenario(template, 0, 3)
    case = sample_case(3, seed=0, variations=PlantVariations(), n_components=2, modal=V, ts_s=TS)
    assert case.modal == modal and sc.name == "case3"
    f = np.geomspace(1.0, 4000.0, 400)
    want = plant_response(modal, f, TS)
    assert np.max(np.abs(sc.stage.plant.response(f) / want - 1.0)) < 1e-5  # two discretisations: 3.7e-6 here
    v = judge(modal, sc.controller)
    bound = template.campaign.feedback.bound
    assert v.stable and v.max_s_db <= bound.constant_db - 1.0 + 0.02  # the safe start's rule, two grids: 0.02 dB
    assert sc.stage.disturbance.seed == case.seed
    assert sc.trajectory == template.trajectory and sc.campaign == template.campaign

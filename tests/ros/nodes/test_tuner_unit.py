"""The tuner's side of the scenario and its request handling, without a graph."""

from __future__ import annotations

import ast
import dataclasses
from pathlib import Path
from typing import Any

import pytest
from ift_ros_msgs.srv import Tune

from ift_ros.errors import InvalidParameterError
from ift_ros.ros.nodes import campaign_bag, tuner_preflight, tuner_view
from ift_ros.ros.nodes.campaign_feed import CampaignFeed, JudgedSets

pytestmark = pytest.mark.ros

ROS = Path(tuner_view.__file__).parent


def _imports(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            names |= {f"{node.module}.{a.name}" for a in node.names}
        elif isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
    return names


def test_the_tuner_view_has_no_plant() -> None:
    view = tuner_view.tuner_view("wafer_stage")
    fields = {f.name for f in dataclasses.fields(view)}
    assert fields == {"name", "ts_s", "trajectory", "controller", "campaign", "campaign_keys"}
    for f in fields:
        assert "Stage" not in type(getattr(view, f)).__name__ and "Plant" not in type(getattr(view, f)).__name__


@pytest.mark.parametrize(
    "module",
    [
        "tuner.py",
        "graph_rig.py",
        "tuner_preflight.py",
        "tuner_answer.py",
        "campaign_feed.py",
        "campaign_bag.py",
        "tuning_parameters.py",
        "controller_changes.py",
        "controller_claim.py",
        "realisations.py",
    ],
)
def test_the_tuner_cannot_reach_the_plant(module: str) -> None:
    """Structural: the tuner and its executor import nothing that builds or holds a plant."""
    forbidden = ("scenario", "testbed", "plants", "simulate", "disturbances", "lockstep", "stage")
    imported = _imports(ROS / module)
    assert not [i for i in imported if any(f in i.split(".")[-2:] for f in forbidden)], imported


@pytest.mark.parametrize(
    ("fields", "name"),
    [
        ({"mode": "chaos"}, "mode"),
        ({"iterations": 201}, "iterations"),
        ({"sb_db": 0.0}, "sb_db"),
        ({"sb_db": 8.0, "sb_curve_f_hz": [10.0, 100.0], "sb_curve_db": [6.0, 9.0]}, "sb_db"),
        ({"sb_curve_f_hz": [10.0, 100.0], "sb_curve_db": [6.0]}, "sb_curve_db"),
        ({"sb_curve_f_hz": [100.0, 10.0], "sb_curve_db": [6.0, 9.0]}, "sb_curve_f_hz"),
        ({"epsilon_db": 30.0}, "epsilon_db"),
        ({"alpha_m2": float("nan")}, "alpha_m2"),
        ({"gamma0": 2.0}, "gamma0"),
        ({"frf_margin_db": 25.0}, "frf_margin_db"),
        ({"constrained": 2}, "constrained"),
        ({"feedback_parameters": ["kp", "kp"]}, "feedback_parameters"),
        ({"feedback_parameters": ["kp", "Kp"]}, "feedback_parameters"),
        ({"feedback_parameters": [""]}, "feedback_parameters"),
    ],
)
def test_bad_request_fields_are_named(fields: dict[str, object], name: str) -> None:
    view = tuner_view.tuner_view("wafer_stage")
    with pytest.raises(InvalidParameterError) as err:
        tuner_preflight.campaign_settings(view, Tune.Request(**fields), first_experiment_id=1)
    assert err.value.name == name


def test_an_empty_request_is_the_scenarios_campaign() -> None:
    view = tuner_view.tuner_view("wafer_stage")
    r = tuner_preflight.campaign_settings(view, Tune.Request(), first_experiment_id=7)
    s = r.settings
    assert s.first_experiment_id == 7 and s.iterations == 10 and s.mode == "feedback"
    assert dataclasses.replace(s, first_experiment_id=view.campaign.first_experiment_id) == view.campaign
    assert r.sources["feedback.sb_db"] == "scenario" and r.sources["feedback.h_rel"] == "default"


def _scenario_with(tmp_path: Path, text: str, replace: str) -> tuner_view.TunerView:
    src = Path(tuner_view.__file__).parents[2] / "scenarios" / "wafer_stage.yaml"
    assert replace in src.read_text()
    path = tmp_path / "user.yaml"
    path.write_text(src.read_text().replace(replace, text))
    return tuner_view.tuner_view(path)


def test_the_scenarios_own_bound_holds_when_the_request_leaves_it_unset(tmp_path: Path) -> None:
    """The user's 7.5 dB in the scenario file is what the campaign runs against: an unset request field never
    brings back a shipped default (9.5 dB) over it; a request that names 8.0 gets 8.0, and says so."""
    view = _scenario_with(tmp_path, "sb_db: 7.5", "sb_db: 9.5")
    r = tuner_preflight.campaign_settings(view, Tune.Request(mode="feedback", iterations=3), first_experiment_id=1)
    assert r.settings.feedback.bound.sb_db == 7.5 and r.sources["feedback.sb_db"] == "scenario"
    assert r.settings.iterations == 3 and r.sources["iterations"] == "request"
    r = tuner_preflight.campaign_settings(view, Tune.Request(sb_db=8.0), first_experiment_id=1)
    assert r.settings.feedback.bound.sb_db == 8.0 and r.sources["feedback.sb_db"] == "request"


def test_a_curve_bound_stays_a_curve(tmp_path: Path) -> None:
    view = _scenario_with(tmp_path, "sb_db: [[1.0, 6.0], [100.0, 7.5], [5000.0, 9.0]]", "sb_db: 9.5")
    r = tuner_preflight.campaign_settings(view, Tune.Request(), first_experiment_id=1)
    assert r.settings.feedback.bound.sb_db == ((1.0, 6.0), (100.0, 7.5), (5000.0, 9.0))
    req = Tune.Request(sb_curve_f_hz=[10.0, 1000.0], sb_curve_db=[6.5, 8.5])
    r = tuner_preflight.campaign_settings(view, req, first_experiment_id=1)
    assert r.settings.feedback.bound.sb_db == ((10.0, 6.5), (1000.0, 8.5)) and r.sources["feedback.sb_db"] == "request"


def test_parameters_lie_between_the_scenario_and_the_request(tmp_path: Path) -> None:
    """defaults < scenario < parameters (--params-file, ros2 param set) < request, for each setting on its own."""
    view = _scenario_with(tmp_path, "sb_db: 7.5", "sb_db: 9.5")
    flat = {"feedback.sb_db": 7.0, "feedback.alpha_m2": 2e-17, "feedback.h_rel": 0.02, "iterations": 10}
    r = tuner_preflight.campaign_settings(view, Tune.Request(alpha_m2=3e-17), parameters=flat, first_experiment_id=1)
    fb = r.settings.feedback
    assert (fb.bound.sb_db, fb.alpha_m2, fb.h_rel, fb.epsilon_db) == (7.0, 3e-17, 0.02, 0.5)
    assert r.sources["feedback.sb_db"] == "parameter" and r.sources["feedback.alpha_m2"] == "request"
    assert r.sources["feedback.h_rel"] == "parameter" and r.sources["iterations"] == "scenario"  # unchanged value
    assert r.sources["feedback.epsilon_db"] == "scenario" and r.sources["feedback.max_inner"] == "default"


def test_the_feedback_set_comes_from_the_request_else_the_scenario() -> None:
    view = tuner_view.tuner_view("wafer_stage_detuned_notch")
    filters = ("kp", "fd_hz", "fi_hz", "notch1.fz_hz", "notch1.fp_hz")
    assert (
        tuner_preflight.campaign_settings(view, Tune.Request(), first_experiment_id=1).settings.feedback.parameters
        == filters
    )
    req = Tune.Request(feedback_parameters=["kp", "notch2.zeta_p"])
    got = tuner_preflight.campaign_settings(view, req, first_experiment_id=1).settings.feedback.parameters
    assert got == ("kp", "notch2.zeta_p")
    p = view.controller
    with pytest.raises(InvalidParameterError, match="initial_parameters"):  # 5 names, 3 values
        tuner_preflight.with_rho(p, "feedback", [1e7, 80.0, 20.0], filters)
    assert tuner_preflight.with_rho(p, "feedback", [1e7, 80.0, 20.0, 1000.0, 850.0], filters).notches[0].fz_hz == 1000.0


def test_the_feedforward_set_comes_from_the_request_else_the_scenario() -> None:
    view = tuner_view.tuner_view("wafer_stage")
    assert tuner_preflight.campaign_settings(
        view, Tune.Request(), first_experiment_id=1
    ).settings.feedforward.parameters == (
        "ff_acc",
        "ff_vel",
    )
    req = Tune.Request(mode="feedforward", feedforward_parameters=["ff_acc", "ff_vel", "ff_jerk"])
    got = tuner_preflight.campaign_settings(view, req, first_experiment_id=1).settings.feedforward.parameters
    assert got == ("ff_acc", "ff_vel", "ff_jerk")


def test_initial_parameters_of_the_wrong_length_are_refused() -> None:
    p = tuner_view.tuner_view("wafer_stage").controller
    with pytest.raises(InvalidParameterError, match="initial_parameters"):
        tuner_preflight.with_rho(p, "feedback", [1e7, 80.0])
    assert tuner_preflight.with_rho(p, "feedforward", [1.0, 2.0]).rho_feedforward.tolist() == [1.0, 2.0]
    with_snap = tuner_preflight.with_rho(
        p, "feedforward", [1.0, 2.0, 3e-7], feedforward=("ff_acc", "ff_vel", "ff_snap")
    )
    assert (with_snap.ff_acc, with_snap.ff_vel, with_snap.ff_snap) == (1.0, 2.0, 3e-7)
    with pytest.raises(InvalidParameterError, match="initial_parameters"):  # ff_snap alone: 1 value
        tuner_preflight.with_rho(p, "feedforward", [1.0, 2.0], feedforward=("ff_snap",))
    with_jerk = tuner_preflight.with_rho(p, "feedforward", [2e-3, 18.5], feedforward=("ff_jerk", "ff_acc"))
    assert (with_jerk.ff_acc, with_jerk.ff_vel, with_jerk.ff_jerk) == (18.5, p.ff_vel, 2e-3)


def test_the_ros2_cli_example_request_needs_no_more_fields() -> None:
    """``ros2 service call /tuner/tune ift_ros_msgs/srv/Tune "{mode: feedback, iterations: 10}"`` sets just these
    two fields (ros2cli is not in the wheels; this is what its YAML-to-request step does)."""
    import yaml

    from ift_ros.ros.tools.client import tune_request

    req = tune_request(**yaml.safe_load("{mode: feedback, iterations: 10}"))
    view = tuner_view.tuner_view("wafer_stage")
    got = tuner_preflight.campaign_settings(view, req, first_experiment_id=view.campaign.first_experiment_id).settings
    assert got == view.campaign


def test_a_bag_does_not_wait_for_what_a_dead_node_published() -> None:
    published = {"/stage/telemetry": 6, "/stage/trace": 1, "/orchestrator/frf": 1, "/tuner/progress": 3}
    assert campaign_bag.expectations_without(published, {"stage"}) == {"/orchestrator/frf": 1, "/tuner/progress": 3}
    assert campaign_bag.expectations_without(published, set()) == published
    assert campaign_bag.expectations_without(published, {"orchestrator", "stage"}) == {"/tuner/progress": 3}


def test_the_bag_expects_every_campaign_topic_of_every_node() -> None:
    pairs = campaign_bag.bag_publishers(["/stage", "/controller", "/orchestrator", "/tuner"])
    assert set(pairs) == {
        ("/stage/trace", "/stage"),
        ("/stage/telemetry", "/stage"),
        ("/controller/params", "/controller"),
        ("/controller/realisation", "/controller"),
        ("/orchestrator/frf", "/orchestrator"),
        ("/tuner/progress", "/tuner"),
        ("/tuner/campaign", "/tuner"),
        ("/tuner/sensitivity", "/tuner"),
        *(("/parameter_events", n) for n in ("/stage", "/controller", "/orchestrator", "/tuner")),
    }
    assert len(pairs) == len(set(pairs))


def test_under_a_namespace_the_bag_expectations_are_the_namespaces() -> None:
    published = {"/x/stage/telemetry": 6, "/x/stage/trace": 1, "/x/tuner/progress": 3, "/x/stagex/y": 1}
    assert campaign_bag.expectations_without(published, {"stage"}, "/x") == {"/x/tuner/progress": 3, "/x/stagex/y": 1}
    assert campaign_bag.expectations_without(published, {"stage"}) == published  # not the root graph's /stage
    pairs = campaign_bag.bag_publishers(["/x/stage", "/x/tuner"], "/x/parameter_events")
    assert ("/x/stage/trace", "/x/stage") in pairs and ("/x/parameter_events", "/x/tuner") in pairs
    assert all(t.startswith("/x/") and n.startswith("/x/") for t, n in pairs)


def test_a_refused_candidate_is_shown_once_and_an_unchanged_loop_not_again() -> None:
    """``tuner/sensitivity`` from :class:`JudgedSets` and :class:`CampaignFeed`, on stand-ins for the publishers:
    the refused candidate with the gate's reason and its |S| (against the FRF's own formula, -20 log10 |1 + C P|),
    then an applied set, then a step whose loop did not change (nothing); each message counted on its topic."""
    from types import SimpleNamespace

    import numpy as np

    from ift_ros.core.model.controllers import realise
    from ift_ros.core.scenario import load_scenario
    from ift_ros.core.tune.campaign import CampaignLog
    from ift_ros.core.tune.tuning import TuningStep

    sc = load_scenario("wafer_stage")
    frf = sc.rig().identify_frf(experiment_id=1)
    start = sc.controller
    refused = dataclasses.replace(start, kp=40.0 * start.kp)
    sent: list[Any] = []
    counted: list[str] = []
    unused = SimpleNamespace(topic_name="/tuner/unused", publish=lambda m: pytest.fail(f"published {m}"))
    feed = CampaignFeed(
        progress=unused,
        info=unused,
        sensitivity=SimpleNamespace(topic_name="/tuner/sensitivity", publish=sent.append),
        stamp=lambda: None,
        count=counted.append,
    )
    log = CampaignLog()
    seen = JudgedSets(frf_before=None, loop=start)
    bound = sc.campaign.feedback.bound

    def step(i: int, accepted: bool, note: str) -> TuningStep:
        z = np.zeros(1)
        return TuningStep(i, ("kp",), z, z, 0.0, 0.0, z, np.eye(1), accepted=accepted, note=note)

    def judge(s: TuningStep, in_force: Any) -> None:
        judged = seen.new_set(s, log, frf, in_force)
        if judged is not None:
            feed.sensitivity("c1", s, judged, frf, bound)

    log.refused.append(refused)
    judge(step(0, False, "refused: unstable"), start)
    applied = dataclasses.replace(start, kp=1.1 * start.kp)
    judge(step(1, True, "accepted"), applied)
    judge(step(2, True, "accepted"), dataclasses.replace(applied, ff_acc=applied.ff_acc + 1.0))  # same loop
    assert [(m.iteration, m.applied, m.verdict) for m in sent] == [(1, False, "refused: unstable"), (2, True, "")]
    assert counted == ["/tuner/sensitivity", "/tuner/sensitivity"]
    for m, p in zip(sent, (refused, applied), strict=True):
        want = -20.0 * np.log10(np.abs(1.0 + realise(p).response(frf.f_hz) * frf.response))
        assert np.max(np.abs(np.asarray(m.s_db) - want)) < 1e-9
        assert m.g_db == pytest.approx(float(np.max(want - bound.at(frf.f_hz))), abs=1e-9)


def test_nothing_is_shown_before_the_campaign_measured_its_own_frf() -> None:
    """A set is judged on the campaign's FRF: none yet, or the one the rig held before the campaign, shows nothing."""
    import numpy as np

    from ift_ros.core.scenario import load_scenario
    from ift_ros.core.tune.campaign import CampaignLog
    from ift_ros.core.tune.tuning import TuningStep

    sc = load_scenario("wafer_stage")
    frf = sc.rig().identify_frf(experiment_id=1)
    z = np.zeros(1)
    accepted = TuningStep(0, ("kp",), z, z, 0.0, 0.0, z, np.eye(1), accepted=True, note="accepted")
    other = dataclasses.replace(sc.controller, kp=2.0 * sc.controller.kp)
    log = CampaignLog(refused=[other])
    assert JudgedSets(frf_before=None, loop=None).new_set(accepted, log, None, other) is None
    assert JudgedSets(frf_before=frf, loop=None).new_set(accepted, log, frf, other) is None

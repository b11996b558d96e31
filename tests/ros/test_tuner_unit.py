"""The tuner's side of the scenario and its request handling, without a graph."""

from __future__ import annotations

import ast
import dataclasses
from pathlib import Path

import pytest
from ift_ros_msgs.srv import Tune

from ift_ros.errors import InvalidParameterError
from ift_ros.ros.nodes import tuner, tuner_view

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
    assert fields == {"name", "ts_s", "trajectory", "controller", "campaign"}
    for f in fields:
        assert "Stage" not in type(getattr(view, f)).__name__ and "Plant" not in type(getattr(view, f)).__name__


@pytest.mark.parametrize("module", ["tuner.py", "ros_executor.py"])
def test_the_tuner_cannot_reach_the_plant(module: str) -> None:
    """Structural: the tuner and its executor import nothing that builds or holds a plant."""
    forbidden = ("scenario", "testbed", "plants", "simulate", "disturbances", "lockstep", "stage")
    imported = _imports(ROS / module)
    assert not [i for i in imported if any(f in i.split(".")[-2:] for f in forbidden)], imported


@pytest.mark.parametrize(
    ("fields", "name"),
    [
        ({"mode": "chaos"}, "mode"),
        ({"iterations": 0}, "iterations"),
        ({"sb_db": 0.0}, "sb_db"),
        ({"epsilon_db": -1.0}, "epsilon_db"),
        ({"alpha_m2": float("nan")}, "alpha_m2"),
        ({"gamma0": 2.0}, "gamma0"),
        ({"feedback_parameters": ["kp", "kp"]}, "feedback_parameters"),
        ({"feedback_parameters": ["kp", "Kp"]}, "feedback_parameters"),
        ({"feedback_parameters": [""]}, "feedback_parameters"),
    ],
)
def test_bad_request_fields_are_named(fields: dict[str, object], name: str) -> None:
    base = tuner_view.tuner_view("wafer_stage").campaign
    with pytest.raises(InvalidParameterError) as err:
        tuner.campaign_settings(base, Tune.Request(**fields), first_experiment_id=1)
    assert err.value.name == name


def test_request_defaults_are_paper1s_settings() -> None:
    base = tuner_view.tuner_view("wafer_stage").campaign
    s = tuner.campaign_settings(base, Tune.Request(), first_experiment_id=7)
    assert s.first_experiment_id == 7 and s.iterations == 10 and s.mode == "feedback"
    assert dataclasses.replace(s, first_experiment_id=base.first_experiment_id) == base


def test_the_feedback_set_comes_from_the_request_else_the_scenario() -> None:
    base = tuner_view.tuner_view("wafer_stage_detuned_notch").campaign
    filters = ("kp", "fd_hz", "fi_hz", "notch1.fz_hz", "notch1.fp_hz")
    assert tuner.campaign_settings(base, Tune.Request(), first_experiment_id=1).feedback.parameters == filters
    req = Tune.Request(feedback_parameters=["kp", "notch2.zeta_p"])
    assert tuner.campaign_settings(base, req, first_experiment_id=1).feedback.parameters == ("kp", "notch2.zeta_p")
    p = tuner_view.tuner_view("wafer_stage_detuned_notch").controller
    with pytest.raises(InvalidParameterError, match="initial_parameters"):  # 5 names, 3 values
        tuner.with_rho(p, "feedback", [1e7, 80.0, 20.0], filters)
    assert tuner.with_rho(p, "feedback", [1e7, 80.0, 20.0, 1000.0, 850.0], filters).notches[0].fz_hz == 1000.0


def test_initial_parameters_of_the_wrong_length_are_refused() -> None:
    p = tuner_view.tuner_view("wafer_stage").controller
    with pytest.raises(InvalidParameterError, match="initial_parameters"):
        tuner.with_rho(p, "feedback", [1e7, 80.0])
    assert tuner.with_rho(p, "feedforward", [1.0, 2.0]).rho_feedforward.tolist() == [1.0, 2.0]


def test_the_ros2_cli_example_request_needs_no_more_fields() -> None:
    """``ros2 service call /tuner/tune ift_ros_msgs/srv/Tune "{mode: feedback, iterations: 10}"`` sets just these
    two fields (ros2cli is not in the wheels; this is what its YAML-to-request step does)."""
    import yaml

    from ift_ros.ros.tools.client import tune_request

    req = tune_request(**yaml.safe_load("{mode: feedback, iterations: 10}"))
    base = tuner_view.tuner_view("wafer_stage").campaign
    assert tuner.campaign_settings(base, req, first_experiment_id=base.first_experiment_id) == base


def test_a_bag_does_not_wait_for_what_a_dead_node_published() -> None:
    published = {"/stage/telemetry": 6, "/stage/trace": 1, "/orchestrator/frf": 1, "/tuner/progress": 3}
    assert tuner.expectations_without(published, {"stage"}) == {"/orchestrator/frf": 1, "/tuner/progress": 3}
    assert tuner.expectations_without(published, set()) == published
    assert tuner.expectations_without(published, {"orchestrator", "stage"}) == {"/tuner/progress": 3}


def test_the_bag_expects_every_campaign_topic_of_every_node() -> None:
    pairs = tuner.bag_publishers(["/stage", "/controller", "/orchestrator", "/tuner"])
    assert set(pairs) == {
        ("/stage/trace", "/stage"),
        ("/stage/telemetry", "/stage"),
        ("/controller/params", "/controller"),
        ("/controller/realisation", "/controller"),
        ("/orchestrator/frf", "/orchestrator"),
        ("/tuner/progress", "/tuner"),
        ("/tuner/campaign", "/tuner"),
        *(("/parameter_events", n) for n in ("/stage", "/controller", "/orchestrator", "/tuner")),
    }
    assert len(pairs) == len(set(pairs))


def test_under_a_namespace_the_bag_expectations_are_the_namespaces() -> None:
    published = {"/x/stage/telemetry": 6, "/x/stage/trace": 1, "/x/tuner/progress": 3, "/x/stagex/y": 1}
    assert tuner.expectations_without(published, {"stage"}, "/x") == {"/x/tuner/progress": 3, "/x/stagex/y": 1}
    assert tuner.expectations_without(published, {"stage"}) == published  # not the root graph's /stage
    pairs = tuner.bag_publishers(["/x/stage", "/x/tuner"], "/x/parameter_events")
    assert ("/x/stage/trace", "/x/stage") in pairs and ("/x/parameter_events", "/x/tuner") in pairs
    assert all(t.startswith("/x/") and n.startswith("/x/") for t, n in pairs)

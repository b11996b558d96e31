"""Every interface that carries a setting is held against the setting's one declaration in the core.

For each interface (the ``Tune`` service and action, ``ControllerParams``/``Notch`` messages, the controller's and
the tuner's ROS parameters, the ``ift-ros tune`` flags, scenario files): each field matches a declared setting
(name, type, and where it has one, the declared description, unit and range), and no declared setting that the
interface should carry is missing from it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest
import yaml
from ift_ros_msgs import action, msg, srv
from rcl_interfaces.msg import ParameterType

from ift_ros.core.declare import declared, flat_declared
from ift_ros.core.model.controllers import ControllerParams, Notch
from ift_ros.core.scenario import parse_scenario, safe_load
from ift_ros.core.tune.campaign import CampaignSettings
from ift_ros.core.tune.safety import GateSettings
from ift_ros.ros import params
from ift_ros.ros import settings as settings_io

pytestmark = pytest.mark.ros

SPEC = Path(__file__).resolve().parents[2] / "msgs_spec" / "ift_ros_msgs"
SCENARIO = Path(__file__).resolve().parents[2] / "ift_ros" / "scenarios" / "wafer_stage.yaml"
ROS_TYPES = {
    "float64": "double",
    "float64[]": "sequence<double>",
    "uint32": "uint32",
    "int8": "int8",
    "string": "string",
    "string[]": "sequence<string>",
}
PARAM_TYPES = {
    "double": ParameterType.PARAMETER_DOUBLE,
    "double[]": ParameterType.PARAMETER_DOUBLE_ARRAY,
    "bool": ParameterType.PARAMETER_BOOL,
    "integer": ParameterType.PARAMETER_INTEGER,
    "string": ParameterType.PARAMETER_STRING,
    "string[]": ParameterType.PARAMETER_STRING_ARRAY,
}


def test_every_setting_a_request_may_name_is_a_tune_field_and_no_other() -> None:
    fields = srv.Tune.Request.get_fields_and_field_types()
    want = {f.field: ROS_TYPES[f.ros_type] for f in settings_io.REQUEST_FIELDS}
    want |= {k: ROS_TYPES[v] for k, v in settings_io.OTHER_REQUEST_FIELDS.items()}
    assert fields == want
    carried = {f.flat for f in settings_io.REQUEST_FIELDS}
    asked = {f.name for f in flat_declared(CampaignSettings) if f.setting.request}
    assert carried == asked and "feedback.frf_margin_db" in carried and "feedback.sb_db" in carried
    # the defaults say "unset" and the goal of the action is the request
    req = srv.Tune.Request()
    for f in settings_io.REQUEST_FIELDS:
        got = getattr(req, f.field)
        assert (list(got) if f.ros_type.endswith("[]") else got) == (
            list(f.unset) if f.ros_type.endswith("[]") else f.unset
        )
    assert action.Tune.Goal.get_fields_and_field_types() == fields


@pytest.mark.parametrize("rel", settings_io.TUNE_FILES)
def test_the_tune_interface_files_are_generated_from_the_declarations(rel: str) -> None:
    """``scripts/gen_interfaces`` writes them; a declaration changed without running it fails here."""
    text = (SPEC / rel).read_text()
    assert settings_io.with_tune_request(text) == text
    for f in settings_io.REQUEST_FIELDS:
        if not f.field.endswith(("_curve_f_hz", "_curve_db")):
            assert f.setting.description in text, f.field


def test_the_tune_answers_say_the_settings_used() -> None:
    assert "settings_yaml" in srv.Tune.Response.get_fields_and_field_types()
    assert "settings_yaml" in action.Tune.Result.get_fields_and_field_types()


def test_the_controller_params_message_is_the_controllers_declared_fields() -> None:
    flats = flat_declared(ControllerParams)
    want = [f.name for f in flats if f.path[0] != "notches"]
    want.insert([f.path[0] for f in flats].index("notches"), "notches")
    got = msg.ControllerParams.get_fields_and_field_types()
    assert [n for n in got] == want
    kinds = {f.name: f.kind for f in flats}
    for name, t in got.items():
        if name != "notches":
            assert t == {"double": "double", "double[]": "sequence<double>", "bool": "boolean"}[kinds[name]], name
    assert list(msg.Notch.get_fields_and_field_types()) == [d.name for d in declared(Notch)]


def test_the_controller_parameters_are_the_declared_ones(ros_domain_id: int) -> None:
    import rclpy
    from rclpy.context import Context

    from ift_ros.ros.nodes.controller import ControllerNode
    from ift_ros.ros.nodes.tuner import TunerNode

    context = Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    try:
        controller = ControllerNode(context=context)
        tuner = TunerNode(context=context)
        try:
            own = {"scenario", "campaign.id", "campaign.owner", "state_file", "resume", "peer_restart_wait_s"}
            own |= {"use_sim_time", "start_type_description_service"}
            names = set(controller.list_parameters([], 0).names) - own
            specs = {s.name: s for s in (*params.SPECS, *params.SAFETY_SPECS, *params.CAMPAIGN_SPECS)}
            assert names == set(specs)
            assert {s.name for s in params.SAFETY_SPECS} == {f"safety.{d.name}" for d in declared(GateSettings)}
            for name, spec in specs.items():
                d = controller.describe_parameter(name)
                assert d.type == PARAM_TYPES[spec.kind], name
                assert d.description.startswith(spec.setting.description), (name, d.description)
                if spec.setting.unit:
                    assert spec.setting.unit in d.description, name
            kp = controller.describe_parameter("kp").floating_point_range[0]
            assert (kp.from_value, kp.to_value) == (0.0, 1e12)
            fd = controller.describe_parameter("fd_hz").floating_point_range[0]
            assert fd.to_value == 0.5 / controller.controller.ts_s  # "nyquist", resolved per sample time

            tuning = {n for n in tuner.list_parameters([], 0).names if n.startswith("tuning.")}
            wanted = {p.name for p in settings_io.tuning_parameters()}
            assert tuning == wanted
            flat = {f.name for f in flat_declared(CampaignSettings)} - set(settings_io.NOT_SETTINGS)
            assert {p.flat for p in settings_io.tuning_parameters()} == flat
            for p in settings_io.tuning_parameters():
                d = tuner.describe_parameter(p.name)
                assert d.type == PARAM_TYPES[p.kind] and d.description.startswith(p.setting.description), p.name
            it = tuner.describe_parameter("tuning.iterations").integer_range[0]
            assert (it.from_value, it.to_value) == (1, 200)
        finally:
            tuner.destroy_node()
            controller.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_the_tune_flags_are_the_request_settings() -> None:
    p = argparse.ArgumentParser()
    settings_io.add_request_flags(p)
    flags = {o for a in p._actions for o in a.option_strings} - {"-h", "--help"}
    want = {
        "--" + f.field.replace("_", "-")
        for f in settings_io.REQUEST_FIELDS
        if not f.field.endswith(("_f_hz", "_curve_db"))
    }
    assert flags == want | {"--unconstrained"}
    for a in p._actions:
        if a.option_strings and a.option_strings[0] != "-h" and a.option_strings[0] != "--unconstrained":
            f = next(f for f in settings_io.REQUEST_FIELDS if f.field == a.dest)
            assert a.help is not None and a.help.startswith(f.setting.description), a.dest
            assert a.default is None  # unset: the tuner's holds
    parsed = p.parse_args(["--sb-db", "10:6,1000:9", "--unconstrained", "--iterations", "3"])
    assert settings_io.request_values(parsed) == {
        "sb_db": ((10.0, 6.0), (1000.0, 9.0)),
        "constrained": False,
        "iterations": 3,
    }


def test_every_declared_campaign_setting_is_a_scenario_key() -> None:
    """A scenario file can set each declared setting under its key (``tuning.feedback.sb_db``), and the value read is
    the one written."""
    data = safe_load(SCENARIO.read_text())
    for f in flat_declared(CampaignSettings):
        section, _, key = f.name.rpartition(".")
        d = yaml.safe_load(yaml.safe_dump(data))
        tuning = d.setdefault("tuning", {})
        target = tuning.setdefault(section, {}) if section else tuning
        value = {
            "mode": "feedforward",
            "iterations": 7,
            "feedback.sb_db": [[1.0, 8.0], [100.0, 9.0]],
            "feedback.window": ["scan"],
            "feedback.f_band_hz": [2.0, 4000.0],
            "feedback.parameters": ["kp", "fd_hz"],
            "feedback.constrained": False,
            "feedback.max_inner": 12,
            "feedback.notch_frequencies": True,
            "feedforward.regressor": "exact",
            "feedforward.window": ["scan"],
            "feedforward.direction": "steepest",
            "feedforward.parameters": ["ff_acc", "ff_vel", "ff_jerk", "ff_snap"],
            "ripple.window": ["scan"],
            "first_experiment_id": 9,
            "feedforward_before": 1,
            "feedforward_after": 1,
            "autotune.trust_radius0": 0.2,
            "autotune.trust_radius_max": 0.5,
            "autotune.trust_radius_min": 0.005,
            "autotune.notch_ratio_max": 1.2,
            "autotune.tune_notches": False,
            "autotune.tune_dampings": False,
            "autotune.tune_lowpass": False,
            "autotune.feedforward_before": 2,
            "autotune.feedforward_after": 3,
            "autotune.feedforward_regressor": "paper",
            "placement.n_averages": 40,
            "placement.shaped_filters": 1,
            "placement.min_peak_db": 3.0,
            "placement.min_width_bins": 4,
            "placement.max_notches": 2,
            "placement.welch_fit": False,
            "placement.for_disturbance": False,
        }.get(f.name, 0.25)
        target[key] = value
        sc = parse_scenario(d)
        obj = sc.campaign
        for part in f.path:
            obj = getattr(obj, part)
        plain = obj.plain() if hasattr(obj, "plain") else obj
        assert plain == (tuple(value) if isinstance(value, list) and f.name != "feedback.sb_db" else value), f.name
        assert f.name in sc.campaign_keys

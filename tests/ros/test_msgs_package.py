"""The ift_ros_msgs interface package, as built and installed by scripts/build_msgs into the venv prefix."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from ift_ros_msgs import msg, srv  # a missing build should fail loudly here

from ift_ros import ros_env

pytestmark = pytest.mark.ros

SPEC = Path(__file__).resolve().parents[2] / "msgs_spec" / "ift_ros_msgs"

D = "double"
SD = "sequence<double>"
TIME = "builtin_interfaces/Time"

# The fields of one experiment, in order: RunExperiment's request (then call_id), ExperimentRequest's (then u_aux_from).
EXPERIMENT_FIELDS: dict[str, str] = {
    "experiment_id": "uint64",
    "kind": "string",
    "u_aux_m": SD,
    "duration_s": D,
    "reference": "boolean",
    "controller_version": "uint64",
    "signals": "sequence<string>",
    "excitation_rms_m": D,
    "excitation_f_max_hz": D,
    "trajectory": "ift_ros_msgs/Trajectory",
}

# Field name -> ROS 2 type, in declaration order, as rosidl reports them (get_fields_and_field_types).
MSG_FIELDS: dict[str, dict[str, str]] = {
    "ExperimentRequest": {**EXPERIMENT_FIELDS, "u_aux_from": "int32"},
    "CampaignInfo": {
        "stamp": TIME,
        "campaign_id": "string",
        "mode": "string",
        "settings_yaml": "string",
        "trajectory_yaml": "string",
        "initial": "ift_ros_msgs/ControllerParams",
        "first_experiment_id": "uint64",
        "bag_path": "string",
    },
    "Notch": {"fz_hz": D, "zeta_z": D, "fp_hz": D, "zeta_p": D},
    "Trajectory": {
        "type": "string",
        "scan_velocity_m_s": D,
        "a_max_m_s2": D,
        "j_max_m_s3": D,
        "scan_time_s": D,
        "lead_time_s": D,
        "dwell_time_s": D,
        "settle_time_s": D,
        "s_max_m_s4": D,
    },
    "ControllerParams": {
        "kp": D,
        "fd_hz": D,
        "fi_hz": D,
        "lp_f_hz": D,
        "lp_zeta": D,
        "notches": "sequence<ift_ros_msgs/Notch>",
        "ff_acc": D,
        "ff_vel": D,
        "ff_snap": D,
        "ff_jerk": D,
        "ripple_enabled": "boolean",
        "ripple_kc": D,
        "ripple_w0_rad_per_m": D,
        "ripple_a": SD,
        "ripple_b": SD,
        "ripple_gamma0": D,
        "ripple_gamma1": D,
    },
    "ControllerRealisation": {
        "stamp": TIME,
        "ts_s": D,
        "discretisation": "string",
        "n_sections": "uint32",
        "sos": SD,
        "params": "ift_ros_msgs/ControllerParams",
        "version": "uint64",
    },
    "Trace": {
        "stamp": TIME,
        "experiment_id": "uint64",
        "kind": "string",
        "ts_s": D,
        "t_s": SD,
        "r_m": SD,
        "y_m": SD,
        "e_m": SD,
        "u_aux_m": SD,
        "u_fb_n": SD,
        "u_ff_n": SD,
        "force_n": SD,
        "v_m": SD,
        "noise_m": SD,
        "controller_version": "uint64",
        "status": "string",
        "message": "string",
    },
    "TelemetryBatch": {
        "stamp": TIME,
        "experiment_id": "uint64",
        "first_index": "uint64",
        "ts_s": D,
        "r_m": SD,
        "y_m": SD,
        "e_m": SD,
        "force_n": SD,
    },
    "Frf": {
        "stamp": TIME,
        "experiment_id": "uint64",
        "method": "string",
        "quantity": "string",
        "f_hz": SD,
        "re": SD,
        "im": SD,
        "coherence": SD,
        "noise_f_hz": SD,
        "noise_psd": SD,
    },
    "IterationRecord": {
        "iteration": "uint32",
        "parameter_names": "sequence<string>",
        "parameters": SD,
        "parameters_next": SD,
        "cost": D,
        "cost_e": D,
        "g_db": D,
        "g_next_db": D,
        "gamma": D,
        "inner_iterations": "uint32",
        "accepted": "boolean",
        "note": "string",
        "experiment_ids": "sequence<uint64>",
    },
    "TuningProgress": {
        "stamp": TIME,
        "campaign_id": "string",
        "mode": "string",
        "iteration": "uint32",
        "iterations_total": "uint32",
        "record": "ift_ros_msgs/IterationRecord",
        "state": "string",
        "message": "string",
        "bag_path": "string",
    },
    "SensitivityCheck": {
        "stamp": TIME,
        "campaign_id": "string",
        "iteration": "uint32",
        "applied": "boolean",
        "verdict": "string",
        "max_s_db": D,
        "g_db": D,
        "f_hz": "sequence<double>",
        "s_db": "sequence<double>",
        "bound_db": "sequence<double>",
    },
    "LoopSample": {"experiment_id": "uint64", "index": "uint64", "e_m": D, "r_m": D},
    "ControlSample": {"experiment_id": "uint64", "index": "uint64", "u_fb_n": D},
}

# Service -> (request fields, response fields).
SRV_FIELDS: dict[str, tuple[dict[str, str], dict[str, str]]] = {
    "Tune": (
        {
            "mode": "string",
            "iterations": "uint32",
            "sb_db": D,
            "sb_curve_f_hz": SD,
            "sb_curve_db": SD,
            "epsilon_db": D,
            "alpha_m2": D,
            "gamma0": D,
            "constrained": "int8",
            "feedback_parameters": "sequence<string>",
            "frf_margin_db": D,
            "feedforward_parameters": "sequence<string>",
            "initial_parameters": SD,
        },
        {
            "success": "boolean",
            "message": "string",
            "campaign_id": "string",
            "parameter_names": "sequence<string>",
            "final_parameters": SD,
            "notch_gain": "string",
            "history": "sequence<ift_ros_msgs/IterationRecord>",
            "final_cost_e": D,
            "settings_yaml": "string",
            "bag_path": "string",
            "bag_messages": "uint64",
        },
    ),
    "RunExperiment": (
        {**EXPERIMENT_FIELDS, "call_id": "string"},
        {
            "success": "boolean",
            "message": "string",
            "pending": "boolean",
            "trace": "ift_ros_msgs/Trace",
            "wall_time_s": D,
            "real_time_factor": D,
            "published_topics": "sequence<string>",
            "published_counts": "sequence<uint64>",
        },
    ),
    "RunExperiments": (
        {"experiments": "sequence<ift_ros_msgs/ExperimentRequest>", "call_id": "string"},
        {
            "success": "boolean",
            "message": "string",
            "pending": "boolean",
            "traces": "sequence<ift_ros_msgs/Trace>",
            "wall_time_s": SD,
            "published_topics": "sequence<string>",
            "published_counts": "sequence<uint64>",
        },
    ),
    "RunIftTriple": (
        {
            "first_experiment_id": "uint64",
            "controller_version": "uint64",
            "signals": "sequence<string>",
            "call_id": "string",
        },
        {
            "success": "boolean",
            "message": "string",
            "pending": "boolean",
            "trace_i": "ift_ros_msgs/Trace",
            "trace_ii": "ift_ros_msgs/Trace",
            "trace_iii": "ift_ros_msgs/Trace",
            "published_topics": "sequence<string>",
            "published_counts": "sequence<uint64>",
        },
    ),
    "IdentifyFrf": (
        {
            "experiment_id": "uint64",
            "duration_s": D,
            "amplitude_m": D,
            "controller_version": "uint64",
            "call_id": "string",
        },
        {
            "success": "boolean",
            "message": "string",
            "pending": "boolean",
            "frf": "ift_ros_msgs/Frf",
            "published_topics": "sequence<string>",
            "published_counts": "sequence<uint64>",
        },
    ),
    "ResetStage": ({}, {"success": "boolean", "message": "string"}),
    "StartBag": (
        {
            "name": "string",
            "path": "string",
            "owner": "string",
            "expect_topics": "sequence<string>",
            "expect_nodes": "sequence<string>",
            "call_id": "string",
        },
        {
            "success": "boolean",
            "message": "string",
            "pending": "boolean",
            "bag_path": "string",
            "unmatched": "sequence<string>",
        },
    ),
    "StopBag": (
        {"expect_topics": "sequence<string>", "expect_counts": "sequence<uint64>", "call_id": "string"},
        {
            "success": "boolean",
            "message": "string",
            "pending": "boolean",
            "bag_path": "string",
            "topics": "sequence<string>",
            "message_counts": "sequence<uint64>",
            "total_messages": "uint64",
            "dropped": "uint64",
            "complete": "boolean",
        },
    ),
}

# Defaults of message fields that have one in the .msg.
MSG_DEFAULTS: dict[str, dict[str, Any]] = {
    "ExperimentRequest": {"kind": "nominal", "reference": True, "u_aux_from": -1}
}


def test_a_batch_experiment_is_a_run_experiment_request_plus_its_u_aux_source() -> None:
    """ExperimentRequest (RunExperiments) has RunExperiment's request fields, types and defaults, in its order."""
    one = srv.RunExperiment.Request.get_fields_and_field_types()
    item = msg.ExperimentRequest.get_fields_and_field_types()
    assert list(item) == [f for f in one if f != "call_id"] + ["u_aux_from"]
    assert all(item[f] == one[f] for f in item if f in one)
    a, b = msg.ExperimentRequest(), srv.RunExperiment.Request()
    assert all(_as_list(getattr(a, f)) == _as_list(getattr(b, f)) for f in item if f in one)


# Defaults of request fields that have one in the .srv.
SRV_DEFAULTS: dict[str, dict[str, Any]] = {
    "Tune": {  # every setting unset: the tuner's (the scenario's) holds
        "mode": "",
        "iterations": 0,
        "sb_db": -1.0,
        "sb_curve_f_hz": [],
        "sb_curve_db": [],
        "epsilon_db": -1.0,
        "alpha_m2": -1.0,
        "gamma0": -1.0,
        "constrained": -1,
        "feedback_parameters": [],
        "frf_margin_db": -1.0,
        "feedforward_parameters": [],
        "initial_parameters": [],
    },
    "RunExperiment": {
        "experiment_id": 0,
        "kind": "nominal",
        "u_aux_m": [],
        "duration_s": 0.0,
        "reference": True,
        "controller_version": 0,
        "signals": [],
        "excitation_rms_m": 0.0,
        "excitation_f_max_hz": 0.0,
        "call_id": "",
    },
    "RunIftTriple": {"first_experiment_id": 0, "controller_version": 0, "signals": [], "call_id": ""},
    "IdentifyFrf": {"experiment_id": 0, "duration_s": 0.0, "amplitude_m": 0.0, "controller_version": 0, "call_id": ""},
}


def _spec_names(kind: str) -> set[str]:
    return {p.stem for p in (SPEC / kind).glob(f"*.{kind}")}


def _as_list(value: Any) -> Any:
    return list(value) if not isinstance(value, str | bytes) and hasattr(value, "__len__") else value


# --- (1) types, fields and defaults ---------------------------------------------------------------


def test_every_spec_file_is_tested_and_importable() -> None:
    assert _spec_names("msg") == set(MSG_FIELDS)
    assert _spec_names("srv") == set(SRV_FIELDS)
    for name in MSG_FIELDS:
        assert hasattr(msg, name), name
    for name in SRV_FIELDS:
        assert hasattr(srv, name), name


def test_the_campaign_action_is_the_tune_service_with_feedback() -> None:
    """``ift_ros_msgs/action/Tune``: the goal is the Tune request (fields, order, defaults), the result the Tune
    response plus ``state``, the feedback one TuningProgress."""
    from ift_ros_msgs import action

    assert _spec_names("action") == {"Tune"}
    goal, result, feedback = action.Tune.Goal, action.Tune.Result, action.Tune.Feedback
    assert goal.get_fields_and_field_types() == srv.Tune.Request.get_fields_and_field_types()
    g, r = goal(), srv.Tune.Request()
    assert {k: _as_list(getattr(g, k)) for k in SRV_DEFAULTS["Tune"]} == {
        k: _as_list(getattr(r, k)) for k in SRV_DEFAULTS["Tune"]
    }
    want = {"state": "string", **srv.Tune.Response.get_fields_and_field_types()}
    assert dict(result.get_fields_and_field_types()) == want
    assert feedback.get_fields_and_field_types() == {"progress": "ift_ros_msgs/TuningProgress"}


@pytest.mark.parametrize("name", sorted(MSG_FIELDS))
def test_message_fields(name: str) -> None:
    cls = getattr(msg, name)
    fields = cls.get_fields_and_field_types()
    assert list(fields.items()) == list(MSG_FIELDS[name].items())
    instance = cls()
    declared = MSG_DEFAULTS.get(name, {})
    for field, ros_type in fields.items():  # rosidl's zero defaults, unless the .msg declares one
        value = getattr(instance, field)
        if field in declared:
            assert value == declared[field], field
        elif ros_type.startswith("sequence<"):
            assert len(value) == 0, field
        elif ros_type == D:
            assert value == 0.0, field
        elif ros_type in ("uint32", "uint64"):
            assert value == 0, field
        elif ros_type == "string":
            assert value == "", field
        elif ros_type == "boolean":
            assert value is False, field


@pytest.mark.parametrize("name", sorted(SRV_FIELDS))
def test_service_fields_and_defaults(name: str) -> None:
    cls = getattr(srv, name)
    want_req, want_resp = SRV_FIELDS[name]
    assert list(cls.Request.get_fields_and_field_types().items()) == list(want_req.items())
    assert list(cls.Response.get_fields_and_field_types().items()) == list(want_resp.items())
    request = cls.Request()
    for field, default in SRV_DEFAULTS.get(name, {}).items():
        assert _as_list(getattr(request, field)) == default, field
    assert cls.Response().success is False


def test_a_default_tune_request_names_no_setting() -> None:
    """Every field of a default Tune request says "unset", so the tuner's settings (the scenario's) hold."""
    from ift_ros.core.tune.ift import SensitivityBound
    from ift_ros.ros.settings import request_overrides

    assert request_overrides(srv.Tune.Request()) == {}
    named = request_overrides(srv.Tune.Request(sb_db=8.0, constrained=0, iterations=3))
    assert named == {"feedback.sb_db": SensitivityBound(8.0), "feedback.constrained": False, "iterations": 3}


def test_nested_and_array_fields_accept_values() -> None:
    params = msg.ControllerParams(kp=1e6, notches=[msg.Notch(fz_hz=500.0, zeta_z=0.01, fp_hz=500.0, zeta_p=0.3)])
    realisation = msg.ControllerRealisation(n_sections=1, sos=[0.5, 0.1, 0.2, 1.0, -0.3, 0.1], params=params)
    assert realisation.params.notches[0].fz_hz == 500.0
    assert list(realisation.sos) == [0.5, 0.1, 0.2, 1.0, -0.3, 0.1]
    trace = msg.Trace(y_m=np.linspace(0.0, 1.0, 5))  # numpy arrays are accepted for float64[]
    assert list(trace.y_m) == [0.0, 0.25, 0.5, 0.75, 1.0]


# --- (2) installed definitions and the ament index ------------------------------------------------


def test_definitions_installed_in_share() -> None:
    from ament_index_python.packages import get_package_prefix, get_package_share_directory

    assert Path(get_package_prefix("ift_ros_msgs")) == Path(sys.prefix)
    assert get_package_prefix("ift_ros_msgs") == get_package_prefix("std_msgs")
    share = Path(get_package_share_directory("ift_ros_msgs"))
    assert (share / "package.xml").is_file()
    for kind in ("msg", "srv", "action"):
        installed = {p.stem for p in (share / kind).glob(f"*.{kind}")}
        assert installed == _spec_names(kind)
        for name in installed:
            assert (share / kind / f"{name}.{kind}").read_text() == (SPEC / kind / f"{name}.{kind}").read_text()


def test_ament_index_lists_package_and_interfaces() -> None:
    from ament_index_python import get_resource, get_resources

    assert "ift_ros_msgs" in get_resources("packages")
    assert "ift_ros_msgs" in get_resources("rosidl_interfaces")
    content, prefix = get_resource("rosidl_interfaces", "ift_ros_msgs")
    assert Path(prefix) == Path(sys.prefix)
    listed = set(content.splitlines())
    for kind in ("msg", "srv", "action"):
        for name in _spec_names(kind):
            assert f"{kind}/{name}.{kind}" in listed


def test_typesupport_libraries_on_the_bootstrap_library_path() -> None:
    lib_dir = os.path.join(sys.prefix, "lib")
    assert lib_dir in os.environ.get("LD_LIBRARY_PATH", "").split(os.pathsep)
    for ts in (
        "rosidl_typesupport_c",
        "rosidl_typesupport_fastrtps_c",
        "rosidl_typesupport_introspection_c",
        "rosidl_generator_py",
    ):
        assert os.path.isfile(os.path.join(lib_dir, f"libift_ros_msgs__{ts}.so")), ts


@pytest.mark.parametrize("inherit", [True, False], ids=["inherited-env", "clean-env"])
def test_fresh_interpreter_uses_the_types(inherit: bool) -> None:
    """A node started as a subprocess finds the libraries, with this env or with none of the ROS variables."""
    if inherit:
        env = ros_env.child_env()
    else:
        env = {
            k: v
            for k, v in os.environ.items()
            if k not in ("LD_LIBRARY_PATH", "_ROS_WHEELS_BOOTSTRAP_COMPLETE", "AMENT_PREFIX_PATH")
        }
    code = (
        "from rclpy.serialization import serialize_message, deserialize_message\n"
        "from ift_ros_msgs.msg import Trace\n"
        "t = deserialize_message(serialize_message(Trace(y_m=[1.5, 2.5])), Trace)\n"
        "print(list(t.y_m))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[1.5, 2.5]"


# --- (3) serialization ----------------------------------------------------------------------------


def _big_trace(n: int = 1000) -> Any:
    rng = np.random.default_rng(1)
    arrays = {f: rng.standard_normal(n) * 1e-6 for f, t in MSG_FIELDS["Trace"].items() if t == SD}
    arrays["t_s"] = np.arange(n) * 1e-4  # type: ignore[assignment]
    trace = msg.Trace(
        experiment_id=2**63 + 5,
        kind="nominal",
        ts_s=1e-4,
        controller_version=7,
        status="ok",
        message="µ-stage ✓",
        **arrays,
    )
    trace.stamp.sec = 12
    trace.stamp.nanosec = 345
    return trace, arrays


def test_trace_serialization_round_trip() -> None:
    from rclpy.serialization import deserialize_message, serialize_message

    trace, arrays = _big_trace()
    data = serialize_message(trace)
    assert len(data) > 8 * 1000 * len(arrays)
    back = deserialize_message(data, msg.Trace)
    for field, values in arrays.items():
        got = np.asarray(getattr(back, field), dtype=np.float64)
        assert got.shape == (1000,)
        assert np.array_equal(got, values), field  # bit-identical
    assert back == trace
    assert back.experiment_id == 2**63 + 5
    assert back.message == "µ-stage ✓"
    assert (back.stamp.sec, back.stamp.nanosec) == (12, 345)


def test_nested_service_types_round_trip() -> None:
    from rclpy.serialization import deserialize_message, serialize_message

    record = msg.IterationRecord(
        iteration=3,
        parameter_names=["kp", "fd_hz"],
        parameters=[1e6, 80.0],
        cost=1e-12,
        accepted=True,
        note="step",
    )
    response = srv.Tune.Response(success=True, campaign_id="c1", history=[record, record])
    back = deserialize_message(serialize_message(response), srv.Tune.Response)
    assert back == response
    assert list(back.history[1].parameter_names) == ["kp", "fd_hz"]


# --- (4) over DDS ---------------------------------------------------------------------------------


def _spin_until(executor: Any, done: Any, timeout_s: float, step: Any = None) -> bool:
    deadline = time.monotonic() + timeout_s
    while not done():
        if time.monotonic() > deadline:
            return False
        if step is not None:
            step()
        executor.spin_once(timeout_sec=0.05)
    return True


def test_publish_subscribe_trace(ros_context: Any) -> None:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    pub_node = rclpy.create_node("trace_pub", context=ros_context)
    sub_node = rclpy.create_node("trace_sub", context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    try:
        received: list[Any] = []
        sub_node.create_subscription(msg.Trace, "ift_test/trace", received.append, qos)
        publisher = pub_node.create_publisher(msg.Trace, "ift_test/trace", qos)
        executor.add_node(pub_node)
        executor.add_node(sub_node)
        assert _spin_until(executor, lambda: publisher.get_subscription_count() > 0, 10.0), "no match"
        trace, arrays = _big_trace()
        last = [0.0]

        def publish_now_and_then() -> None:
            if time.monotonic() - last[0] > 0.5:
                publisher.publish(trace)
                last[0] = time.monotonic()

        assert _spin_until(executor, lambda: bool(received), 10.0, publish_now_and_then), "nothing received"
        got = received[0]
        assert got == trace
        assert np.array_equal(np.asarray(got.y_m), arrays["y_m"])
    finally:
        executor.shutdown(timeout_sec=1.0)
        pub_node.destroy_node()
        sub_node.destroy_node()


def test_tune_service_call(ros_context: Any) -> None:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    server_node = rclpy.create_node("tune_server", context=ros_context)
    client_node = rclpy.create_node("tune_client", context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    requests: list[Any] = []

    def handle(request: Any, response: Any) -> Any:
        requests.append(request)
        response.success = True
        response.message = f"{request.mode} x{request.iterations}"
        response.campaign_id = "campaign-1"
        response.parameter_names = ["kp", "fd_hz"]
        response.final_parameters = [2.0 * p for p in request.initial_parameters]
        response.history = [msg.IterationRecord(iteration=i, cost=1.0 / (i + 1)) for i in range(request.iterations)]
        return response

    try:
        server_node.create_service(srv.Tune, "ift_test/tune", handle)
        client = client_node.create_client(srv.Tune, "ift_test/tune")
        executor.add_node(server_node)
        executor.add_node(client_node)
        assert _spin_until(executor, client.service_is_ready, 10.0), "service not discovered"
        request = srv.Tune.Request(mode="feedforward", iterations=3, initial_parameters=[1.0, 80.0])
        future = client.call_async(request)
        executor.spin_until_future_complete(future, timeout_sec=10.0)
        assert future.done(), "no response"
        response = future.result()
        assert response.success is True
        assert response.message == "feedforward x3"
        assert list(response.final_parameters) == [2.0, 160.0]
        assert [r.iteration for r in response.history] == [0, 1, 2]
        assert requests[0].sb_db == -1.0 and requests[0].constrained == -1  # "unset" travelled
        client_node.destroy_client(client)
    finally:
        executor.shutdown(timeout_sec=1.0)
        server_node.destroy_node()
        client_node.destroy_node()

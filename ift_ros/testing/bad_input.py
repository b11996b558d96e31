"""Bad input to every service and every parameter of the graph, as tables of cases with what the refusal must say.

``tests/ros/test_bad_input.py`` sends every case to an in-process graph and checks the refusal and that nothing
changed; ``docgen/faults_table.py`` sends them too and writes the answers and their times to docs/faults.md.
A service case is ``(id, service type, service name, request fields, texts of the message)``; a parameter case
``(id, node, {name: value}, texts of the reason)``.
"""

from __future__ import annotations

import math
from typing import Any

from ift_ros_msgs.srv import IdentifyFrf, RunExperiment, RunIftTriple, StartBag, StopBag, Tune

from ift_ros.ros.tools.client import tune_request

NAN, INF = math.nan, math.inf
N = 5251  # samples of the wafer-stage trajectory (0.525 s at 10 kHz)

# -- services -----------------------------------------------------------------------------------------------------
FRF_RANGE = "[2.1001, 60] s"
SERVICE_CASES: list[tuple[str, Any, str, dict[str, Any], tuple[str, ...]]] = [
    # /tuner/tune
    ("tune/mode-unknown", Tune, "tuner/tune", {"mode": "chaos"}, ("mode=", "feedback")),
    ("tune/iterations-201", Tune, "tuner/tune", {"iterations": 201}, ("iterations=201", "[1, 200]")),
    ("tune/iterations-1e9", Tune, "tuner/tune", {"iterations": 10**9}, ("iterations=1000000000", "[1, 200]")),
    ("tune/sb-zero", Tune, "tuner/tune", {"sb_db": 0.0}, ("sb_db=0.0", "> 0 dB")),
    ("tune/sb-negative", Tune, "tuner/tune", {"sb_db": -3.0}, ("sb_db=-3.0", "> 0 dB")),
    ("tune/sb-nan", Tune, "tuner/tune", {"sb_db": NAN}, ("sb_db=nan", "finite")),
    ("tune/sb-inf", Tune, "tuner/tune", {"sb_db": INF}, ("sb_db=inf", "finite")),
    ("tune/epsilon-negative", Tune, "tuner/tune", {"epsilon_db": -2.0}, ("epsilon_db=-2.0", "[0, 20]")),
    ("tune/epsilon-nan", Tune, "tuner/tune", {"epsilon_db": NAN}, ("epsilon_db=nan", "[0, 20]")),
    ("tune/alpha-zero", Tune, "tuner/tune", {"alpha_m2": 0.0}, ("alpha_m2=0.0", "(0, 1]")),
    ("tune/alpha-nan", Tune, "tuner/tune", {"alpha_m2": NAN}, ("alpha_m2=nan", "(0, 1]")),
    ("tune/gamma0-negative", Tune, "tuner/tune", {"gamma0": -2.0}, ("gamma0=-2.0", "(0, 1]")),
    ("tune/gamma0-inf", Tune, "tuner/tune", {"gamma0": INF}, ("gamma0=inf", "(0, 1]")),
    (
        "tune/feedforward-parameters-unknown",
        Tune,
        "tuner/tune",
        {"feedforward_parameters": ["ff_jolt"]},
        ("feedforward_parameters", "unknown parameter 'ff_jolt'"),
    ),
    (
        "tune/feedback-parameters-in-a-feedforward-request",
        Tune,
        "tuner/tune",
        {"mode": "feedforward", "feedback_parameters": ["notch9.zeta_z"]},
        ("feedback_parameters=['notch9.zeta_z']", "does not apply to mode feedforward"),
    ),
    (
        "tune/gamma0-in-an-autotune-request",
        Tune,
        "tuner/tune",
        {"mode": "autotune", "gamma0": 0.5},
        ("gamma0=0.5", "does not apply to mode autotune"),
    ),
    (
        "tune/ff-snap-on-a-third-order-reference",
        Tune,
        "tuner/tune",
        {"mode": "feedforward", "feedforward_parameters": ["ff_acc", "ff_vel", "ff_snap"]},
        ("feedforward_parameters", "ff_snap needs a fourth-order tuning reference"),
    ),
    (
        "tune/initial-wrong-length",
        Tune,
        "tuner/tune",
        {"initial_parameters": [1e7, 80.0]},
        ("initial_parameters", "needs 3 values"),
    ),
    (
        "tune/initial-negative-gain",
        Tune,
        "tuner/tune",
        {"initial_parameters": [-1e7, 80.0, 20.0]},
        ("initial_parameters", "kp=-10000000.0", "(0, 1e+12)"),
    ),
    (
        "tune/initial-zero-gain",
        Tune,
        "tuner/tune",
        {"initial_parameters": [0.0, 80.0, 20.0]},
        ("initial_parameters", "kp=0.0", "(0, 1e+12)"),
    ),
    (
        "tune/initial-nan",
        Tune,
        "tuner/tune",
        {"initial_parameters": [NAN, 80.0, 20.0]},
        ("initial_parameters", "kp=nan", "(0, 1e+12)"),
    ),
    (
        "tune/initial-inf",
        Tune,
        "tuner/tune",
        {"initial_parameters": [1e7, INF, 20.0]},
        ("initial_parameters", "fd_hz=inf", "[1e-06, 5000)"),
    ),
    (
        "tune/feedforward-initial-wrong-length",
        Tune,
        "tuner/tune",
        {"mode": "feedforward", "initial_parameters": [1.0]},
        ("initial_parameters", "2 values"),
    ),
    ("tune/ripple-not-configured", Tune, "tuner/tune", {"mode": "ripple"}, ("mode='ripple'", "ripple_enabled")),
    (
        "tune/unconstrained-while-gate-checks-bound",
        Tune,
        "tuner/tune",
        {"constrained": False},
        ("constrained=False", "safety.check_bound"),
    ),
    ("tune/bound-looser-than-gate", Tune, "tuner/tune", {"sb_db": 12.0}, ("sb_db=12.0", "<= 10 dB")),
    # /stage/run_experiment
    ("stage/u-aux-wrong-length", RunExperiment, "stage/run_experiment", {"u_aux_m": [1.0, 2.0]}, ("u_aux_m", "5251")),
    ("stage/u-aux-nan", RunExperiment, "stage/run_experiment", {"u_aux_m": [NAN] * N}, ("u_aux_m", "finite")),
    ("stage/duration-nan", RunExperiment, "stage/run_experiment", {"duration_s": NAN}, ("duration_s=nan", "[0, 60]")),
    ("stage/duration-inf", RunExperiment, "stage/run_experiment", {"duration_s": INF}, ("duration_s=inf", "[0, 60]")),
    (
        "stage/duration-negative",
        RunExperiment,
        "stage/run_experiment",
        {"duration_s": -1.0},
        ("duration_s=-1.0", "[0, 60]"),
    ),
    (
        "stage/duration-1e9",
        RunExperiment,
        "stage/run_experiment",
        {"duration_s": 1e9},
        ("duration_s=1000000000.0", "[0, 60]"),
    ),
    ("stage/kind-empty", RunExperiment, "stage/run_experiment", {"kind": ""}, ("kind=''", "1..64 characters")),
    ("stage/signals-unknown", RunExperiment, "stage/run_experiment", {"signals": ["y_m", "x"]}, ("signals", "'x'")),
    ("stage/kind-too-long", RunExperiment, "stage/run_experiment", {"kind": "x" * 65}, ("kind=", "1..64 characters")),
    (
        "stage/controller-version-never-published",
        RunExperiment,
        "stage/run_experiment",
        {"controller_version": 999},
        ("controller realisation 999", "within 0.5 s"),
    ),
    # /orchestrator/*
    (
        "orchestrator/run-u-aux-wrong-length",
        RunExperiment,
        "orchestrator/run_experiment",
        {"u_aux_m": [1.0]},
        ("u_aux_m", "5251 samples"),
    ),
    (
        "orchestrator/run-duration-nan",
        RunExperiment,
        "orchestrator/run_experiment",
        {"duration_s": NAN},
        ("duration_s=nan", "[0, 60]"),
    ),
    (
        "orchestrator/triple-controller-version-never-published",
        RunIftTriple,
        "orchestrator/run_ift_triple",
        {"controller_version": 999},
        ("controller realisation 999",),
    ),
    (
        "orchestrator/triple-id-overflow",
        RunIftTriple,
        "orchestrator/run_ift_triple",
        {"first_experiment_id": 2**64 - 1},
        ("first_experiment_id=18446744073709551615", "<= 18446744073709551613"),
    ),
    ("frf/duration-nan", IdentifyFrf, "orchestrator/identify_frf", {"duration_s": NAN}, ("duration_s=nan", FRF_RANGE)),
    ("frf/duration-inf", IdentifyFrf, "orchestrator/identify_frf", {"duration_s": INF}, ("duration_s=inf", FRF_RANGE)),
    (
        "frf/duration-negative",
        IdentifyFrf,
        "orchestrator/identify_frf",
        {"duration_s": -1.0},
        ("duration_s=-1.0", FRF_RANGE),
    ),
    (
        "frf/duration-too-short",
        IdentifyFrf,
        "orchestrator/identify_frf",
        {"duration_s": 0.5},
        ("duration_s=0.5", FRF_RANGE, "2 Hz resolution"),
    ),
    (
        "frf/duration-1e9",
        IdentifyFrf,
        "orchestrator/identify_frf",
        {"duration_s": 1e9},
        ("duration_s=1000000000.0", FRF_RANGE),
    ),
    (
        "frf/amplitude-nan",
        IdentifyFrf,
        "orchestrator/identify_frf",
        {"amplitude_m": NAN},
        ("amplitude_m=nan", "(0, 1e-05] m"),
    ),
    (
        "frf/amplitude-negative",
        IdentifyFrf,
        "orchestrator/identify_frf",
        {"amplitude_m": -1e-6},
        ("amplitude_m=-1e-06", "(0, 1e-05] m"),
    ),
    (
        "frf/amplitude-inf",
        IdentifyFrf,
        "orchestrator/identify_frf",
        {"amplitude_m": INF},
        ("amplitude_m=inf", "(0, 1e-05] m"),
    ),
    (
        "frf/amplitude-1m",
        IdentifyFrf,
        "orchestrator/identify_frf",
        {"amplitude_m": 1.0},
        ("amplitude_m=1.0", "(0, 1e-05] m"),
    ),
    # /recorder/*: names are confined to bags_dir; an explicit path must be absolute
    ("bag/name-traversal", StartBag, "/recorder/start", {"name": "../escape"}, ("name='../escape'", "no path")),
    ("bag/name-separator", StartBag, "/recorder/start", {"name": "a/b"}, ("name='a/b'", "no path")),
    ("bag/name-absolute", StartBag, "/recorder/start", {"name": "/tmp/evil"}, ("name='/tmp/evil'", "no path")),
    ("bag/name-dots-only", StartBag, "/recorder/start", {"name": ".."}, ("name='..'", "no path")),
    ("bag/name-existing", StartBag, "/recorder/start", {"name": "taken"}, ("taken exists and is not empty",)),
    ("bag/path-relative", StartBag, "/recorder/start", {"path": "rel/dir"}, ("path='rel/dir'", "must be absolute")),
    ("bag/stop-when-idle", StopBag, "/recorder/stop", {}, ("no bag is being recorded",)),
    (
        "bag/stop-expect-lengths",
        StopBag,
        "/recorder/stop",
        {"expect_topics": ["/stage/trace", "/stage/telemetry"], "expect_counts": [3]},
        ("expect_counts=1", "one count per expect_topics entry (2)"),
    ),
    (
        "bag/stop-expect-relative-topic",
        StopBag,
        "/recorder/stop",
        {"expect_topics": ["stage/trace"], "expect_counts": [1]},
        ("expect_topics='stage/trace'", "absolute topic names"),
    ),
]


def request(srv: Any, fields: dict[str, Any]) -> Any:
    """The request of service type ``srv`` with ``fields`` set (a tune request through :func:`tune_request`)."""
    if srv is Tune:
        return tune_request(**fields)
    req = srv.Request()
    for k, v in fields.items():
        setattr(req, k, v)
    return req


# -- parameters ---------------------------------------------------------------------------------------------------
E_LIMIT, F_LIMIT = "interlocks.following_error_limit_m", "interlocks.force_limit_n"
PARAM_CASES: list[tuple[str, str, dict[str, Any], tuple[str, ...]]] = [
    ("controller/kp-nan", "controller", {"kp": NAN}, ("kp out of range", "Max: 1000000000000.0")),
    ("controller/kp-inf", "controller", {"kp": INF}, ("kp out of range",)),
    ("controller/kp-negative", "controller", {"kp": -1.0}, ("kp out of range", "Min: 0.0")),
    ("controller/kp-zero", "controller", {"kp": 0.0}, ("kp=0.0", "(0, 1e+12) N/m")),
    ("controller/kp-string", "controller", {"kp": "fast"}, ("Wrong parameter type", "DOUBLE")),
    ("controller/fd-zero", "controller", {"fd_hz": 0.0}, ("fd_hz out of range", "Min: 1e-06")),
    ("controller/fd-above-nyquist", "controller", {"fd_hz": 6000.0}, ("fd_hz out of range", "Max: 5000.0")),
    ("controller/fi-nan", "controller", {"fi_hz": NAN}, ("fi_hz out of range",)),
    ("controller/lp-zeta-zero", "controller", {"lp_zeta": 0.0}, ("lp_zeta=0.0", "(0, 10)")),
    ("controller/lp-f-nyquist", "controller", {"lp_f_hz": 5000.0}, ("lp_f_hz=5000.0", "(0, 5000) Hz")),
    ("controller/ff-vel-nan", "controller", {"ff_vel": NAN}, ("ff_vel out of range",)),
    ("controller/ff-snap-nan", "controller", {"ff_snap": NAN}, ("ff_snap out of range",)),
    ("controller/ff-jerk-nan", "controller", {"ff_jerk": NAN}, ("ff_jerk out of range",)),
    ("controller/ff-acc-inf", "controller", {"ff_acc": INF}, ("ff_acc out of range",)),
    ("controller/ff-acc-huge", "controller", {"ff_acc": 1e10}, ("ff_acc out of range", "Max: 1000000000.0")),
    (
        "controller/notch-lengths",
        "controller",
        {"notch_fz_hz": [1100.0, 500.0]},
        ("notch_zeta_z", "one entry per notch"),
    ),
    ("controller/notch-zeta-nan", "controller", {"notch_zeta_p": [NAN]}, ("notch1.zeta_p=nan", "finite")),
    (
        "controller/ripple-lengths",
        "controller",
        {"ripple_enabled": True, "ripple_a": [0.1], "ripple_b": []},
        ("ripple_b",),
    ),
    ("controller/scenario-read-only", "controller", {"scenario": "mass_damper"}, ("read-only", "scenario")),
    (
        "controller/unstable-on-the-frf",
        "controller",
        {"kp": 5e7},
        ("safety gate", "unstable on the measured FRF", "modulus margin", "g = "),
    ),
    (
        "controller/beyond-the-bound",
        "controller",
        {"kp": 1.4e7},
        ("safety gate", "g = 7.3", "> epsilon = 0.5 dB"),
    ),
    ("controller/gate-sb-zero", "controller", {"safety.sb_db": 0.0}, ("safety.sb_db=0.0", "(0, 60] dB")),
    ("controller/campaign-id-not-a-string", "controller", {"campaign.id": 5}, ("Wrong parameter type", "STRING")),
    ("controller/campaign-owner-not-a-string", "controller", {"campaign.owner": 5}, ("Wrong parameter type", "STRING")),
    (
        "controller/state-file-read-only",
        "controller",
        {"state_file": "/tmp/elsewhere.json"},
        ("read-only", "state_file"),
    ),
    ("controller/resume-read-only", "controller", {"resume": True}, ("read-only", "resume")),
    # the declared range is also the descriptor's, which rclpy enforces before the node's own check
    ("controller/gate-sb-nan", "controller", {"safety.sb_db": NAN}, ("safety.sb_db out of range", "Max: 60.0")),
    (
        "controller/gate-epsilon-negative",
        "controller",
        {"safety.epsilon_db": -0.1},
        ("safety.epsilon_db out of range", "Min: 0.0, Max: 20.0"),
    ),
    ("tuner/tuning-mode", "tuner", {"tuning.mode": "chaos"}, ("tuning.mode", "must be one of")),
    ("tuner/tuning-epsilon", "tuner", {"tuning.feedback.epsilon_db": 30.0}, ("out of range", "Max: 20.0")),
    ("tuner/tuning-iterations", "tuner", {"tuning.iterations": 0}, ("out of range", "Min: 1")),
    (
        "tuner/tuning-curve-lengths",
        "tuner",
        {"tuning.feedback.sb_curve_f_hz": [10.0, 100.0]},
        ("tuning.feedback.sb_curve_db", "one value per frequency"),
    ),
    (
        "tuner/tuning-both-bounds",
        "tuner",
        {"tuning.feedback.sb_curve_f_hz": [10.0, 100.0], "tuning.feedback.sb_curve_db": [6.0, 9.0]},
        ("tuning.feedback.sb_db", "not both"),
    ),
    (
        "tuner/tuning-parameters",
        "tuner",
        {"tuning.feedback.parameters": ["kp", "kp"]},
        ("feedback_parameters", "named twice"),
    ),
    (
        "tuner/tuning-autotune-trust-region",
        "tuner",
        {"tuning.autotune.trust_radius0": 0.9},
        ("trust_radius0", "must lie in [trust_radius_min, trust_radius_max]"),
    ),
    (
        "controller/campaign-bound-without-a-claim",
        "controller",
        {"campaign.sb_db": 12.0},
        ("campaign.sb_db", "set by /tuner with campaign.id"),
    ),
    ("stage/loop-mode-unknown", "stage", {"loop_mode": "async"}, ("loop_mode='async'", "embedded")),
    ("stage/rtf-negative", "stage", {"real_time_factor": -1.0}, ("real_time_factor out of range", "Min: 0.0")),
    ("stage/rtf-nan", "stage", {"real_time_factor": NAN}, ("real_time_factor out of range",)),
    ("stage/telemetry-batch-zero", "stage", {"telemetry_batch": 0}, ("telemetry_batch out of range", "Min: 1")),
    ("stage/controller-timeout-negative", "stage", {"controller_timeout_s": -1.0}, ("controller_timeout_s out of",)),
    ("stage/lockstep-timeout-zero", "stage", {"lockstep_timeout_s": 0.0}, ("lockstep_timeout_s out of range",)),
    ("stage/max-duration-zero", "stage", {"max_duration_s": 0.0}, ("max_duration_s out of range",)),
    ("stage/e-limit-raised", "stage", {E_LIMIT: 1.0}, (E_LIMIT, "(0, 0.001]", "never raised")),
    ("stage/e-limit-zero", "stage", {E_LIMIT: 0.0}, (E_LIMIT, "(0, 0.001]")),
    ("stage/e-limit-nan", "stage", {E_LIMIT: NAN}, (E_LIMIT, "(0, 0.001]")),
    ("stage/f-limit-raised", "stage", {F_LIMIT: 1e9}, (F_LIMIT, "(0, 20000]")),
    ("stage/f-limit-negative", "stage", {F_LIMIT: -5.0}, (F_LIMIT, "(0, 20000]")),
    ("stage/scenario-read-only", "stage", {"scenario": "mass_damper"}, ("read-only", "scenario")),
    ("stage/contract_version-read-only", "stage", {"contract_version": "2.0"}, ("read-only", "contract_version")),
    ("orchestrator/timeout-zero", "orchestrator", {"timeout_s": 0.0}, ("timeout_s out of range", "Min: 0.1")),
    ("orchestrator/timeout-nan", "orchestrator", {"timeout_s": NAN}, ("timeout_s out of range",)),
    ("orchestrator/frf-duration-zero", "orchestrator", {"max_frf_duration_s": 0.0}, ("max_frf_duration_s out",)),
    ("orchestrator/frf-amplitude-huge", "orchestrator", {"max_frf_amplitude_m": 10.0}, ("max_frf_amplitude_m out",)),
    ("tuner/timeout-zero", "tuner", {"timeout_s": 0.0}, ("timeout_s out of range", "Min: 0.1")),
    ("tuner/restart-wait-negative", "tuner", {"peer_restart_wait_s": -1.0}, ("peer_restart_wait_s out of range",)),
    ("orchestrator/restart-wait-nan", "orchestrator", {"peer_restart_wait_s": NAN}, ("peer_restart_wait_s out of",)),
    ("tuner/apply-timeout-negative", "tuner", {"apply_timeout_s": -1.0}, ("apply_timeout_s out of range",)),
    ("tuner/recorder-timeout-nan", "tuner", {"recorder_timeout_s": NAN}, ("recorder_timeout_s out of range",)),
    ("tuner/first-id-read-only", "tuner", {"first_experiment_id": 5}, ("read-only", "first_experiment_id")),
    ("recorder/compression-unknown", "recorder", {"compression": "rar"}, ("compression='rar'", "zstd")),
    ("recorder/flush-negative", "recorder", {"flush_interval_s": -1.0}, ("flush_interval_s out of range", "Min: 0.0")),
    ("recorder/match-timeout-inf", "recorder", {"match_timeout_s": math.inf}, ("match_timeout_s out of", "600.0")),
    ("recorder/queue-size", "recorder", {"queue_size": 5}, ("read-only", "queue_size")),
    ("recorder/bags-dir", "recorder", {"bags_dir": "/"}, ("read-only", "bags_dir")),
]


def parameter(name: str, value: Any) -> Any:
    """The rclpy parameter ``name`` = ``value``; an empty list is a double array (rclpy would infer bytes)."""
    from rclpy.parameter import Parameter

    if isinstance(value, list) and not value:  # rclpy would infer a byte array
        return Parameter(name, Parameter.Type.DOUBLE_ARRAY, [])
    return Parameter(name, value=value)

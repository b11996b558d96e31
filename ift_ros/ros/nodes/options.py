"""Each node's own parameters, declared once: one options class per node.

A field is a :func:`~ift_ros.core.declare.setting` (its unit, range or choices, default and description; ``read_only``
when the node reads it at start-up only), and its name is the ROS parameter's. A node declares its parameters from
its class with :func:`ift_ros.ros.runtime.options.declare_options` and reads typed fields of the options in force. A
field without a default has one the node computes at start-up (a path, the namespace's topics, the scenario's), given
to ``declare_options``. The campaign settings (``tuning.*``), the controller's parameters (``kp``, ``safety.*``,
``campaign.*``) and the stage's ``interlocks.*`` are declared by their core classes (docs/settings.md).

Nothing here imports rclpy.
"""

from __future__ import annotations

from dataclasses import dataclass

from ift_ros.core.declare import check_declared, setting
from ift_ros.ros.contract import CONTRACT_VERSION, VERSION_PARAMETER
from ift_ros.ros.view import TELEMETRY_HZ

COMPRESSIONS = ("zstd", "lz4", "none")
"""The bag writer's chunk compressions."""
LOOP_MODES = ("embedded", "lockstep")
"""Where the stage's loop computes its feedback: here, compiled, or in the controller node every sample over DDS."""

SCENARIO = "scenario file or shipped name"


@dataclass(frozen=True, kw_only=True)
class _Options:
    def __post_init__(self) -> None:
        check_declared(self)


@dataclass(frozen=True, kw_only=True)
class RecorderOptions(_Options):
    """The ``/recorder``'s parameters."""

    bags_dir: str = setting(
        description="where bags go (a bag's name is a plain name under it); launch.py --bags-dir sets it, "
        "StartBag.path records elsewhere",
        read_only=True,
    )
    compression: str = setting("zstd", description="chunk compression of the next bag", choices=COMPRESSIONS)
    discovery_period_s: float = setting(
        0.2, description="how often the graph is searched for new topics", unit="s", lo=0.001, hi=60.0, read_only=True
    )
    flush_interval_s: float = setting(
        0.5, description="how often the writer flushes the bag to disk", unit="s", lo=0.0, hi=600.0
    )
    queue_size: int = setting(
        10000,
        description="messages waiting for the writer at most (more are dropped and counted)",
        lo=1,
        hi=10_000_000,
        read_only=True,
    )
    exclude: tuple[str, ...] = setting(
        description="topics not recorded (default: /rosout, the graph's diagnostics and ~/alive heartbeats)"
    )
    quiet_s: float = setting(
        0.3,
        description="stopping: the bag closes once no message came for this long",
        unit="s",
        lo=0.0,
        hi=600.0,
    )
    quiet_timeout_s: float = setting(
        5.0, description="stopping: how long it waits for the graph to go quiet at most", unit="s", lo=0.0, hi=600.0
    )
    match_timeout_s: float = setting(
        3.0,
        description="starting: how long a bag waits for its subscriptions to match at most",
        unit="s",
        lo=0.0,
        hi=600.0,
    )


@dataclass(frozen=True, kw_only=True)
class ViewerOptions(_Options):
    """The ``viewer``'s parameters, all read at start-up."""

    host: str = setting("127.0.0.1", description="the address the server listens on", read_only=True)
    port: int = setting(8765, description="the server's TCP port (0: any free one)", lo=0, hi=65535, read_only=True)
    telemetry_hz: float = setting(
        TELEMETRY_HZ,
        description="/stage/telemetry messages shown per second at most",
        unit="Hz",
        lo=0.0,
        lo_open=True,
        hi=1000.0,
        read_only=True,
    )
    queue_size: int = setting(
        1000,
        description="messages waiting for the server at most (more are dropped and counted)",
        lo=1,
        hi=1_000_000,
        read_only=True,
    )
    backlog: int = setting(
        1024,
        description="messages the server keeps per client (a stalled client's oldest are dropped)",
        lo=1,
        hi=1_000_000,
        read_only=True,
    )


@dataclass(frozen=True, kw_only=True)
class StageOptions(_Options):
    """The ``/stage``'s parameters (its ``interlocks.*`` are the scenario's
    :class:`~ift_ros.core.emulate.simulate.Interlocks`, tightened only)."""

    scenario: str = setting("wafer_stage", description=SCENARIO, read_only=True)
    contract_version: str = setting(
        CONTRACT_VERSION,
        description="the stage contract version this stage speaks (docs/stage-contract.md)",
        read_only=True,
    )
    autostart: bool = setting(
        True,
        description="configure and activate at start (false: stay unconfigured for a manager)",
        read_only=True,
    )
    loop_mode: str = setting("embedded", description="where the loop's feedback is computed", choices=LOOP_MODES)
    real_time_factor: float = setting(
        0.0, description="0 = as fast as possible; 1 = the loop paced to the wall clock", lo=0.0, hi=1000.0
    )
    telemetry_batch: int = setting(1000, description="samples per /stage/telemetry message", lo=1, hi=1_000_000)
    controller_timeout_s: float = setting(
        10.0,
        description="how long an experiment waits for the controller realisation it needs",
        unit="s",
        lo=0.0,
        hi=3600.0,
    )
    lockstep_timeout_s: float = setting(
        5.0,
        description="lockstep: how long one sample waits for the controller's answer",
        unit="s",
        lo=0.001,
        hi=3600.0,
    )
    max_duration_s: float = setting(
        60.0,
        description="longest experiment a request may ask for (a 60 s trace is ~50 MB)",
        unit="s",
        lo=0.001,
        hi=3600.0,
    )


assert VERSION_PARAMETER == "contract_version"  # StageOptions' field is the parameter the contract names


@dataclass(frozen=True, kw_only=True)
class ControllerOptions(_Options):
    """The ``/controller``'s own parameters (its controller, ``safety.*`` and ``campaign.*`` ones are the core's
    declarations, :mod:`ift_ros.ros.params`)."""

    scenario: str = setting("wafer_stage", description=f"{SCENARIO} (initial controller, ts_s)", read_only=True)
    state_file: str = setting(
        "",
        description="where every accepted set and its version are kept ('' = nowhere); launch.py gives one next to "
        "the bags",
        read_only=True,
    )
    resume: bool = setting(
        False, description="start with the set and version kept in state_file, not the scenario's", read_only=True
    )


@dataclass(frozen=True, kw_only=True)
class OrchestratorOptions(_Options):
    """The ``/orchestrator``'s parameters but the FRF requests' limits (:class:`FrfRequestLimits`)."""

    scenario: str = setting("wafer_stage", description=f"{SCENARIO} (FRF experiment settings)", read_only=True)
    timeout_s: float = setting(
        120.0,
        description="how long one stage experiment may take before it counts as failed",
        unit="s",
        lo=0.1,
        hi=86400.0,
    )


@dataclass(frozen=True, kw_only=True)
class FrfRequestLimits(_Options):
    """The ``/orchestrator``'s limits on what an FRF request may ask for; their defaults are the scenario's."""

    max_frf_duration_s: float = setting(
        description="longest FRF experiment a request may ask for (default: the scenario's, at least 60 s)",
        unit="s",
        lo=1.0,
        hi=3600.0,
    )
    max_frf_amplitude_m: float = setting(
        description="largest FRF excitation RMS a request may ask for (default 10x the scenario's)",
        unit="m",
        lo=1e-12,
        hi=1.0,
    )


@dataclass(frozen=True, kw_only=True)
class TunerOptions(_Options):
    """The ``/tuner``'s own parameters (its ``tuning.*`` ones are the campaign settings of
    :mod:`ift_ros.ros.settings`)."""

    scenario: str = setting(
        "wafer_stage",
        description=f"{SCENARIO} (trajectory, controller structure, tuning settings)",
        read_only=True,
    )
    timeout_s: float = setting(120.0, description="bound of one experiment or FRF call", unit="s", lo=0.1, hi=86400.0)
    apply_timeout_s: float = setting(
        10.0,
        description="bound of one parameter set on /controller plus the wait for its realisation",
        unit="s",
        lo=0.1,
        hi=3600.0,
    )
    first_experiment_id: int = setting(
        -1,
        description="id of the first campaign's first experiment; -1 = the scenario's",
        lo=-1,
        hi=2**62,
        read_only=True,
    )
    record: bool = setting(True, description="record every campaign into a bag through /recorder (when it runs)")
    recorder_timeout_s: float = setting(
        10.0, description="bound of a /recorder/start or /recorder/stop call", unit="s", lo=0.1, hi=600.0
    )


NODE_OPTIONS = (
    RecorderOptions,
    ViewerOptions,
    StageOptions,
    ControllerOptions,
    OrchestratorOptions,
    FrfRequestLimits,
    TunerOptions,
)
"""Every node's options class."""

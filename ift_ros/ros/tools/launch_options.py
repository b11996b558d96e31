"""What a launcher is asked to start (:class:`LaunchOptions`), and those options checked before anything starts
(:func:`check_options`)."""

from __future__ import annotations

from dataclasses import dataclass, field

from ift_ros.ros.names import normalize_namespace
from ift_ros.ros.tools.discovery import DISCOVERY_RANGES
from ift_ros.ros.tools.graph_nodes import NODES, RECORDER
from ift_ros.ros.tools.supervisor import DEAF_AFTER_S, PROBE_PERIOD_S


@dataclass
class LaunchOptions:
    """What to start.

    Attributes
    ----------
    scenario : str
        Scenario file or shipped name.
    loop_mode : {"embedded", "lockstep"}
    domain_id : int
        ``ROS_DOMAIN_ID`` of the graph, 0..101 (0..232 with care).
    single_process : bool
        All four nodes in one process (``python -m ift_ros.ros.nodes.graph``).
    discovery : str
        ``ROS_AUTOMATIC_DISCOVERY_RANGE``: ``LOCALHOST`` (default), ``SUBNET``, ``OFF``, ``SYSTEM_DEFAULT``.
    real_time_factor : float
        The stage's initial ``real_time_factor``.
    ready_timeout_s, stop_timeout_s : float
        Bounds of the start-up and of each stop stage, s.
    ros_args : list of str
        Extra ``-p name:=value`` parameters for every node.
    record : bool
        Start the ``/recorder`` (every campaign is recorded into a bag); in single-process mode it joins the graph.
    bags_dir : str
        Where the recorder puts bags ("" = the repository's ``bags/``).
    static_peers : str
        ``ROS_STATIC_PEERS`` for the nodes (``;``-separated hosts), given on purpose; "" keeps the environment's,
        except with ``LOCALHOST`` discovery, where an inherited one is dropped.
    params_files : tuple of str
        ROS 2 parameter files (``/controller:`` or ``/**:`` with ``ros__parameters:``) every node reads
        (``--params-file``), checked first by :func:`~ift_ros.ros.tools.params_file.check_params_file`.
    restart : tuple of str
        Children restarted when they die on their own (names from :data:`~ift_ros.ros.tools.graph_nodes.NODES`,
        ``recorder``, or ``graph``).
    max_restarts : int
        Restarts per child before the launcher gives up on it.
    namespace : str
        Start the graph under this namespace (``/NS/stage`` ... ``/NS/recorder``, every topic and service under
        it; see :mod:`ift_ros.ros.names`); "" = none, as always.
    nodes : tuple of str
        Start only these nodes (from :data:`~ift_ros.ros.tools.graph_nodes.NODES` and ``recorder``; empty = all):
        each host of a graph spread over several starts its part. The others it needs
        (:data:`~ift_ros.ros.tools.graph_nodes.NEEDS`) are its peers, named while missing.
    probe_period_s : float
        How often the supervisor probes each node, s (0: no supervision); see
        :data:`~ift_ros.ros.tools.supervisor.PROBE_PERIOD_S`.
    deaf_after_s : float
        A node that beats, is not busy and answered no probe for this long is deaf, and restarted if it is in
        ``restart``, s; see :data:`~ift_ros.ros.tools.supervisor.DEAF_AFTER_S`.
    view_port : int or None
        Start the live view (Foxglove WebSocket server) on this port (0: any free one); None: no view. A view that
        cannot start (its port taken) fails the start; its death later is logged and ends nothing.
    view_host : str
        The address the view listens on: loopback unless given on purpose.
    interface : str
        Bind DDS to this interface only (a tunnel's, e.g. ``wg0``), with ``static_peers`` the tunnel peers'
        addresses (:mod:`ift_ros.ros.interface_profile`); "" = not bound. Checked before anything starts: an absent
        interface, or a peer reached through another one, is refused.
    """

    scenario: str = "wafer_stage"
    loop_mode: str = "embedded"
    domain_id: int = 0
    single_process: bool = False
    discovery: str = "LOCALHOST"
    real_time_factor: float = 0.0
    ready_timeout_s: float = 60.0
    stop_timeout_s: float = 5.0
    ros_args: list[str] = field(default_factory=list)
    record: bool = True
    bags_dir: str = ""
    static_peers: str = ""
    params_files: tuple[str, ...] = ()
    restart: tuple[str, ...] = (RECORDER,)
    max_restarts: int = 3
    namespace: str = ""
    nodes: tuple[str, ...] = ()
    probe_period_s: float = PROBE_PERIOD_S
    deaf_after_s: float = DEAF_AFTER_S
    interface: str = ""
    view_port: int | None = None
    view_host: str = "127.0.0.1"


def check_options(options: LaunchOptions) -> None:
    """Refuse options no graph can be started with, naming the option (the interface is checked where DDS is bound
    to it: :class:`~ift_ros.ros.tools.launcher.Launcher`).

    Raises
    ------
    ValueError
        For the first option out of its range or at odds with another (a bad namespace: ``InvalidParameterError``, a
        ``ValueError`` too).
    """
    if options.loop_mode not in ("embedded", "lockstep"):
        raise ValueError(f"loop_mode {options.loop_mode!r}: must be 'embedded' or 'lockstep'")
    if options.discovery.upper() not in DISCOVERY_RANGES:
        raise ValueError(f"discovery {options.discovery!r}: must be one of {DISCOVERY_RANGES}")
    if not 0 <= options.domain_id <= 232:
        raise ValueError(f"domain_id {options.domain_id}: must be in 0..232")
    unknown = [n for n in options.restart if n not in (*NODES, RECORDER, "graph")]
    if unknown:
        raise ValueError(f"restart {unknown}: must be among {(*NODES, RECORDER, 'graph')}")
    if options.max_restarts < 0:
        raise ValueError(f"max_restarts {options.max_restarts}: must be >= 0")
    normalize_namespace(options.namespace)  # raises InvalidParameterError, a ValueError
    bad = [n for n in options.nodes if n not in (*NODES, RECORDER)]
    if bad:
        raise ValueError(f"nodes {bad}: must be among {(*NODES, RECORDER)}")
    if len(set(options.nodes)) != len(options.nodes):
        raise ValueError(f"nodes {list(options.nodes)}: each node once")
    if options.nodes and options.single_process:
        raise ValueError("nodes: a chosen subset runs as processes; single_process starts the whole graph")
    if RECORDER in options.nodes and not options.record:
        raise ValueError("nodes: recorder chosen, but record is off (--no-record)")
    if options.probe_period_s < 0.0 or (options.probe_period_s and options.deaf_after_s <= options.probe_period_s):
        raise ValueError(
            f"probe_period_s {options.probe_period_s:g}, deaf_after_s {options.deaf_after_s:g}: need "
            "probe_period_s >= 0 (0: no supervision) and deaf_after_s > probe_period_s"
        )
    if options.view_port is not None and not 0 <= options.view_port <= 65535:
        raise ValueError(f"view_port {options.view_port}: must be a TCP port, 0..65535 (0: any free one)")
    if not options.view_host.strip():
        raise ValueError("view_host: must name an address to listen on (default 127.0.0.1)")

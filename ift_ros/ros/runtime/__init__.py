"""The runtime every node shares: how a node spins and serves, how a worker calls another node and waits for the
answer, how peers' liveness is known, and the QoS profiles.

* :mod:`.qos`: the topics' QoS profiles.
* :mod:`.serve`: service callbacks in the executor thread (:func:`guarded`) or in a worker (:func:`threaded`).
* :mod:`.calls`: :class:`Caller`, calls whose answers the waiting thread takes itself (one at a
  time, or several pending); with :mod:`.peer_watch` (whether the called peer is there, or died), :mod:`.sends`
  (the requests on the way, :class:`PendingCall`, and their repeats) and :mod:`.hidden_node` (the hidden node a
  caller spins; :class:`ServoThread`).
* :mod:`.liveness`: heartbeats (:func:`announce_alive`) and :class:`Peer`.
* :mod:`.process`: a node process's entry point (:func:`run_nodes`).
* :mod:`.parameters`: bounded parameters and ``peer_restart_wait_s``.
* :mod:`.options`: a node's own parameters declared from its options class (:func:`~.options.declare_options`).
* :mod:`.log`: log lines without rclpy's per-line caller inspection.
* :mod:`.diagnostics`: every node's health on ``diagnostics`` (:class:`Diagnostics`).
"""

from ift_ros.ros.runtime.calls import PEER_POLL_S, Caller
from ift_ros.ros.runtime.diagnostics import DIAGNOSTICS_TOPIC, Diagnostics, Health
from ift_ros.ros.runtime.hidden_node import ServoThread
from ift_ros.ros.runtime.liveness import (
    ALIVE_PERIOD_S,
    ALIVE_SETTLE_S,
    ALIVE_TIMEOUT_S,
    ALIVE_TOPIC,
    INSTANCE,
    Peer,
    announce_alive,
)
from ift_ros.ros.runtime.log import FastLog
from ift_ros.ros.runtime.parameters import PEER_RESTART_WAIT, declare_bounded, declare_restart_wait, declare_typed
from ift_ros.ros.runtime.process import (
    PARENT_PID_ENV,
    bound_exit,
    cancel_bound_exit,
    dump_stacks_on_signal,
    run_nodes,
    start_parent_watchdog,
)
from ift_ros.ros.runtime.qos import ALIVE, LATCHED, LOCKSTEP, STREAM, TELEMETRY, TRACES
from ift_ros.ros.runtime.sends import PendingCall
from ift_ros.ros.runtime.serve import CallMemo, guarded, now_stamp, offload, stepped, threaded

__all__ = [
    "ALIVE",
    "ALIVE_PERIOD_S",
    "ALIVE_SETTLE_S",
    "ALIVE_TIMEOUT_S",
    "ALIVE_TOPIC",
    "DIAGNOSTICS_TOPIC",
    "INSTANCE",
    "LATCHED",
    "LOCKSTEP",
    "PARENT_PID_ENV",
    "PEER_POLL_S",
    "PEER_RESTART_WAIT",
    "STREAM",
    "TELEMETRY",
    "TRACES",
    "CallMemo",
    "Caller",
    "Diagnostics",
    "FastLog",
    "Health",
    "Peer",
    "PendingCall",
    "ServoThread",
    "announce_alive",
    "bound_exit",
    "cancel_bound_exit",
    "declare_bounded",
    "declare_restart_wait",
    "declare_typed",
    "dump_stacks_on_signal",
    "guarded",
    "now_stamp",
    "offload",
    "run_nodes",
    "start_parent_watchdog",
    "stepped",
    "threaded",
]

"""The QoS profiles of the graph's topics, one name per use."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

LATCHED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
"""Latched: a late subscriber gets the last message (controller params and realisation, the FRF)."""

STREAM = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""Progress, and what other nodes publish now and then."""

TRACES = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""``/stage/trace``: a campaign publishes a trace per experiment, three within milliseconds for an IFT triple, each
0.5 MB (the FRF's 16 MB). With the writer keeping 10, a reliable reader that fell behind lost the oldest before
their repair reached it: across two emulated hosts (UDP over a veth, no shared memory) the recorder missed 5 of a
campaign's 32 traces, on one host 1 of 32 at load 5 on 2 cores (``benchmarks/bench_hosts.py``). 100 covers three
campaigns' traces; the history grows only as far as it is filled."""

TELEMETRY = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""Telemetry batches: a whole experiment's batches can leave at once (real_time_factor 0), so the writer keeps
enough history (1000 x ~32 kB) for a slower reliable reader, such as the recorder, to catch up without a loss."""

DISPLAY = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)
"""A display's reading of telemetry (the live view shows 20 batches a second of thousands): best effort, so that the
stage's writer neither waits for its acknowledgements nor repairs what it missed; a reliable writer serves it."""

LOCKSTEP = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=16,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""The per-sample exchange of lockstep mode (one sample in flight; retransmitted on a lost reply)."""

ALIVE = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)
"""``~/alive``: heartbeats, best effort (a lost one is made up by the next)."""

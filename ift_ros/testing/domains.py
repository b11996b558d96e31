"""DDS domains for test processes and the graphs they start, each taken under a machine-wide lock.

Every test process has a domain of its own (its in-process contexts, :func:`own_domain_id`) and takes a fresh one
for each graph it starts (:func:`fresh_domain_id`). A domain is taken under an ``flock`` on
``<tmp>/ift_ros_test_domain_<N>.lock``, held until the process exits, so that concurrent test processes (pytest-xdist
workers, a second pytest, ``docgen/faults_table.py``) never share one.

Which domains a process may use comes from the environment:

``IFT_ROS_TEST_DOMAINS`` (``LO-HI``, inclusive)
    Every domain of this process, its own and its graphs', is taken from this range (:data:`POOL_ENV`). Unset:
    its own from 100..199 and its graphs' from 1..99.
``IFT_ROS_TEST_DOMAIN_ID``
    The process's own domain, if its lock is free (:data:`OWN_ENV`); otherwise (another xdist worker holds it) the
    next free one of the range.
"""

from __future__ import annotations

import fcntl
import os
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path

POOL_ENV = "IFT_ROS_TEST_DOMAINS"
"""``LO-HI``: the only domains the test processes of a run may use (own and graphs')."""
OWN_ENV = "IFT_ROS_TEST_DOMAIN_ID"
"""The domain a test process prefers for its own contexts."""
OWN_DOMAINS = range(100, 200)
"""The processes' own domains without :data:`POOL_ENV`: away from the default domain 0 of interactive use."""
GRAPH_DOMAINS = range(1, 100)
"""The graphs' domains without :data:`POOL_ENV`: disjoint from :data:`OWN_DOMAINS`."""
HELD_ENV = "IFT_ROS_TEST_HELD_MAX"
"""How many graph domains one process takes before it takes them again (default: :func:`held_max`'s share)."""
SPARE = 3
LISTEN_S = 0.5
"""How long a domain not handed out yet is listened to before it counts as free, s."""
LISTEN_AGAIN_S = 2.0
"""The same for a domain handed out before, s: a graph of this process may still run on it (a module's fixture),
and discovery on a loaded machine can take longer than :data:`LISTEN_S`."""
"""Domains of a worker's share left for graphs that stay busy."""
RECENT = 3
"""The graph domains handed out last, never handed out again before others: each may be about to get its graph."""
MAX_DOMAIN_ID = 232
"""The highest domain id whose ports the RTPS port mapping keeps below 65536."""
LOCK_DIR = Path(tempfile.gettempdir())

_held: dict[int, int] = {}  # domain -> the open lock file's descriptor, held until this process exits
_own: list[int] = []  # this process's own domain, once taken (never a graph's)
_handed: list[int] = []  # the graph domains handed out, the most recent last


def parse_pool(text: str) -> range:
    """The range ``LO-HI`` (inclusive) of :data:`POOL_ENV`; ``ValueError`` naming the variable if malformed."""
    lo, sep, hi = text.strip().partition("-")
    try:
        first, last = int(lo), int(hi)
    except ValueError:
        raise ValueError(f"{POOL_ENV}={text!r}: must be LO-HI, two domain ids (e.g. 100-140)") from None
    if not sep or not 0 <= first <= last <= MAX_DOMAIN_ID:
        raise ValueError(f"{POOL_ENV}={text!r}: must be LO-HI with 0 <= LO <= HI <= {MAX_DOMAIN_ID}")
    if last - first < 1:
        raise ValueError(f"{POOL_ENV}={text!r}: needs two domains at least (the process's own and one graph's)")
    return range(first, last + 1)


def pool(env: Mapping[str, str] | None = None) -> range | None:
    """The domains of :data:`POOL_ENV` in ``env`` (default ``os.environ``), or None if unset."""
    text = (os.environ if env is None else env).get(POOL_ENV, "")
    return parse_pool(text) if text.strip() else None


def held_max(env: Mapping[str, str] | None = None) -> int:
    """Graph domains one process takes before it takes its own again (a new one only if they are all busy): its
    share of the pool over pytest-xdist's workers (``PYTEST_XDIST_WORKER_COUNT``), less its own domain and
    :data:`SPARE`, at least 2, so that the processes of a run share the pool instead of the first one taking it whole;
    :data:`HELD_ENV` sets it."""
    env = os.environ if env is None else env
    if env.get(HELD_ENV, "").strip():
        return max(1, int(env[HELD_ENV]))
    workers = max(1, int(env.get("PYTEST_XDIST_WORKER_COUNT", "1") or 1))
    return max(2, len(pool(env) or GRAPH_DOMAINS) // workers - 1 - SPARE)


def own_candidates(pid: int, env: Mapping[str, str] | None = None) -> list[int]:
    """The domains a process ``pid`` tries for its own, in order: :data:`OWN_ENV` first if set (and in the pool),
    then the pool (or :data:`OWN_DOMAINS`) from an offset spread by the pid."""
    env = os.environ if env is None else env
    domains = pool(env) or OWN_DOMAINS
    n = len(domains)
    rest = [domains[(pid + i) % n] for i in range(n)]
    wanted = env.get(OWN_ENV, "").strip()
    if not wanted:
        return rest
    first = int(wanted)
    if pool(env) is not None and first not in domains:
        raise ValueError(f"{OWN_ENV}={first} is outside {POOL_ENV}={env[POOL_ENV]}")
    return [first, *(d for d in rest if d != first)]


def graph_candidates(pid: int, env: Mapping[str, str] | None = None) -> list[int]:
    """The domains a process ``pid`` tries for a graph, in order: the pool (or :data:`GRAPH_DOMAINS`) from an
    offset spread by the pid."""
    domains = pool(env) or GRAPH_DOMAINS
    n = len(domains)
    return [domains[(pid * 37 + i) % n] for i in range(n)]


def lock_domain(domain: int) -> bool:
    """Take the machine-wide lock of ``domain`` for this process (kept until it exits); False if another process
    holds it."""
    if domain in _held:
        return True
    fd = os.open(LOCK_DIR / f"ift_ros_test_domain_{domain}.lock", os.O_CREAT | os.O_RDWR, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        return False
    _held[domain] = fd
    return True


def own_domain_id() -> int:
    """This process's own domain (see the module's docstring), locked the first time and the same after."""
    if not _own:
        for domain in own_candidates(os.getpid()):
            if lock_domain(domain):
                _own.append(domain)
                break
        else:
            raise RuntimeError(f"no free ROS domain for this process in {own_candidates(os.getpid())}")
    return _own[0]


def domain_is_busy(domain: int, listen_s: float = 0.5) -> bool:
    """True if another participant's topics or nodes show on ``domain`` within ``listen_s`` (a graph a killed run
    left behind: processes of live test runs are kept off the domain by its lock). Returns as soon as one shows;
    discovery on localhost takes ~0.1 s, so the full ``listen_s`` is only spent on a free domain."""
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = rclpy.create_node(f"ift_ros_domain_probe_{os.getpid()}", context=ctx)
        own = {"/rosout", "/parameter_events"}
        deadline = time.monotonic() + listen_s
        busy = False
        while time.monotonic() < deadline and not busy:
            busy = any(t not in own for t, _ in node.get_topic_names_and_types()) or any(
                n != node.get_name() for n in node.get_node_names()
            )
            time.sleep(0.01)
        node.destroy_node()
        return busy
    finally:
        rclpy.shutdown(context=ctx)


def fresh_domain_id() -> int:
    """A graph's domain: one this process holds the lock of, on which no node is running, never its own.

    While this process holds fewer than :func:`held_max` graph domains, one it has not used yet is preferred (a
    graph it closed a moment ago may still be leaving its domain); past that, it takes the one it handed out least
    recently again, never one of the last :data:`RECENT` (a test may take several before it starts any graph, so
    that none shows busy yet), and a new one only if all of those are busy (a graph a test left running)."""
    own = _own[0] if _own else None
    recent = _handed[-RECENT:]
    order = {d: i for i, d in enumerate(_handed)}
    again = sorted((d for d in _held if d != own and d not in recent), key=lambda d: order.get(d, -1))
    new = [d for d in graph_candidates(os.getpid()) if d != own and d not in _held]
    held = sum(1 for d in _held if d != own)
    for domain in [*again, *new] if held >= held_max() else [*new, *again]:
        if lock_domain(domain) and not domain_is_busy(domain, LISTEN_AGAIN_S if domain in _handed else LISTEN_S):
            if domain in _handed:
                _handed.remove(domain)
            _handed.append(domain)
            return domain
    raise RuntimeError(f"no free ROS domain for a graph in {graph_candidates(os.getpid())}")


def isolate_process(domain: int) -> int:
    """Set this process's environment as every ROS test process has it, before anything calls ``rclpy.init``:
    ``ROS_DOMAIN_ID`` = ``domain``, discovery on this host only (through the project's loopback profile), no static
    peers, the ament prefix of the venv. Returns ``domain``."""
    from ift_ros.ros_env import ensure_ament_prefix_path, ensure_fastdds_profile

    os.environ["ROS_DOMAIN_ID"] = str(domain)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.pop("ROS_STATIC_PEERS", None)
    ensure_ament_prefix_path()
    ensure_fastdds_profile()  # LOCALHOST through the loopback profile, as every ift-ros process has it
    return domain

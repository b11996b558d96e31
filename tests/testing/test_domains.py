"""DDS domains for test processes: the pool read from the environment, and concurrent processes (as pytest-xdist
workers are) never holding the same domain, each holding its share of graph domains before it takes them again.

The processes here take the domains' locks but start no DDS participant (the busy probe is replaced): what is
checked is the locking, which keeps concurrent processes apart whatever runs on a domain."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from ift_ros.testing.domains import (
    HELD_ENV,
    LISTEN_AGAIN_S,
    LISTEN_S,
    OWN_ENV,
    POOL_ENV,
    held_max,
    own_candidates,
    parse_pool,
)

HELD_MAX = 4
"""The processes here take 4 graph domains before they take them again."""
APART = "200-232"
"""The pool of the processes here: above every domain a run's own processes take (1-199) unless the run is confined
to a pool, so the run's processes, which may hold nearly all of theirs by the time this module runs (each xdist
worker its share, 45 of the 99 graph domains with two), leave it whole. The processes here start no participant: a
domain is only a lock to them, and it needs no place in the run's pool."""


def _pool() -> str:
    """The processes' pool: :data:`APART`, or the run's own pool when that overlaps it (the run holds those)."""
    run = os.environ.get(POOL_ENV)
    return run if run and set(parse_pool(run)) & set(parse_pool(APART)) else APART


TAKE = """
import json, sys
import ift_ros.testing.domains as d
busy = set()
listened = []
def is_busy(domain, listen_s=0.5):
    listened.append([domain, listen_s])
    return domain in busy
d.domain_is_busy = is_busy
own = d.own_domain_id()
graphs = [d.fresh_domain_id() for _ in range(int(sys.argv[1]))]
if len(sys.argv) > 3:  # every graph running but the last one's, not started yet: the next one taken meanwhile
    busy |= set(graphs[:-1])
    graphs += [d.fresh_domain_id() for _ in range(int(sys.argv[3]))]
elif len(sys.argv) > 2:  # every graph left running: each next one needs a new domain
    busy |= set(graphs)
    for _ in range(int(sys.argv[2])):
        graphs.append(d.fresh_domain_id())
        busy.add(graphs[-1])
print(json.dumps({"own": own, "graphs": graphs, "listened": listened}), flush=True)
sys.stdin.read()  # hold the locks until the test has heard every process
"""


def test_a_pool_is_read_and_a_bad_one_refused_by_name() -> None:
    assert parse_pool("100-140") == range(100, 141)
    assert parse_pool(" 7-8 ") == range(7, 9)
    for bad in ("100", "a-b", "140-100", "0-300", "5-5", "-3-4"):
        with pytest.raises(ValueError, match=POOL_ENV):
            parse_pool(bad)


def test_the_own_domain_asked_for_comes_first_and_must_lie_in_the_pool() -> None:
    env = {POOL_ENV: "100-140", OWN_ENV: "120"}
    candidates = own_candidates(4321, env)
    assert candidates[0] == 120 and sorted(candidates) == list(range(100, 141))
    assert sorted(own_candidates(4321, {POOL_ENV: "100-140"})) == list(range(100, 141))
    assert sorted(own_candidates(4321, {})) == list(range(100, 200))  # no pool: the processes' own range
    with pytest.raises(ValueError, match=f"{OWN_ENV}=150 is outside {POOL_ENV}=100-140"):
        own_candidates(4321, {POOL_ENV: "100-140", OWN_ENV: "150"})


def _start(graphs: int, *more: int) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-c", TAKE, str(graphs), *map(str, more)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        env={**os.environ, HELD_ENV: str(HELD_MAX), POOL_ENV: _pool()},
    )


def _heard(proc: subprocess.Popen[str]) -> tuple[int, list[int]]:
    """The process's own domain and its graphs' domains, as it printed them."""
    return _heard_all(proc)[:2]


def _heard_all(proc: subprocess.Popen[str]) -> tuple[int, list[int], list[tuple[int, float]]]:
    """Also every busy probe: (domain, how long it listened)."""
    assert proc.stdout is not None
    line = proc.stdout.readline()
    assert line, f"the process ended without its domains (exit {proc.wait(30.0)})"
    taken = json.loads(line)
    probes = [(int(d), float(s)) for d, s in taken["listened"]]
    return int(taken["own"]), [int(d) for d in taken["graphs"]], probes


def test_concurrent_processes_never_share_a_domain() -> None:
    procs = [_start(3) for _ in range(3)]
    try:
        taken = [_heard(p) for p in procs]
    finally:
        for p in procs:
            p.communicate("", timeout=30.0)
    domains = [d for own, graphs in taken for d in (own, *graphs)]
    assert len(domains) == 12 and len(set(domains)) == 12, taken
    assert set(domains) <= set(parse_pool(_pool())), taken


def test_a_process_holds_at_most_held_max_graph_domains_and_never_its_own_for_a_graph() -> None:
    proc = _start(HELD_MAX + 5)
    try:
        own, graphs = _heard(proc)
    finally:
        proc.communicate("", timeout=30.0)
    assert len(graphs) == HELD_MAX + 5
    assert len(set(graphs)) == HELD_MAX and own not in graphs


def test_a_process_whose_graph_domains_are_all_busy_takes_new_ones() -> None:
    proc = _start(HELD_MAX, 2)
    try:
        own, graphs = _heard(proc)
    finally:
        proc.communicate("", timeout=30.0)
    assert len(graphs) == HELD_MAX + 2 and len(set(graphs)) == HELD_MAX + 2 and own not in graphs


def test_a_domain_just_handed_out_is_not_handed_out_again_before_its_graph_starts() -> None:
    """A test may take two domains before it starts either graph: the first shows free still, yet is not handed
    out again (nor any of the last ``RECENT``), also past ``HELD_MAX`` with every other one busy."""
    proc = _start(HELD_MAX, 0, 1)
    try:
        _, graphs = _heard(proc)
    finally:
        proc.communicate("", timeout=30.0)
    assert len(graphs) == HELD_MAX + 1 and graphs[-1] not in graphs[:-1], graphs


def test_a_process_takes_its_share_of_the_pool_before_it_takes_domains_again() -> None:
    assert held_max({POOL_ENV: "100-140", "PYTEST_XDIST_WORKER_COUNT": "2"}) == 16  # 2 x (16 + own) + 3 + 3 <= 41
    assert held_max({POOL_ENV: "100-140"}) == 37
    assert held_max({}) == 95  # graphs' 1..99, own domains apart
    assert held_max({POOL_ENV: "100-105", "PYTEST_XDIST_WORKER_COUNT": "4"}) == 2
    assert held_max({HELD_ENV: "5", POOL_ENV: "100-140"}) == 5


def test_a_domain_taken_again_is_listened_to_longer() -> None:
    """A graph of this process may still run on a domain it handed out before (a module's fixture): the probe
    listens :data:`LISTEN_AGAIN_S` there, :data:`LISTEN_S` on a domain not handed out yet."""
    proc = _start(HELD_MAX + 2)
    try:
        _, graphs, probes = _heard_all(proc)
    finally:
        proc.communicate("", timeout=30.0)
    assert [s for _, s in probes] == [LISTEN_S] * HELD_MAX + [LISTEN_AGAIN_S] * 2, probes
    assert [d for d, _ in probes] == graphs

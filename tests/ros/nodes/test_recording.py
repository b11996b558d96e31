"""Campaign bags through the graph: every experiment, parameter change and the FRF are in the bag, counts match
what was published, stock readers decode every message, retune reproduces the tuner exactly, replay re-publishes
message for message, and reports render."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from ift_ros_msgs import msg
from rcl_interfaces.msg import ParameterEvent
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ift_ros.bag.reader import scan_bag
from ift_ros.ros.tools.bag_campaign import campaign_record, load_campaign, retune
from ift_ros.ros.tools.client import GraphClient, tune_request
from ift_ros.testing.domains import fresh_domain_id
from ift_ros.testing.graphs import graph_env, launched, wait_until

pytestmark = pytest.mark.ros

LATCHED_TOPICS = {
    "/controller/params": msg.ControllerParams,
    "/controller/realisation": msg.ControllerRealisation,
    "/orchestrator/frf": msg.Frf,
    "/tuner/campaign": msg.CampaignInfo,
}
STREAM_TOPICS = {
    "/stage/trace": msg.Trace,
    "/stage/telemetry": msg.TelemetryBatch,
    "/tuner/progress": msg.TuningProgress,
    "/tuner/sensitivity": msg.SensitivityCheck,
    "/parameter_events": ParameterEvent,
}


def _first_difference(a: list[bytes], b: list[bytes]) -> int | None:
    """Index of the first message that differs between ``a`` and ``b`` (None: equal). Messages are megabytes:
    an assertion on the lists themselves would print them all."""
    for i, (x, y) in enumerate(zip(a, b, strict=False)):
        if x != y:
            return i
    return None if len(a) == len(b) else min(len(a), len(b))


def _qos(latched: bool) -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=1 if latched else 1000,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def _campaign_with_listener(domain_id: int, bags: Path, **req: Any) -> tuple[Any, dict[str, list[bytes]]]:
    """Run one campaign with a raw listener on every recorded topic; returns the response and what it heard."""
    heard: dict[str, list[bytes]] = {t: [] for t in (*LATCHED_TOPICS, *STREAM_TOPICS)}
    with GraphClient(domain_id=domain_id) as c:
        subs = [
            c.node.create_subscription(
                cls,
                topic,
                lambda data, t=topic: heard[t].append(data),  # type: ignore[misc]
                _qos(topic in LATCHED_TOPICS),
                raw=True,
            )
            for topic, cls in (*LATCHED_TOPICS.items(), *STREAM_TOPICS.items())
        ]
        c.spin_until(lambda: all(heard[t] for t in ("/controller/params", "/controller/realisation")), 20.0)
        # every subscription matched to its publishers before the campaign publishes anything on it
        t0 = time.monotonic()
        matched = c.spin_until(lambda: all(s.get_publisher_count() >= 1 for s in subs), 20.0)
        unmatched = [s.topic_name for s in subs if s.get_publisher_count() < 1]
        assert matched, f"no publisher matched in 20 s: {unmatched}"
        print(f"listener matched every topic {time.monotonic() - t0:.3f} s after the latched values arrived")
        resp = c.tune(tune_request(**req), timeout_s=300.0)
        # A loaded machine delivers to this listener late, too: listen until it has heard at least what the bag
        # holds (a bag with more than was heard fails below all the same), then until the graph is quiet.
        if resp.bag_path:
            in_bag = scan_bag(Path(resp.bag_path))
            c.spin_until(lambda: all(len(heard[t]) >= in_bag.count(t) for t in STREAM_TOPICS), 30.0)
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            before = sum(len(v) for v in heard.values())
            c.spin_until(lambda: False, 0.5)
            if sum(len(v) for v in heard.values()) == before:
                break
    return resp, heard


@pytest.fixture(scope="module")
def feedback_bag(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Any, dict[str, list[bytes]]]:
    bags = tmp_path_factory.mktemp("bags")
    domain = fresh_domain_id()
    with launched(domain, "--scenario", "wafer_stage", "--bags-dir", str(bags)) as g:
        resp, heard = _campaign_with_listener(domain, bags, mode="feedback", iterations=2)
        assert resp.success, resp.message
        # the launcher's log names the bag and its counts
        assert wait_until(lambda: "recording into" in g.text and "messages on" in g.text, 10.0), g.text[-2000:]
    return Path(resp.bag_path), resp, heard


def test_the_response_names_the_bag_and_its_counts(feedback_bag: tuple[Path, Any, Any]) -> None:
    bag, resp, _ = feedback_bag
    assert bag.is_dir() and bag.parent.name.startswith("bags") and bag.name == resp.campaign_id
    assert resp.bag_messages == len(scan_bag(bag).messages) > 0
    assert str(bag) in resp.message and "/stage/trace" in resp.message
    assert "incomplete" not in resp.message, resp.message  # the recorder had everything the graph published


def test_bag_holds_every_experiment_parameter_change_and_the_frf(feedback_bag: tuple[Path, Any, Any]) -> None:
    bag, resp, _ = feedback_bag
    rc = load_campaign(bag)
    ids = {int(i) for r in resp.history for i in r.experiment_ids}
    first = rc.settings.first_experiment_id
    assert ids <= set(rc.traces)
    kinds = [rc.traces[i].kind for i in sorted(rc.traces) if i >= first]
    assert kinds == ["frf", *["ift_I", "ift_II", "ift_III"] * 2, "final"]
    assert rc.frf is not None and len(rc.frf.f_hz) > 100
    scan = rc.scan
    applied = [m for m in scan.on("/controller/params")]
    assert len(applied) == 1 + 2  # the controller in force when the bag opened, and one set per iteration
    assert scan.count("/parameter_events") >= 2
    assert all(np.all(np.isfinite(t.y_m)) for t in rc.traces.values())  # every trace: finite data only
    assert rc.final_state == "done" and len(rc.records) == 2


def test_counts_per_topic_match_what_was_published(feedback_bag: tuple[Path, Any, dict[str, list[bytes]]]) -> None:
    bag, _, heard = feedback_bag
    scan = scan_bag(bag)
    for topic, got in heard.items():
        recorded = [m.data for m in scan.on(topic)]
        if topic == "/parameter_events":  # the listener's own context publishes none; compare the controller's
            assert len(recorded) >= 2
            continue
        if topic in LATCHED_TOPICS:
            # the bag starts with the last latched value before the campaign; the listener heard it too
            assert _first_difference(recorded, got[-len(recorded) :]) is None, (
                f"{topic}: bag {len(recorded)}, heard {len(got)}"
            )
        else:
            # compare counts first: a list of multi-MB messages as an assertion diff buries the summary
            assert len(recorded) == len(got), f"{topic}: bag {len(recorded)}, published {len(got)}"
            assert _first_difference(recorded, got) is None, f"{topic}: same count, different bytes or order"


def test_the_sensitivity_of_each_applied_set_is_the_realisations_on_the_frf(
    feedback_bag: tuple[Path, Any, Any],
) -> None:
    """``/tuner/sensitivity``: one message per set the feedback campaign applied, its |S| the one scipy's
    ``sosfreqz`` of the realisation in force gives on the bag's FRF (not the core's response), against S_b."""
    from rclpy.serialization import deserialize_message
    from scipy import signal

    bag, _, _ = feedback_bag
    scan = scan_bag(bag)
    checks = [deserialize_message(m.data, msg.SensitivityCheck) for m in scan.on("/tuner/sensitivity")]
    assert [c.iteration for c in checks] == [1, 2] and all(c.applied and not c.verdict for c in checks)
    frf = deserialize_message(next(iter(scan.on("/orchestrator/frf"))).data, msg.Frf)
    p = np.asarray(frf.re) + 1j * np.asarray(frf.im)
    realised = [deserialize_message(m.data, msg.ControllerRealisation) for m in scan.on("/controller/realisation")]
    for c, r in zip(checks, realised[-2:], strict=True):  # the sets of iterations 1 and 2, in order
        sos = np.asarray(r.sos).reshape(-1, 6)
        _, h = signal.sosfreqz(sos, worN=np.asarray(frf.f_hz), fs=1.0 / r.ts_s)
        want = -20.0 * np.log10(np.abs(1.0 + h * p))
        assert np.asarray(c.f_hz).tolist() == list(frf.f_hz)
        assert np.max(np.abs(np.asarray(c.s_db) - want)) < 1e-9  # dB
        assert np.all(np.asarray(c.bound_db) == 9.5)  # wafer_stage's S_b
        assert c.max_s_db == pytest.approx(float(np.max(want)), abs=1e-9)
        assert c.g_db == pytest.approx(float(np.max(want)) - 9.5, abs=1e-9)


def test_rosbags_decodes_every_message_from_the_bags_own_definitions(feedback_bag: tuple[Path, Any, Any]) -> None:
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    bag, _, _ = feedback_bag
    store = get_typestore(Stores.EMPTY)
    n = 0
    with Reader(bag) as reader:
        types: dict[str, Any] = {}
        for conn in reader.connections:
            for block in conn.msgdef.data.split("=" * 80 + "\n"):
                head, _, body = block.partition("\n")
                name, text = (head[5:], body) if head.startswith("MSG: ") else (conn.msgtype, block)
                types.update(get_types_from_msg(text, name))
        store.register(types)
        for conn, _, raw in reader.messages():
            store.deserialize_cdr(raw, conn.msgtype)
            n += 1
        assert n == reader.message_count > 0
        assert {c.topic for c in reader.connections} >= {*LATCHED_TOPICS, *STREAM_TOPICS} - {"/parameter_events"}


def test_mcap_reader_with_ros2_decoder_decodes_every_message(feedback_bag: tuple[Path, Any, Any]) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    bag, resp, _ = feedback_bag
    with next(bag.glob("*.mcap")).open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        decoded = list(reader.iter_decoded_messages())
        summary = reader.get_summary()
    assert summary is not None and summary.statistics is not None
    assert len(decoded) == summary.statistics.message_count == resp.bag_messages
    assert all(c.compression in ("zstd", "lz4") for c in summary.chunk_indexes)


def test_retune_reproduces_the_recorded_sequence_exactly(feedback_bag: tuple[Path, Any, Any]) -> None:
    bag, resp, _ = feedback_bag
    r = retune(bag)
    assert r.reproduces, r.summary()
    final = np.asarray(resp.final_parameters)
    np.testing.assert_array_equal(r.recomputed_rho[-1], final)


def test_retune_detects_a_doctored_bag(feedback_bag: tuple[Path, Any, Any], tmp_path: Path) -> None:
    """Drop one experiment from a copy of the bag: the audit must fail, not invent a result."""
    from ift_ros.bag.msgdefs import MessageDefinition
    from ift_ros.bag.writer import BagWriter
    from ift_ros.core.recorded import RecordMismatchError

    bag, _, _ = feedback_bag
    scan = scan_bag(bag)
    copy = tmp_path / "doctored"
    w = BagWriter(copy)
    for topic, (msgtype, qos, rihs) in scan.topics.items():
        w.add_topic(topic, msgtype, qos, MessageDefinition(msgtype, scan.schemas[msgtype], rihs))
    skipped = False
    for m in scan.messages:
        if m.topic == "/stage/trace" and not skipped and b"ift_II" in m.data:
            skipped = True
            continue
        w.write(m.topic, m.log_time_ns, m.data)
    w.close()
    with pytest.raises(RecordMismatchError):
        retune(copy)


def test_report_of_a_feedback_bag(feedback_bag: tuple[Path, Any, Any], tmp_path: Path) -> None:
    from ift_ros.report import write_report

    bag, _, _ = feedback_bag
    page = write_report(campaign_record(bag), tmp_path / "report")
    html = page.read_text()
    for fig in ("parameters", "cost", "sensitivity", "error", "frf"):
        assert (tmp_path / "report" / f"{fig}.png").stat().st_size > 10_000
    assert html.count("data:image/png;base64,") == 5 and str(bag) in html


def test_feedforward_bag_retunes_and_reports(tmp_path: Path) -> None:
    from ift_ros.report import write_report

    domain = fresh_domain_id()
    with launched(domain, "--scenario", "mass_damper", "--bags-dir", str(tmp_path)):
        resp, _ = _campaign_with_listener(domain, tmp_path, mode="feedforward", iterations=3)
    assert resp.success, resp.message
    bag = Path(resp.bag_path)
    assert retune(bag).reproduces
    write_report(campaign_record(bag), tmp_path / "report")
    pngs = sorted(p.name for p in (tmp_path / "report").glob("*.png"))
    assert pngs == ["cost.png", "error.png", "parameters.png"]


def _replay_and_listen(bag: Path, topics: tuple[str, ...], want: dict[str, list[bytes]]) -> tuple[Any, ...]:
    """CallMemo ``bag`` on a fresh domain into raw listeners; returns (ok, heard, exit code, output)."""
    domain = fresh_domain_id()
    heard: dict[str, list[bytes]] = {t: [] for t in topics}
    with GraphClient(domain_id=domain) as c:
        for t in topics:
            latched = t == "/controller/params"
            cls = {"/stage/trace": msg.Trace, "/tuner/progress": msg.TuningProgress}.get(t, msg.ControllerParams)
            c.node.create_subscription(cls, t, lambda d, t=t: heard[t].append(d), _qos(latched), raw=True)  # type: ignore[misc]
        cmd = [sys.executable, "-m", "ift_ros.cli", "replay", str(bag), "--rate", "20", "--wait-subscribers", "20"]
        proc = subprocess.Popen(
            [*cmd, "--topics", *topics],
            env=graph_env(domain),
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        try:

            def complete() -> bool:  # a latched topic (depth 1) owes only its last value
                return all(
                    heard[t][-1:] == want[t][-1:] if t == "/controller/params" else len(heard[t]) >= len(want[t])
                    for t in topics
                )

            ok = c.spin_until(complete, 60.0)
        finally:
            out, _ = proc.communicate(timeout=60)
    return ok, heard, proc.returncode, out


def test_replay_republishes_message_for_message(feedback_bag: tuple[Path, Any, Any]) -> None:
    bag, _, _ = feedback_bag
    scan = scan_bag(bag)
    topics = ("/stage/trace", "/tuner/progress", "/controller/params")
    want = {t: [m.data for m in scan.on(t)] for t in topics}
    # one replay: the listeners exist before it starts, it waits for them to match (--wait-subscribers) and for
    # every reliable message to be acknowledged, so a message that does not arrive is a message lost
    ok, heard, code, out = _replay_and_listen(bag, topics, want)
    assert code == 0, out
    assert ok, {t: (len(heard[t]), len(want[t])) for t in topics}
    for t in ("/stage/trace", "/tuner/progress"):
        assert len(heard[t]) == len(want[t]), f"{t}: heard {len(heard[t])}, bag {len(want[t])}"
        assert _first_difference(heard[t], want[t]) is None, f"{t}: same count, different bytes or order"
    assert _first_difference(heard["/controller/params"][-1:], want["/controller/params"][-1:]) is None, "latched"

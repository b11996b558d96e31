"""Bags written from serialized CDR read back with independent readers: rosbags (definitions from the bag
alone) and mcap + its ROS 2 decoder; a writer killed with SIGKILL leaves readable chunks; repair makes it whole."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from ift_ros.bag.reader import scan_bag, typestore_from_bag
from ift_ros.bag.repair import repair_bag
from ift_ros.bag.writer import BagWriter, qos_profile
from ift_ros.errors import BagError
from ift_ros.ros_env import ensure_ament_prefix_path

ensure_ament_prefix_path()
# A missing build fails loudly here (as in tests/ros), never a silent skip: scripts/build_msgs builds the interfaces.
import ift_ros_msgs.msg as msgs  # noqa: E402
import rclpy.serialization as rclpy_serialization  # noqa: E402
from rcl_interfaces.msg import ParameterEvent  # noqa: E402

pytestmark = pytest.mark.ros


# rclpy.serialization.serialize_message sizes its buffer by the rmw's *estimate*, which leaves uninitialised bytes
# after messages with empty sequences (DDS delivers the exact bytes; the recorder records those). The messages here
# fill every sequence so the bytes are exact and strict readers (rosbags checks the length) accept them.
def _trace(i: int, n: int = 2000) -> object:
    t = msgs.Trace()
    t.experiment_id = i
    t.kind = "ift_I"
    t.ts_s = 1e-4
    rng = np.random.default_rng(i)
    for f in ("t_s", "r_m", "y_m", "e_m", "u_aux_m", "u_fb_n", "u_ff_n", "force_n", "v_m", "noise_m"):
        setattr(t, f, rng.standard_normal(n))
    t.status = "ok"
    return t


def _write_bag(path: Path, n_traces: int = 5) -> list[object]:
    sent = []
    with BagWriter(path) as w:
        w.add_topic("/stage/trace", "ift_ros_msgs/msg/Trace", [qos_profile(durability="volatile", depth=50)])
        w.add_topic("/tuner/progress", "ift_ros_msgs/msg/TuningProgress")
        w.add_topic("/parameter_events", "rcl_interfaces/msg/ParameterEvent", [qos_profile(depth=1000)])
        for i in range(n_traces):
            tr = _trace(i)
            sent.append(tr)
            w.write("/stage/trace", 1_000_000_000 + i, rclpy_serialization.serialize_message(tr))
        p = msgs.TuningProgress()
        p.campaign_id = "c1"
        p.record.parameters = [1.0, 2.0, 3.0]
        p.record.parameter_names = ["kp", "fd_hz", "fi_hz"]
        w.write("/tuner/progress", 2_000_000_000, rclpy_serialization.serialize_message(p))
        ev = ParameterEvent()
        ev.node = "/controller"
        w.write("/parameter_events", 2_000_000_001, rclpy_serialization.serialize_message(ev))
    return sent


def test_layout_and_metadata_are_rosbag2s(tmp_path: Path) -> None:
    bag = tmp_path / "campaign"
    _write_bag(bag)
    assert sorted(p.name for p in bag.iterdir()) == ["campaign_0.mcap", "metadata.yaml"]
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == ["campaign_0.mcap"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
    assert counts == {"/stage/trace": 5, "/tuner/progress": 1, "/parameter_events": 1}
    for t in info["topics_with_message_count"]:
        md = t["topic_metadata"]
        assert md["serialization_format"] == "cdr" and md["type_description_hash"].startswith("RIHS01_")
        assert isinstance(md["offered_qos_profiles"], list) and md["offered_qos_profiles"][0]["reliability"]


def test_rosbags_reads_every_message_with_definitions_from_the_bag_alone(tmp_path: Path) -> None:
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    bag = tmp_path / "campaign"
    sent = _write_bag(bag)
    store = get_typestore(Stores.EMPTY)  # nothing known: every type comes from the bag
    with Reader(bag) as reader:
        types: dict[str, object] = {}
        for conn in reader.connections:
            assert conn.msgdef.format.name.lower() == "msg"
            for block in conn.msgdef.data.split("=" * 80 + "\n"):
                head, _, body = block.partition("\n")
                name, text = (head[5:], body) if head.startswith("MSG: ") else (conn.msgtype, block)
                types.update(get_types_from_msg(text, name))
        store.register(types)  # type: ignore[arg-type]
        got = [store.deserialize_cdr(raw, c.msgtype) for c, _, raw in reader.messages() if c.topic == "/stage/trace"]
        assert reader.message_count == 7
    assert len(got) == len(sent)
    for a, b in zip(got, sent, strict=True):
        assert a.experiment_id == b.experiment_id and a.kind == "ift_I"  # type: ignore[attr-defined]
        np.testing.assert_array_equal(a.y_m, np.asarray(b.y_m))  # type: ignore[attr-defined]


def test_mcap_reader_with_ros2_decoder(tmp_path: Path) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    bag = tmp_path / "campaign"
    sent = _write_bag(bag)
    with (bag / "campaign_0.mcap").open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == 7 and summary.statistics.chunk_count >= 1
        assert all(c.compression == "zstd" for c in summary.chunk_indexes)
        traces = [d for _, ch, _, d in reader.iter_decoded_messages() if ch.topic == "/stage/trace"]
    assert [t.experiment_id for t in traces] == list(range(len(sent)))
    np.testing.assert_array_equal(traces[3].e_m, np.asarray(sent[3].e_m))  # type: ignore[attr-defined]


WRITER = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    from rclpy.serialization import serialize_message
    from ift_ros_msgs.msg import Trace
    from ift_ros.bag.writer import BagWriter
    w = BagWriter(sys.argv[1], flush_interval_s=0.05)
    w.add_topic("/stage/trace", "ift_ros_msgs/msg/Trace")
    i = 0
    while True:
        t = Trace(); t.experiment_id = i
        for f in ("t_s", "r_m", "y_m", "e_m", "u_aux_m", "u_fb_n", "u_ff_n", "force_n", "v_m", "noise_m"):
            setattr(t, f, np.full(400, float(i)))
        w.write("/stage/trace", 10**9 + i, serialize_message(t))
        i += 1
        if i == 40:
            print("ready", flush=True)
        time.sleep(0.002)
    """
)


def test_sigkill_leaves_readable_chunks_and_repair_makes_the_bag_whole(tmp_path: Path) -> None:
    bag = tmp_path / "killed"
    env = dict(os.environ)
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(bag)], stdout=subprocess.PIPE, text=True, env=env)
    try:
        assert proc.stdout is not None
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(0.3)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    assert not (bag / "metadata.yaml").exists()
    scan = scan_bag(bag)
    assert not scan.complete and scan.problem
    n = scan.count("/stage/trace")
    assert n >= 40
    store = typestore_from_bag(scan)
    ids = [store.deserialize_cdr(m.data, m.msgtype).experiment_id for m in scan.messages]
    assert ids == list(range(n))  # every recovered message intact, none missing in between

    rep = repair_bag(bag)
    assert not rep.was_complete and rep.topics == {"/stage/trace": n}
    again = scan_bag(bag)
    assert again.complete and again.count("/stage/trace") == n
    from rosbags.rosbag2 import Reader

    with Reader(bag) as reader:
        assert reader.message_count == n


def test_bad_bags(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="no such bag"):
        scan_bag(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(BagError, match=r"no \.mcap"):
        scan_bag(tmp_path / "empty")
    bag = tmp_path / "x"
    _write_bag(bag, 1)
    with pytest.raises(BagError, match="not empty"):
        BagWriter(bag)
    w = BagWriter(tmp_path / "y")
    with pytest.raises(BagError, match="was not added"):
        w.write("/nope", 1, b"")
    w.close()

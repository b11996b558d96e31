"""Make a bag whose writer died whole again: re-index its intact chunks and write ``metadata.yaml``."""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

from ift_ros.bag.msgdefs import MessageDefinition
from ift_ros.bag.reader import mcap_file, scan_bag
from ift_ros.bag.writer import BagWriter
from ift_ros.errors import BagError


@dataclass(frozen=True)
class RepairReport:
    """What :func:`repair_bag` did."""

    path: Path
    was_complete: bool
    messages: int
    topics: dict[str, int]
    problem: str


def repair_bag(bag: Path) -> RepairReport:
    """Rewrite ``bag`` from every intact record: a complete MCAP file (summary, index) and ``metadata.yaml``.

    A complete bag is left as it is (only ``metadata.yaml`` is re-created if it is missing).
    """
    bag = Path(bag)
    if not bag.is_dir():
        raise BagError(f"{bag}: not a bag directory")
    src = mcap_file(bag)
    scan = scan_bag(bag)
    if not scan.schemas and not scan.messages:
        raise BagError(f"{src}: nothing recoverable ({scan.problem})")
    tmp = bag.parent / f".{bag.name}.repair"
    if tmp.exists():
        shutil.rmtree(tmp)
    w = BagWriter(tmp / bag.name, flush_interval_s=1e9)
    for topic, (msgtype, qos, rihs01) in scan.topics.items():
        w.add_topic(topic, msgtype, qos, MessageDefinition(msgtype, scan.schemas[msgtype], rihs01))
    for m in scan.messages:
        w.write(m.topic, m.log_time_ns, m.data)
    w.close()
    counts = {t: info.message_count for t, info in w.topics.items()}
    if not scan.complete or not (bag / "metadata.yaml").is_file():
        src.unlink()
        for f in (tmp / bag.name).iterdir():
            target = bag / (f.name if f.suffix != ".mcap" else src.name)
            shutil.move(str(f), target)
        _fix_metadata_name(bag, src.name)
    shutil.rmtree(tmp)
    return RepairReport(bag, scan.complete, len(scan.messages), counts, scan.problem)


def _fix_metadata_name(bag: Path, file_name: str) -> None:
    import yaml

    meta_path = bag / "metadata.yaml"
    meta = yaml.safe_load(meta_path.read_text())
    info = meta["rosbag2_bagfile_information"]
    info["relative_file_paths"] = [file_name]
    for f in info.get("files", []):
        f["path"] = file_name
    meta_path.write_text(yaml.safe_dump(meta, sort_keys=False))

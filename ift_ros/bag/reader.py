"""Read campaign bags: every record of the MCAP file in order, tolerant of a file whose writer was killed.

A bag is read sequentially (not through its summary), chunk by chunk, with CRC checks, so the chunks a killed
writer flushed are all recovered; the scan says whether the file ended properly. Messages stay serialized;
:func:`typestore_from_bag` builds a ``rosbags`` type store from the bag's own definitions to decode them.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from mcap.exceptions import McapError
from mcap.records import Channel, Chunk, Footer, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from ift_ros.bag.msgdefs import DELIMITER
from ift_ros.errors import BagError


@dataclass(frozen=True)
class RawMessage:
    """One recorded message, still CDR-serialized."""

    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes


@dataclass
class BagScan:
    """What a sequential read of a bag's MCAP file found.

    Attributes
    ----------
    schemas : dict
        msgtype -> complete ``ros2msg`` definition text.
    topics : dict
        topic -> (msgtype, offered QoS profiles as a list of dicts, type hash).
    messages : list of RawMessage
        In file order.
    complete : bool
        True when the file ended with a footer (its writer closed it).
    problem : str
        Why the read stopped early, if it did.
    """

    path: Path
    schemas: dict[str, str] = field(default_factory=dict)
    topics: dict[str, tuple[str, list[dict[str, Any]], str]] = field(default_factory=dict)
    messages: list[RawMessage] = field(default_factory=list)
    complete: bool = False
    problem: str = ""

    def count(self, topic: str) -> int:
        return sum(1 for m in self.messages if m.topic == topic)

    def on(self, topic: str) -> Iterator[RawMessage]:
        return (m for m in self.messages if m.topic == topic)


def mcap_file(bag: Path) -> Path:
    """The MCAP file of a bag directory (or the file itself)."""
    bag = Path(bag)
    if bag.is_file():
        return bag
    if not bag.is_dir():
        raise BagError(f"{bag}: no such bag")
    meta = bag / "metadata.yaml"
    if meta.is_file():
        info = yaml.safe_load(meta.read_text()).get("rosbag2_bagfile_information", {})
        files = info.get("relative_file_paths") or []
        if files and (bag / files[0]).is_file():
            return bag / str(files[0])
    found = sorted(bag.glob("*.mcap"))
    if not found:
        raise BagError(f"{bag}: no .mcap file")
    return found[0]


def scan_bag(bag: Path) -> BagScan:
    """Read every intact record of a bag, in order."""
    path = mcap_file(bag)
    scan = BagScan(path)
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}

    def take(rec: object) -> None:
        if isinstance(rec, Schema):
            schemas[rec.id] = rec
            scan.schemas[rec.name] = rec.data.decode()
        elif isinstance(rec, Channel):
            channels[rec.id] = rec
            qos_text = rec.metadata.get("offered_qos_profiles", "")
            qos = yaml.safe_load(qos_text) if qos_text else []
            msgtype = schemas[rec.schema_id].name if rec.schema_id in schemas else ""
            scan.topics[rec.topic] = (
                msgtype,
                qos if isinstance(qos, list) else [],
                rec.metadata.get("topic_type_hash", ""),
            )
        elif isinstance(rec, Message):
            ch = channels.get(rec.channel_id)
            if ch is not None:
                scan.messages.append(RawMessage(ch.topic, scan.topics[ch.topic][0], rec.log_time, bytes(rec.data)))
        elif isinstance(rec, Footer):
            scan.complete = True

    with path.open("rb") as f:
        reader = StreamReader(f, emit_chunks=True, validate_crcs=True)
        try:
            for rec in reader.records:
                if isinstance(rec, Chunk):
                    for inner in breakup_chunk(rec, validate_crc=True):
                        take(inner)
                else:
                    take(rec)
        except (McapError, EOFError, ValueError, OSError, KeyError) as exc:
            scan.problem = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    if not scan.complete and not scan.problem:
        scan.problem = "file ends without a footer"
    return scan


def split_definition(text: str) -> list[tuple[str, str]]:
    """Split a complete ``ros2msg`` definition into ``(msgtype_or_empty, text)`` parts (the first is the top)."""
    parts: list[tuple[str, str]] = []
    blocks = text.split(DELIMITER + "\n")
    parts.append(("", blocks[0]))
    for b in blocks[1:]:
        head, _, body = b.partition("\n")
        if not head.startswith("MSG: "):
            raise BagError(f"malformed ros2msg definition block: {head!r}")
        parts.append((head[5:].strip(), body))
    return parts


def typestore_from_bag(scan: BagScan) -> Any:
    """A ``rosbags`` type store holding exactly the definitions stored in the bag."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.EMPTY)
    types: dict[str, Any] = {}
    for msgtype, text in scan.schemas.items():
        for name, body in split_definition(text):
            with contextlib.suppress(KeyError):
                types.update(get_types_from_msg(body, name or msgtype))
    store.register(types)
    return store

"""Write a rosbag2 bag (storage ``mcap``, serialization ``cdr``, metadata version 9 as ROS 2 Jazzy writes it)
from serialized messages, without decoding them.

Layout: ``<dir>/<name>_0.mcap`` and ``<dir>/metadata.yaml``. The MCAP file has profile ``ros2``, one
``ros2msg`` schema per type (complete definition text), one ``cdr`` channel per topic with its
``offered_qos_profiles``, chunked and zstd- (or lz4-) compressed, and rosbag2's ``rosbag2`` metadata record.

Crash safety: the writer finishes its chunk and flushes the file at least every ``flush_interval_s`` seconds, so a
writer killed at any moment leaves every chunk before the last flush readable; ``metadata.yaml`` is written on
:meth:`BagWriter.close` (and by :func:`ift_ros.bag.repair.repair_bag` for a bag whose writer died).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from mcap.writer import CompressionType, Writer

from ift_ros.bag.msgdefs import MessageDefinition, definition
from ift_ros.errors import BagError

BAG_VERSION = 9
LIBRARY = "ift-ros recorder"
INFINITE = {"sec": 9223372036, "nsec": 854775807}


def qos_profile(
    *, reliability: str = "reliable", durability: str = "volatile", history: str = "keep_last", depth: int = 10
) -> dict[str, Any]:
    """One offered QoS profile in rosbag2 v9's form (what ``ros2 bag play`` uses to re-publish)."""
    return {
        "history": history,
        "depth": depth,
        "reliability": reliability,
        "durability": durability,
        "deadline": dict(INFINITE),
        "lifespan": dict(INFINITE),
        "liveliness": "automatic",
        "liveliness_lease_duration": dict(INFINITE),
        "avoid_ros_namespace_conventions": False,
    }


@dataclass
class TopicInfo:
    """A topic in the bag: name, type, QoS profiles offered by its publishers, and how many messages."""

    name: str
    msgtype: str
    offered_qos_profiles: list[dict[str, Any]]
    rihs01: str = ""
    message_count: int = 0
    channel_id: int = 0


@dataclass
class _Span:
    start_ns: int = 2**63 - 1
    end_ns: int = 0

    def add(self, t: int) -> None:
        self.start_ns = min(self.start_ns, t)
        self.end_ns = max(self.end_ns, t)


@dataclass
class BagWriter:
    """Writes one bag directory.

    Parameters
    ----------
    directory : Path
        Created; must not exist or be empty.
    compression : {"zstd", "lz4", "none"}
    chunk_size : int
        Bytes of uncompressed messages per chunk.
    flush_interval_s : float
        Longest time data stays unflushed (bounded loss if the writer is killed).
    """

    directory: Path
    compression: str = "zstd"
    chunk_size: int = 1 << 20
    flush_interval_s: float = 0.5
    topics: dict[str, TopicInfo] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.directory = Path(self.directory)
        if self.directory.exists() and any(self.directory.iterdir()):
            raise BagError(f"bag directory {self.directory} exists and is not empty")
        self.directory.mkdir(parents=True, exist_ok=True)
        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
        if self.compression not in comp:
            raise BagError(f"compression {self.compression!r} is not one of {sorted(comp)}")
        self.mcap_path = self.directory / f"{self.directory.name}_0.mcap"
        self._file = self.mcap_path.open("wb")
        self._writer = Writer(self._file, chunk_size=self.chunk_size, compression=comp[self.compression])
        self._writer.start(profile="ros2", library=LIBRARY)
        self._schemas: dict[str, int] = {}
        self._span = _Span()
        self._last_flush = time.monotonic()
        self._closed = False

    @property
    def name(self) -> str:
        return self.directory.name

    def add_topic(
        self,
        topic: str,
        msgtype: str,
        offered_qos_profiles: list[dict[str, Any]] | None = None,
        msgdef: MessageDefinition | None = None,
    ) -> TopicInfo:
        """Register a topic (idempotent). ``msgdef`` defaults to the installed definition of ``msgtype``."""
        if topic in self.topics:
            return self.topics[topic]
        md = msgdef or definition(msgtype)
        if md.msgtype not in self._schemas:
            self._schemas[md.msgtype] = self._writer.register_schema(
                name=md.msgtype, encoding="ros2msg", data=md.text.encode()
            )
        qos = offered_qos_profiles if offered_qos_profiles is not None else [qos_profile()]
        meta = {"offered_qos_profiles": yaml.safe_dump(qos, sort_keys=False).strip()}
        if md.rihs01:
            meta["topic_type_hash"] = md.rihs01
        cid = self._writer.register_channel(
            topic=topic, message_encoding="cdr", schema_id=self._schemas[md.msgtype], metadata=meta
        )
        info = TopicInfo(topic, md.msgtype, qos, md.rihs01, 0, cid)
        self.topics[topic] = info
        return info

    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        """Append one serialized (CDR) message received at ``timestamp_ns`` (ns since the epoch)."""
        if self._closed:
            raise BagError(f"bag {self.directory} is closed")
        info = self.topics.get(topic)
        if info is None:
            raise BagError(f"topic {topic!r} was not added to bag {self.directory}")
        self._writer.add_message(
            channel_id=info.channel_id,
            log_time=timestamp_ns,
            data=data,
            publish_time=timestamp_ns,
            sequence=info.message_count,
        )
        info.message_count += 1
        self._span.add(timestamp_ns)
        if time.monotonic() - self._last_flush > self.flush_interval_s:
            self.flush()

    def flush(self) -> None:
        """Finish the open chunk and push it to the OS, so it survives the writer being killed."""
        self._writer.flush()  # type: ignore[no-untyped-call]
        self._file.flush()
        os.fsync(self._file.fileno())
        self._last_flush = time.monotonic()

    @property
    def message_count(self) -> int:
        return sum(t.message_count for t in self.topics.values())

    def close(self) -> Path:
        """Finish the MCAP file (summary, index) and write ``metadata.yaml``. Returns the bag directory."""
        if self._closed:
            return self.directory
        meta = metadata_dict(self.mcap_path.name, list(self.topics.values()), self._span.start_ns, self._span.end_ns)
        self._writer.add_metadata(
            "rosbag2", {"serialized_metadata": yaml.safe_dump(meta["rosbag2_bagfile_information"], sort_keys=False)}
        )
        self._writer.finish()  # type: ignore[no-untyped-call]
        self._file.close()
        write_metadata(self.directory, meta)
        self._closed = True
        return self.directory

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def metadata_dict(file_name: str, topics: list[TopicInfo], start_ns: int, end_ns: int) -> dict[str, Any]:
    """rosbag2 v9 ``metadata.yaml`` content for one MCAP file."""
    count = sum(t.message_count for t in topics)
    if count == 0:
        start_ns, end_ns = 0, 0
    duration = max(0, end_ns - start_ns)
    return {
        "rosbag2_bagfile_information": {
            "version": BAG_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start_ns},
            "message_count": count,
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": t.name,
                        "type": t.msgtype,
                        "serialization_format": "cdr",
                        "offered_qos_profiles": t.offered_qos_profiles,
                        "type_description_hash": t.rihs01,
                    },
                    "message_count": t.message_count,
                }
                for t in topics
            ],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [file_name],
            "files": [
                {
                    "path": file_name,
                    "starting_time": {"nanoseconds_since_epoch": start_ns},
                    "duration": {"nanoseconds": duration},
                    "message_count": count,
                }
            ],
            "custom_data": {},
            "ros_distro": "jazzy",
        }
    }


def write_metadata(directory: Path, meta: dict[str, Any]) -> None:
    """Write ``metadata.yaml`` atomically (temp file, then rename)."""
    tmp = directory / "metadata.yaml.tmp"
    tmp.write_text(yaml.safe_dump(meta, sort_keys=False))
    tmp.replace(directory / "metadata.yaml")

"""Recording: rosbag2 bags written with ``rosbags``, in segments, so that a killed recorder keeps its data.

A recording is a folder of segments ``segment_0000/``, ``segment_0001/``, ... each a complete rosbag2 bag
(``metadata.yaml`` and one MCAP or sqlite3 file) that rosbag2, the ``mcap`` reader and Foxglove open. A
segment is closed and the next one opened every ``segment_seconds`` (wall time), and at every clean stop
(SIGINT, SIGTERM). What SIGKILL (or a power cut) costs is the segment in progress: at most
``segment_seconds`` of data; everything in closed segments stays. Each segment carries the run's parameters
and manoeuvre in its metadata ``custom_data``.

rosbags' Writer is not used as a context manager: its ``__exit__`` aborts the bag on any exception, and an
interrupted recorder must still close its segment.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import yaml
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

STORAGES = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


class SegmentedBagWriter:
    """Writes serialized (CDR) messages into consecutive rosbag2 segments under ``folder``.

    A segment opens with its first message and closes once it is ``segment_seconds`` old (on the write that
    finds it so, or on ``close_if_due``, which a recorder calls on a timer): every closed segment is a complete
    bag on disk, none is empty, and a crash loses at most the segment in progress."""

    def __init__(self, folder: str | Path, storage: str = "mcap", segment_seconds: float = 1.0,
                 custom_data: dict[str, str] | None = None):
        if storage not in STORAGES:
            raise ValueError(f"storage {storage!r}; allowed: {', '.join(STORAGES)}")
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=False)
        self.storage = storage
        self.segment_seconds = segment_seconds
        self.custom_data = dict(custom_data or {})
        self.topics: dict[str, str] = {}  # topic -> msgtype
        self.index = -1
        self.writer: Writer | None = None
        self.connections: dict[str, object] = {}
        self.opened = 0.0
        self.counts: dict[str, int] = {}

    def _open(self) -> None:
        self.index += 1
        self.writer = Writer(self.folder / f"segment_{self.index:04d}", version=9,
                             storage_plugin=STORAGES[self.storage])
        self.writer.open()
        for key, value in self.custom_data.items():
            self.writer.set_custom_data(key, value)
        self.connections = {t: self.writer.add_connection(t, mt, typestore=TYPESTORE) for t, mt in self.topics.items()}
        self.opened = time.monotonic()

    def add_topic(self, topic: str, msgtype: str) -> None:
        """Register a topic (e.g. 'sensor_msgs/msg/JointState') in this and every later segment."""
        self.topics[topic] = msgtype
        if self.writer is not None:
            self.connections[topic] = self.writer.add_connection(topic, msgtype, typestore=TYPESTORE)

    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        if self.writer is None:
            self._open()
        self.writer.write(self.connections[topic], timestamp_ns, data)
        self.counts[topic] = self.counts.get(topic, 0) + 1
        self.close_if_due()

    def close_if_due(self) -> None:
        """Close the segment in progress once it is ``segment_seconds`` old (it is then safe on disk)."""
        if self.writer is not None and time.monotonic() - self.opened >= self.segment_seconds:
            self.close()

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
            self.writer = None


def deserialize(raw: bytes | memoryview, msgtype: str):
    """CDR -> message object. Fast DDS pads some messages (empty float64 sequences) with up to 8 bytes
    beyond the data; rosbag2, the mcap reader and Foxglove accept that, rosbags' deserialize_cdr rejects
    more than 3, so this decodes with the message's own deserializer and ignores trailing padding."""
    msgdef = TYPESTORE.get_msgdef(msgtype)
    decode = msgdef.deserialize_cdr_le if raw[1] else msgdef.deserialize_cdr_be
    message, _ = decode(memoryview(raw)[4:], 0, msgdef.cls, TYPESTORE)
    return message


def segments(folder: str | Path) -> list[Path]:
    """The complete segments of a recording, in order (a segment without metadata.yaml was cut off)."""
    folder = Path(folder)
    if (folder / "metadata.yaml").is_file():  # a single plain bag
        return [folder]
    return sorted(p for p in folder.glob("segment_*") if (p / "metadata.yaml").is_file())


def read_messages(folder: str | Path, topics: set[str] | None = None) -> Iterator[tuple[str, int, object]]:
    """(topic, timestamp ns, deserialized message) of every complete segment, in order."""
    for path in segments(folder):
        with Reader(path) as reader:
            conns = [c for c in reader.connections if topics is None or c.topic in topics]
            for conn, ts, raw in reader.messages(connections=conns):
                yield conn.topic, ts, deserialize(raw, conn.msgtype)


def custom_data(folder: str | Path) -> dict[str, str]:
    """The metadata custom_data of a recording's first complete segment."""
    found = segments(folder)
    if not found:
        return {}
    info = yaml.safe_load((found[0] / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    return dict(info.get("custom_data") or {})

"""The split writer of a recording (``stewart_lm.bag``, the layout)."""

from __future__ import annotations

import time
from pathlib import Path

from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from rosbags.interfaces import Qos
from rosbags.rosbag2.metadata import dump_qos_v9

from .metadata import METADATA, TYPESTORE, FileInfo, Topic, bag_metadata, register_channel, write_metadata


class BagWriter:
    """Writes serialized (CDR) messages into one rosbag2 bag with split MCAP files (module docstring).

    A file opens with its first message and closes once it is ``split_seconds`` old (on the write that finds
    it so, or on ``close_if_due``, which a recorder calls on a timer): no file is empty, and every closed
    file is listed in metadata.yaml. ``custom_data`` goes into the metadata (the run's parameters, the
    manoeuvre)."""

    def __init__(self, folder: str | Path, split_seconds: float = 1.0, custom_data: dict[str, str] | None = None,
                 chunk_size: int = 256 * 1024):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=False)
        self.split_seconds = split_seconds
        self.custom_data = dict(custom_data or {})
        self.chunk_size = chunk_size
        self.topics: dict[str, Topic] = {}
        self.closed: list[FileInfo] = []
        self.current: FileInfo | None = None
        self._stream = self._mcap = None
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self.opened = 0.0

    def add_topic(self, topic: str, msgtype: str, qos: list[Qos] | tuple = ()) -> None:
        """Register a topic (e.g. 'sensor_msgs/msg/JointState') with its publishers' offered QoS profiles."""
        if not topic.startswith("/"):
            raise ValueError(f"topic {topic!r}: a bag names topics by their resolved (absolute) names, e.g. "
                             f"'/{topic}'")
        if topic not in self.topics:
            TYPESTORE.get_msgdef(msgtype)  # raises for an unknown type
            self.topics[topic] = Topic(msgtype, list(qos))

    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        if self._mcap is None:
            self._open()
        if topic not in self._channels:
            self._register(topic)
        self._mcap.add_message(self._channels[topic], timestamp_ns, data, timestamp_ns)
        self.current.add(topic, timestamp_ns)
        self.close_if_due()

    def close_if_due(self) -> None:
        """Close the file in progress once it is ``split_seconds`` old (it is then safe on disk and listed)."""
        if self._mcap is not None and time.monotonic() - self.opened >= self.split_seconds:
            self.close()

    def close(self) -> None:
        """Close the file in progress (if any) and write the metadata of every closed file."""
        if self._mcap is None:
            if not (self.folder / METADATA).exists():
                write_metadata(self.folder, self._metadata())
            return
        self._mcap.finish()
        self._stream.close()
        self._mcap = self._stream = None
        for topic, n in self.current.counts.items():
            self.topics[topic].count += n
        self.closed.append(self.current)
        self.current = None
        write_metadata(self.folder, self._metadata())

    def _open(self) -> None:
        name = f"{self.folder.name}_{len(self.closed)}.mcap"
        self._stream = open(self.folder / name, "xb")  # noqa: SIM115 - closed in close()
        self._mcap = McapWriter(self._stream, chunk_size=self.chunk_size, compression=CompressionType.ZSTD)
        self._mcap.start(profile="ros2", library="stewart_lm")
        self._schemas, self._channels = {}, {}
        self.current = FileInfo(name)
        self.opened = time.monotonic()

    def _register(self, topic: str) -> None:
        info = self.topics[topic]
        self._channels[topic] = register_channel(self._mcap, self._schemas, topic, info.msgtype,
                                                  dump_qos_v9(info.qos))

    def _metadata(self) -> dict:
        return bag_metadata(self.closed, self.topics, self.custom_data)

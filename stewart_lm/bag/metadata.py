"""What every part of a bag shares: the type store, metadata.yaml (rosbag2 Jazzy, version 9), the errors."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from mcap.writer import Writer as McapWriter
from rosbags.interfaces import Qos
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.typesys import Stores, get_typestore

# libyaml when PyYAML has it: a long recording's metadata.yaml lists every file and is rewritten at each split
_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
METADATA = "metadata.yaml"
STORAGE_SUFFIXES = {".mcap": "mcap", ".db3": "sqlite3"}


class BagError(ValueError):
    """A path that is not a readable recording, with what was found and what is allowed."""


@dataclass
class Topic:
    """A topic of a bag: its type, its publishers' offered QoS, and its messages in the closed files."""
    msgtype: str
    qos: list[Qos]
    count: int = 0


@dataclass
class FileInfo:
    """One storage file as metadata.yaml lists it: name, time span, messages (per topic)."""
    path: str
    start: int = 2**63 - 1
    end: int = 0
    count: int = 0
    counts: dict[str, int] = field(default_factory=dict)

    def add(self, topic: str, ns: int) -> None:
        self.start, self.end, self.count = min(self.start, ns), max(self.end, ns), self.count + 1
        self.counts[topic] = self.counts.get(topic, 0) + 1


def register_channel(writer: McapWriter, schemas: dict[str, int], topic: str, msgtype: str, qos: list) -> int:
    """A topic's channel in an MCAP file as rosbag2's plugin writes it (its type's ros2msg schema registered once
    per file in ``schemas``; ``qos``: the v9 QoS dicts); returns the channel id."""
    if msgtype not in schemas:
        text, _ = TYPESTORE.generate_msgdef(msgtype, ros_version=2)
        schemas[msgtype] = writer.register_schema(msgtype, "ros2msg", text.encode())
    return writer.register_channel(topic, "cdr", schemas[msgtype], {
        "offered_qos_profiles": yaml.safe_dump(qos, sort_keys=False) if qos else "",
        "topic_type_hash": TYPESTORE.hash_rihs01(msgtype)})


def bag_metadata(files: list[FileInfo], topics: dict[str, Topic], custom_data: dict[str, str]) -> dict:
    """The ``rosbag2_bagfile_information`` of a bag, in the form rosbag2 (Jazzy, version 9) writes."""
    start = min((f.start for f in files), default=0)
    end = max((f.end for f in files), default=0)
    return {
        "version": 9,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": max(0, end - start)},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": sum(f.count for f in files),
        "topics_with_message_count": [
            {"topic_metadata": {"name": name, "type": t.msgtype, "serialization_format": "cdr",
                                "offered_qos_profiles": dump_qos_v9(t.qos),
                                "type_description_hash": TYPESTORE.hash_rihs01(t.msgtype)},
             "message_count": t.count} for name, t in topics.items()],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [f.path for f in files],
        "files": [{"path": f.path, "starting_time": {"nanoseconds_since_epoch": f.start if f.count else 0},
                   "duration": {"nanoseconds": max(0, f.end - f.start)}, "message_count": f.count}
                  for f in files],
        "custom_data": dict(custom_data),
        "ros_distro": "jazzy",
    }


def write_metadata(folder: Path, info: dict) -> None:
    """metadata.yaml, atomically: a reader sees the old file or the new one, never a part."""
    tmp = folder / f".{METADATA}.tmp"
    tmp.write_text(yaml.dump({"rosbag2_bagfile_information": info}, Dumper=_DUMPER, sort_keys=False))
    os.replace(tmp, folder / METADATA)


def bag_info(meta: Path) -> dict:
    """The ``rosbag2_bagfile_information`` of a metadata.yaml; BagError if it is not one."""
    try:
        return yaml.load(meta.read_text(), Loader=_LOADER)["rosbag2_bagfile_information"]
    except (yaml.YAMLError, TypeError, KeyError) as exc:
        raise BagError(f"{meta}: not a rosbag2 metadata file ({type(exc).__name__})") from None

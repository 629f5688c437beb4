"""Turning a crashed recording into a clean bag (``stewart-lm bag repair``)."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from rosbags.interfaces import Qos
from rosbags.rosbag2.metadata import parse_qos

from .metadata import METADATA, BagError, FileInfo, Topic, bag_info, bag_metadata, register_channel, write_metadata
from .reader import StorageFile, mcap_records, storage_files


@dataclass
class RepairReport:
    files: list[str]
    salvaged: dict[str, int]  # file -> messages recovered from a cut file
    lost_bytes: dict[str, int]  # file -> bytes after the last complete record

    def format(self) -> str:
        lines = [f"{len(self.files)} storage files listed in metadata.yaml"]
        for name, n in self.salvaged.items():
            if n == 0:
                lines.append(f"  {name}: cut before any complete message ({self.lost_bytes[name]} bytes): removed")
            else:
                lines.append(f"  {name}: cut file rewritten with its {n} complete messages; "
                             f"{self.lost_bytes[name]} bytes after the last complete record lost")
        if not self.salvaged:
            lines.append("  nothing was cut: metadata rewritten from the files")
        return "\n".join(lines)


def repair(folder: str | Path) -> RepairReport:
    """Turn a crashed recording into a clean bag: every storage file whose summary is missing (the file in
    progress at the crash) is rewritten from its complete records (under its own name), and metadata.yaml
    is rewritten from the files as they now are (counts, times, topics from the files themselves)."""
    folder = Path(folder)
    files = [f for f in storage_files(folder) if f.suffix == ".mcap"]
    if not files or any(f.parent != folder for f in files):
        raise BagError(f"{folder}: repair takes one bag folder of MCAP split files (<bag>/<bag>_N.mcap)")
    old = bag_info(folder / METADATA) if (folder / METADATA).is_file() else {}
    qos = {t["topic_metadata"]["name"]: t["topic_metadata"].get("offered_qos_profiles") or []
           for t in old.get("topics_with_message_count") or []}
    salvaged, lost = {}, {}
    closed: list[FileInfo] = []
    topics: dict[str, Topic] = {}
    for file in files:
        entry = StorageFile(file)
        records = list(mcap_records(file, lambda name: True, entry))
        if entry.cut and not records:  # cut before its first chunk reached the disk: nothing to keep
            lost[file.name] = file.stat().st_size
            salvaged[file.name] = 0
            file.unlink()
            continue
        if entry.cut:
            size = file.stat().st_size
            tmp = file.with_name(f".{file.name}.repaired")
            _rewrite(tmp, records, qos)
            os.replace(tmp, file)
            salvaged[file.name] = len(records)
            lost[file.name] = size - (entry.good_bytes or size)
        info = FileInfo(file.name)
        for topic, msgtype, ns, _ in records:
            info.add(topic, ns)
            topics.setdefault(topic, Topic(msgtype, _qos_list(qos.get(topic)))).count += 1
        closed.append(info)
    write_metadata(folder, bag_metadata(closed, topics, old.get("custom_data") or {}))
    return RepairReport([f.path for f in closed], salvaged, lost)


def _rewrite(path: Path, records: list, qos: dict) -> None:
    with open(path, "wb") as stream:
        writer = McapWriter(stream, compression=CompressionType.ZSTD)
        writer.start(profile="ros2", library="stewart_lm (bag repair)")
        schemas: dict[str, int] = {}
        channels: dict[str, int] = {}
        for topic, msgtype, ns, data in records:
            if topic not in channels:
                channels[topic] = register_channel(writer, schemas, topic, msgtype, qos.get(topic) or [])
            writer.add_message(channels[topic], ns, data, ns)
        writer.finish()


def _qos_list(profiles) -> list[Qos]:
    """v9 QoS dicts (as in metadata.yaml) back to rosbags Qos objects."""
    return parse_qos(profiles) if profiles else []

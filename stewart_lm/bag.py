"""Recordings as rosbag2 (Jazzy) bags: the split writer, a reader for any rosbag2 bag, and repair.

A recording is one bag: ``<bag>/metadata.yaml`` (format version 9) and its storage files ``<bag>/<bag>_<N>.mcap``,
N from 0, split every ``split_seconds`` of wall time, as rosbag2 names split files (what ``ros2 bag reindex``
looks for). Each file is MCAP, profile ``ros2``, zstd-compressed chunks, one ``ros2msg`` schema per type and
one channel per topic with ``offered_qos_profiles`` and ``topic_type_hash`` as rosbag2's MCAP plugin writes them.
After each file closes, ``metadata.yaml`` is rewritten atomically (temporary file, then rename) to list every
closed file, so a SIGKILL or a power cut loses at most the file in progress, and ``repair`` salvages what of
that file was written (every complete record before the cut, as ``mcap recover`` does).

``read_messages`` reads what a rig leaves too: a bag of ``ros2 bag record`` or any rosbag2 writer (MCAP or
sqlite3, one or several files, with or without metadata.yaml), a single storage file, a cut file (up to the
cut), and the older stewart_lm layout of ``segment_NNNN/`` bags.
"""

from __future__ import annotations

import os
import sqlite3
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from rosbags.interfaces import Qos
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos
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
class _Topic:
    msgtype: str
    qos: list[Qos]
    count: int = 0  # messages in the closed files


@dataclass
class _File:
    path: str
    start: int = 2**63 - 1
    end: int = 0
    count: int = 0
    counts: dict[str, int] = field(default_factory=dict)

    def add(self, topic: str, ns: int) -> None:
        self.start, self.end, self.count = min(self.start, ns), max(self.end, ns), self.count + 1
        self.counts[topic] = self.counts.get(topic, 0) + 1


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
        self.topics: dict[str, _Topic] = {}
        self.closed: list[_File] = []
        self.current: _File | None = None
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
            self.topics[topic] = _Topic(msgtype, list(qos))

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
        self.current = _File(name)
        self.opened = time.monotonic()

    def _register(self, topic: str) -> None:
        info = self.topics[topic]
        self._channels[topic] = _register_channel(self._mcap, self._schemas, topic, info.msgtype,
                                                  dump_qos_v9(info.qos))

    def _metadata(self) -> dict:
        return bag_metadata(self.closed, self.topics, self.custom_data)


def _register_channel(writer: McapWriter, schemas: dict[str, int], topic: str, msgtype: str, qos: list) -> int:
    """A topic's channel in an MCAP file as rosbag2's plugin writes it (its type's ros2msg schema registered once
    per file in ``schemas``; ``qos``: the v9 QoS dicts); returns the channel id."""
    if msgtype not in schemas:
        text, _ = TYPESTORE.generate_msgdef(msgtype, ros_version=2)
        schemas[msgtype] = writer.register_schema(msgtype, "ros2msg", text.encode())
    return writer.register_channel(topic, "cdr", schemas[msgtype], {
        "offered_qos_profiles": yaml.safe_dump(qos, sort_keys=False) if qos else "",
        "topic_type_hash": TYPESTORE.hash_rihs01(msgtype)})


def bag_metadata(files: list[_File], topics: dict[str, _Topic], custom_data: dict[str, str]) -> dict:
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


# ---------------------------------------------------------------------------------------------------------
# reading


@dataclass
class StorageFile:
    """One storage file of a bag as read: how many messages came out, and what was lost if it was cut."""
    path: Path
    messages: int = 0
    cut: str = ""  # why reading stopped early ("" = read whole)
    good_bytes: int = 0  # of a cut MCAP file: where its last complete record ends
    topics: set[str] = field(default_factory=set)  # every topic the file has (wanted or not)


def deserialize(raw: bytes | memoryview, msgtype: str):
    """CDR -> message object. Fast DDS pads some messages (empty float64 sequences) with up to 8 bytes
    beyond the data; rosbag2, the mcap reader and Foxglove accept that, rosbags' deserialize_cdr rejects
    more than 3, so this decodes with the message's own deserializer and ignores trailing padding."""
    msgdef = TYPESTORE.get_msgdef(msgtype)
    decode = msgdef.deserialize_cdr_le if raw[1] else msgdef.deserialize_cdr_be
    message, _ = decode(memoryview(raw)[4:], 0, msgdef.cls, TYPESTORE)
    return message


def storage_files(path: str | Path) -> list[Path]:
    """The storage files of a recording, in order: the files metadata.yaml lists, then any other storage
    file in the folder (a file in progress when the recorder died); a legacy ``segment_NNNN/`` recording's
    files segment by segment; or the path itself if it is one storage file. Raises BagError otherwise."""
    path = Path(path)
    if not path.exists():
        raise BagError(f"{path}: no such file or folder; give a rosbag2 bag folder or one .mcap / .db3 file")
    if path.is_file():
        if path.suffix not in STORAGE_SUFFIXES:
            raise BagError(f"{path}: not a rosbag2 storage file (allowed: {', '.join(STORAGE_SUFFIXES)})")
        return [path]
    listed: list[Path] = []
    meta = path / METADATA
    if meta.is_file():
        info = _bag_info(meta)
        listed = [path / p for p in info.get("relative_file_paths") or []]
    segments = sorted(p for p in path.glob("segment_*") if p.is_dir())
    if not listed and segments:  # the older stewart_lm layout: a folder of bags
        return [f for seg in segments for f in storage_files(seg)]
    others = sorted((p for p in path.iterdir() if p.suffix in STORAGE_SUFFIXES and p not in listed),
                    key=_split_index)
    found = [p for p in listed if p.is_file()] + others
    if not found:
        raise BagError(f"{path}: not a rosbag2 bag (no metadata.yaml listing storage files, no .mcap or .db3 "
                       "file in it)")
    return found


def _split_index(path: Path) -> tuple[int, str]:
    tail = path.stem.rsplit("_", 1)[-1]
    return (int(tail) if tail.isdigit() else 1 << 30, path.name)


def _bag_info(meta: Path) -> dict:
    try:
        return yaml.load(meta.read_text(), Loader=_LOADER)["rosbag2_bagfile_information"]
    except (yaml.YAMLError, TypeError, KeyError) as exc:
        raise BagError(f"{meta}: not a rosbag2 metadata file ({type(exc).__name__})") from None


def read_messages(path: str | Path, topics: set[str] | Callable[[str], bool] | None = None,
                  report: list[StorageFile] | None = None) -> Iterator[tuple[str, int, object]]:
    """(topic, log time [ns], deserialized message) of every storage file of a recording, file by file in
    each file's order; ``topics``: the names wanted, or a test of a name (None: all). A cut file is read up
    to the cut; ``report`` (if given) receives a StorageFile per file saying how many messages came out, which
    topics it has, and why it stopped early. Topics of types this reader does not know (not in ROS 2 Jazzy's
    standard messages) are skipped."""
    if topics is None or callable(topics):
        wanted = topics or (lambda name: True)
    else:
        wanted = topics.__contains__
    for file in storage_files(path):
        entry = StorageFile(file)
        if report is not None:
            report.append(entry)
        reader = _sqlite3_messages if file.suffix == ".db3" else _mcap_messages
        for topic, msgtype, ns, raw in reader(file, wanted, entry):
            try:
                msg = deserialize(raw, msgtype)
            except KeyError:  # a type outside the standard messages
                continue
            entry.messages += 1
            yield topic, ns, msg


def _mcap_messages(file: Path, wanted: Callable[[str], bool], entry: StorageFile):
    """An intact MCAP file through its index; a cut one record by record up to the cut."""
    with open(file, "rb") as stream:
        try:
            reader = make_reader(stream)
            summary = reader.get_summary()
        except (McapError, ValueError, EOFError, OSError):
            summary = None
        if summary is not None and summary.statistics is not None:
            entry.topics = {c.topic for c in summary.channels.values()}
            types = {cid: summary.schemas[c.schema_id].name for cid, c in summary.channels.items()
                     if c.schema_id in summary.schemas and wanted(c.topic)}
            if types:
                for _, channel, message in reader.iter_messages(topics=sorted({summary.channels[c].topic
                                                                               for c in types})):
                    if channel.id in types:
                        yield channel.topic, types[channel.id], message.log_time, message.data
            return
    yield from _salvaged(file, wanted, entry)


def _salvaged(file: Path, wanted: Callable[[str], bool], entry: StorageFile):
    """The messages of every complete record of a (cut) MCAP file, in file order."""
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, int]] = {}
    with open(file, "rb") as stream:
        try:
            for record in StreamReader(stream, validate_crcs=True).records:
                entry.good_bytes = stream.tell()
                if isinstance(record, Schema):
                    schemas[record.id] = record.name
                elif isinstance(record, Channel):
                    channels[record.id] = (record.topic, record.schema_id)
                    entry.topics.add(record.topic)
                elif isinstance(record, Message) and record.channel_id in channels:
                    topic, schema_id = channels[record.channel_id]
                    if wanted(topic) and schema_id in schemas:
                        yield topic, schemas[schema_id], record.log_time, record.data
        except Exception as exc:  # noqa: BLE001 - whatever the cut looks like, what came before stands
            entry.cut = f"cut off after {entry.good_bytes} of {file.stat().st_size} bytes ({type(exc).__name__})"
            return
    entry.cut = "no summary (the writer did not finish it); every record read"


def _sqlite3_messages(file: Path, wanted: Callable[[str], bool], entry: StorageFile):
    """A rosbag2 sqlite3 file (tables topics and messages, as every rosbag2 since Foxy writes them)."""
    try:
        db = sqlite3.connect(f"file:{file}?mode=ro", uri=True)
        entry.topics = {name for (name,) in db.execute("SELECT name FROM topics")}
        rows = db.execute("SELECT t.name, t.type, m.timestamp, m.data FROM messages m JOIN topics t "
                          "ON m.topic_id = t.id ORDER BY m.timestamp, m.id")
    except sqlite3.Error as exc:
        entry.cut = f"not a readable rosbag2 sqlite3 file ({exc})"
        return
    try:
        for name, msgtype, ns, data in rows:
            if wanted(name):
                yield name, msgtype, ns, data
    except sqlite3.Error as exc:
        entry.cut = f"read stopped: {exc}"
    finally:
        db.close()


def custom_data(path: str | Path) -> dict[str, str]:
    """The metadata custom_data of a recording (the first legacy segment's), {} without metadata."""
    path = Path(path)
    for meta in [path / METADATA, *sorted(path.glob(f"segment_*/{METADATA}"))] if path.is_dir() else []:
        if meta.is_file():
            return dict(_bag_info(meta).get("custom_data") or {})
    return {}


# ---------------------------------------------------------------------------------------------------------
# repair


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
    old = _bag_info(folder / METADATA) if (folder / METADATA).is_file() else {}
    qos = {t["topic_metadata"]["name"]: t["topic_metadata"].get("offered_qos_profiles") or []
           for t in old.get("topics_with_message_count") or []}
    salvaged, lost = {}, {}
    closed: list[_File] = []
    topics: dict[str, _Topic] = {}
    for file in files:
        entry = StorageFile(file)
        records = list(_mcap_messages(file, lambda name: True, entry))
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
        info = _File(file.name)
        for topic, msgtype, ns, _ in records:
            info.add(topic, ns)
            topics.setdefault(topic, _Topic(msgtype, _qos_list(qos.get(topic)))).count += 1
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
                channels[topic] = _register_channel(writer, schemas, topic, msgtype, qos.get(topic) or [])
            writer.add_message(channels[topic], ns, data, ns)
        writer.finish()


def _qos_list(profiles) -> list[Qos]:
    """v9 QoS dicts (as in metadata.yaml) back to rosbags Qos objects."""
    return parse_qos(profiles) if profiles else []

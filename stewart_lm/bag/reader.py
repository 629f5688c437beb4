"""Reading any rosbag2 bag: ours, a rig's ``ros2 bag record`` (MCAP or sqlite3), a single file, a cut file."""

from __future__ import annotations

import sqlite3
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader

from .metadata import METADATA, STORAGE_SUFFIXES, TYPESTORE, BagError, bag_info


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
    file in the folder (a file in progress when the recorder died); or the path itself if it is one storage
    file. Raises BagError otherwise."""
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
        info = bag_info(meta)
        listed = [path / p for p in info.get("relative_file_paths") or []]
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
        reader = _sqlite3_messages if file.suffix == ".db3" else mcap_records
        for topic, msgtype, ns, raw in reader(file, wanted, entry):
            try:
                msg = deserialize(raw, msgtype)
            except KeyError:  # a type outside the standard messages
                continue
            entry.messages += 1
            yield topic, ns, msg


def mcap_records(file: Path, wanted: Callable[[str], bool], entry: StorageFile):
    """(topic, type, log time [ns], CDR bytes) of the wanted topics of an MCAP file: an intact one through its
    index, a cut one record by record up to the cut (``entry`` says where)."""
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
    """The metadata custom_data of a recording, {} without metadata."""
    meta = Path(path) / METADATA
    return dict(bag_info(meta).get("custom_data") or {}) if meta.is_file() else {}

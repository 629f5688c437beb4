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
cut).
"""

from .metadata import METADATA, STORAGE_SUFFIXES, TYPESTORE, BagError, bag_info
from .reader import StorageFile, custom_data, deserialize, read_messages, storage_files
from .repair import RepairReport, repair
from .writer import BagWriter

__all__ = ["BagError", "BagWriter", "METADATA", "RepairReport", "STORAGE_SUFFIXES", "StorageFile", "TYPESTORE",
           "bag_info", "custom_data", "deserialize", "read_messages", "repair", "storage_files"]

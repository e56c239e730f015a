"""A run folder's bag layout and files (no ROS imports): the storages and compressions, the
segment file names, the errors of a recording, the topic and segment records, the rosbag2
``metadata.yaml`` that lists the segments as one bag, and atomic text writes
(docs/recording.md, "Bag layout").
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from io import StringIO
from pathlib import Path
from typing import Any, Literal

from rosbags.interfaces import (
    Qos,
)
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2.enums import CompressionMode
from rosbags.rosbag2.metadata import dump_qos_v9
from ruamel.yaml import YAML

__all__ = [
    "BAG_VERSION",
    "COMPRESSIONS",
    "PARTIAL_DIR",
    "STORAGES",
    "RecordingError",
    "RunExistsError",
    "SegmentInfo",
    "TopicSpec",
    "bag_metadata",
    "check_compression",
    "dump_json_yaml",
    "dump_yaml",
    "fsync_path",
    "segment_index",
    "segment_name",
    "write_text_atomic",
]

BAG_VERSION: Literal[9] = 9
PARTIAL_DIR = ".partial"
STORAGES = {"mcap": (StoragePlugin.MCAP, ".mcap"), "sqlite3": (StoragePlugin.SQLITE3, ".db3")}
#: Bag compression: ``zstd`` compresses every mcap chunk (rosbags' storage-side compression, as
#: rosbag2's mcap plugin does it); the files stay mcap, metadata.yaml's compression fields empty.
COMPRESSIONS = {"none": CompressionMode.NONE, "zstd": CompressionMode.STORAGE}


def check_compression(storage: str, compression: str) -> str | None:
    """Why ``compression`` cannot be used with ``storage``, or None if it can."""
    if compression not in COMPRESSIONS:
        return f"unknown compression {compression!r}; use one of {sorted(COMPRESSIONS)}"
    if compression != "none" and storage != "mcap":
        return (f"compression {compression} is per-chunk mcap compression; storage {storage} "
                "has none (use storage mcap)")
    return None


class RecordingError(Exception):
    """A recording cannot be started or continued (message says why)."""


class RunExistsError(RecordingError):
    """The run folder exists already; runs are never overwritten."""


def segment_name(run_dir: Path, index: int, suffix: str) -> str:
    """File name of segment ``index`` (rosbag2 split naming: ``<bag>_<index>``)."""
    return f"{run_dir.name}_{index:05d}{suffix}"


def segment_index(run_dir: Path, name: str) -> int | None:
    """Index of a segment file name of ``run_dir``, or None if it is not one."""
    match = re.fullmatch(re.escape(run_dir.name) + r"_(\d{5,})\.(mcap|db3)", name)
    return int(match.group(1)) if match else None


def dump_yaml(data: Any) -> str:
    """Block-style YAML text (what rosbag2 and humans read)."""
    yaml = YAML(typ="safe")
    yaml.default_flow_style = False
    stream = StringIO()
    yaml.dump(data, stream)
    return stream.getvalue()


def dump_json_yaml(data: Any) -> str:
    """YAML in JSON syntax: fast to emit, read by every YAML 1.2 parser."""
    return json.dumps(data, indent=1) + "\n"


def write_text_atomic(path: Path, text: str, fsync: bool = False) -> None:
    """Replace ``path`` with ``text`` so that readers see the old or the new file, never half."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8") as handle:
        handle.write(text)
        if fsync:
            handle.flush()
            os.fsync(handle.fileno())
    tmp.replace(path)


def fsync_path(path: Path) -> None:
    """fsync a written file (power-loss safety)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@dataclass
class TopicSpec:
    """One recorded topic: name, type, definition, and the QoS its publishers offered."""

    topic: str
    msgtype: str
    msgdef: str
    rihs01: str
    qos: list[Qos] = field(default_factory=list)
    count: int = 0
    nbytes: int = 0
    qos_text: str = ""  # offered_qos_profiles as stored in each segment file (dumped once)


@dataclass
class SegmentInfo:
    """A complete segment file of the run."""

    name: str
    start_ns: int
    end_ns: int
    count: int


def bag_metadata(
    storage: str,
    segments: Sequence[SegmentInfo],
    topics: Sequence[tuple[str, str, list[Qos], str, int]],
    custom_data: dict[str, str] | None = None,
) -> dict[str, Any]:
    """rosbag2 ``metadata.yaml`` content for a multi-file bag.

    ``topics``: (name, type, offered QoS, type hash, message count) per topic.
    """
    start = min((s.start_ns for s in segments if s.count), default=0)
    end = max((s.end_ns for s in segments if s.count), default=0)
    total = sum(s.count for s in segments)
    return {
        "rosbag2_bagfile_information": {
            "version": BAG_VERSION,
            "storage_identifier": storage,
            "relative_file_paths": [s.name for s in segments],
            "duration": {"nanoseconds": max(0, end - start)},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": total,
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": name,
                        "type": msgtype,
                        "serialization_format": "cdr",
                        "offered_qos_profiles": dump_qos_v9(qos),
                        "type_description_hash": rihs01,
                    },
                    "message_count": count,
                }
                for name, msgtype, qos, rihs01, count in topics
            ],
            "compression_format": "",
            "compression_mode": "",
            "files": [
                {
                    "path": s.name,
                    "starting_time": {"nanoseconds_since_epoch": s.start_ns},
                    "duration": {"nanoseconds": max(0, s.end_ns - s.start_ns)},
                    "message_count": s.count,
                }
                for s in segments
            ],
            "custom_data": custom_data or None,
            "ros_distro": "rosbags",
        }
    }

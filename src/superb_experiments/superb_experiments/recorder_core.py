"""Crash-safe rosbag2 writing with rosbags (no ROS imports): a run as a sequence of short segments.

rosbags' writers keep a file's index, summary and ``metadata.yaml`` in memory until ``close()``,
so a SIGKILL loses a single-file bag. Here a run folder is written as segment files of
``segment_duration`` seconds each. A segment is written by a normal rosbags ``Writer`` inside
``<run>/.partial/`` and, once closed (complete on disk, optionally fsync'ed), renamed into the run
folder as ``<run>_NNNNN.mcap`` (or ``.db3``); then the bag's ``metadata.yaml``, listing every
complete segment as one rosbag2 bag (several ``relative_file_paths``), is atomically replaced. So
at any instant the run folder is a readable bag holding everything but the open segment: a SIGKILL
loses at most one segment (plus what was still queued in the middleware). ``recover_bag`` rebuilds
``metadata.yaml`` from the segment files and marks the run as crashed. See docs/recording.md.
"""

from __future__ import annotations

import os
import re
import shutil
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from io import StringIO
from pathlib import Path
from typing import Any

from rosbags.interfaces import Qos
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.typesys.store import Typestore
from ruamel.yaml import YAML

BAG_VERSION = 9
PARTIAL_DIR = ".partial"
STORAGES = {"mcap": (StoragePlugin.MCAP, ".mcap"), "sqlite3": (StoragePlugin.SQLITE3, ".db3")}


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


def write_text_atomic(path: Path, text: str, fsync: bool = False) -> None:
    """Replace ``path`` with ``text`` so that readers see the old or the new file, never half."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8") as handle:
        handle.write(text)
        if fsync:
            handle.flush()
            os.fsync(handle.fileno())
    tmp.replace(path)


def _fsync_path(path: Path) -> None:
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


class SegmentedBagWriter:
    """Write one run folder as a rosbag2 bag of short, individually complete segment files.

    Not thread-safe: call everything from one thread (the recorder's executor thread).
    """

    def __init__(
        self,
        run_dir: Path,
        typestore: Typestore,
        *,
        storage: str = "mcap",
        segment_duration: float = 0.5,
        fsync: bool = True,
        custom_data: dict[str, str] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if storage not in STORAGES:
            raise RecordingError(f"unknown storage {storage!r}; use one of {sorted(STORAGES)}")
        if segment_duration <= 0:
            raise RecordingError(f"segment_duration must be > 0 s, got {segment_duration}")
        self.run_dir = Path(run_dir)
        self.typestore = typestore
        self.storage = storage
        self.plugin, self.suffix = STORAGES[storage]
        self.segment_duration = segment_duration
        self.fsync = fsync
        self.custom_data = dict(custom_data or {})
        self.clock = clock
        self.topics: dict[str, TopicSpec] = {}
        self.segments: list[SegmentInfo] = []
        self._writer: Writer | None = None
        self._conns: dict[str, Any] = {}
        self._seg_opened_at = 0.0
        self._seg_start = 2**63 - 1
        self._seg_end = 0
        self._seg_count = 0
        self._next_index = 0
        self.is_open = False

    # --- lifecycle ---------------------------------------------------------------------------
    def open(self) -> None:
        """Create the run folder; RunExistsError if it exists (never overwrite)."""
        if self.run_dir.exists():
            raise RunExistsError(f"{self.run_dir} exists already; runs are never overwritten")
        self.run_dir.parent.mkdir(parents=True, exist_ok=True)
        try:
            self.run_dir.mkdir()
        except FileExistsError:
            raise RunExistsError(
                f"{self.run_dir} exists already; runs are never overwritten"
            ) from None
        (self.run_dir / PARTIAL_DIR).mkdir()
        self.is_open = True
        self.write_metadata()

    def add_topic(self, topic: str, msgtype: str, qos: Sequence[Qos] = ()) -> TopicSpec:
        """Register a topic (definition from the typestore); idempotent per topic name."""
        if topic in self.topics:
            return self.topics[topic]
        try:
            msgdef, _ = self.typestore.generate_msgdef(msgtype, ros_version=2)
            rihs01 = self.typestore.hash_rihs01(msgtype)
        except Exception as exc:
            raise RecordingError(f"no message definition for {msgtype} ({topic}): {exc}") from exc
        spec = TopicSpec(topic, msgtype, msgdef, rihs01, list(qos))
        self.topics[topic] = spec
        if self._writer is not None:
            self._add_connection(spec)
        return spec

    def write(self, topic: str, timestamp_ns: int, data: bytes | memoryview) -> None:
        """Append one serialized message (receive time ``timestamp_ns``) to the open segment."""
        if not self.is_open:
            raise RecordingError("the bag is not open")
        if self._writer is not None and self.clock() - self._seg_opened_at >= self.segment_duration:
            self.close_segment()
        if self._writer is None:
            self._open_segment()
        assert self._writer is not None
        spec = self.topics[topic]
        self._writer.write(self._conns[topic], timestamp_ns, data)
        spec.count += 1
        spec.nbytes += len(data)
        self._seg_count += 1
        self._seg_start = min(self._seg_start, timestamp_ns)
        self._seg_end = max(self._seg_end, timestamp_ns)

    def maybe_rotate(self) -> bool:
        """Close the open segment if it is older than ``segment_duration`` (call from a timer)."""
        if self._writer is not None and self.clock() - self._seg_opened_at >= self.segment_duration:
            self.close_segment()
            return True
        return False

    def close(self) -> list[SegmentInfo]:
        """Close the open segment and write the final ``metadata.yaml``; returns the segments."""
        if not self.is_open:
            return self.segments
        try:
            self.close_segment()
        finally:
            self.is_open = False
            self.write_metadata()
            shutil.rmtree(self.run_dir / PARTIAL_DIR, ignore_errors=True)
        return self.segments

    def abort(self) -> None:
        """Stop without closing the open segment (its data is lost); earlier segments stay."""
        if self._writer is not None:
            try:
                self._writer.abort()
            finally:
                self._writer = None
        if self.is_open:
            self.is_open = False
            self.write_metadata()

    # --- accounting ----------------------------------------------------------------------------
    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics.values())

    @property
    def byte_count(self) -> int:
        return sum(t.nbytes for t in self.topics.values())

    @property
    def committed_count(self) -> int:
        """Messages in complete segments (what a crash now would keep)."""
        return sum(s.count for s in self.segments)

    def write_metadata(self) -> None:
        """Atomically replace ``metadata.yaml`` with the list of complete segments."""
        counts: dict[str, int] = {name: 0 for name in self.topics}
        # per-topic counts of complete segments only: total minus what the open segment holds
        for name, spec in self.topics.items():
            counts[name] = spec.count - self._open_counts.get(name, 0)
        meta = bag_metadata(
            self.storage,
            self.segments,
            [(t.topic, t.msgtype, t.qos, t.rihs01, counts[t.topic]) for t in self.topics.values()],
            self.custom_data,
        )
        write_text_atomic(self.run_dir / "metadata.yaml", dump_yaml(meta), fsync=self.fsync)

    # --- segments --------------------------------------------------------------------------------
    @property
    def _open_counts(self) -> dict[str, int]:
        if self._writer is None:
            return {}
        return {
            topic: self._writer.counts[conn.id] for topic, conn in self._conns.items()
        }

    def _add_connection(self, spec: TopicSpec) -> None:
        assert self._writer is not None
        self._conns[spec.topic] = self._writer.add_connection(
            spec.topic,
            spec.msgtype,
            msgdef=spec.msgdef,
            rihs01=spec.rihs01,
            offered_qos_profiles=spec.qos,
        )

    def _open_segment(self) -> None:
        index = self._next_index
        self._next_index += 1
        stem = Path(segment_name(self.run_dir, index, "")).name
        writer = Writer(
            self.run_dir / PARTIAL_DIR / stem, version=BAG_VERSION, storage_plugin=self.plugin
        )
        writer.open()
        self._writer = writer
        self._conns = {}
        for spec in self.topics.values():
            self._add_connection(spec)
        self._seg_opened_at = self.clock()
        self._seg_start = 2**63 - 1
        self._seg_end = 0
        self._seg_count = 0
        self._seg_stem = stem

    def close_segment(self) -> SegmentInfo | None:
        """Close the open segment, move it into the run folder and update ``metadata.yaml``."""
        writer = self._writer
        if writer is None:
            return None
        stem = self._seg_stem
        try:
            writer.close()
        except BaseException:
            self._writer = None
            raise
        self._writer = None
        self._conns = {}
        tmp_dir = self.run_dir / PARTIAL_DIR / stem
        final = self.run_dir / f"{stem}{self.suffix}"
        (tmp_dir / f"{stem}{self.suffix}").replace(final)
        if self.fsync:
            _fsync_path(final)
        shutil.rmtree(tmp_dir, ignore_errors=True)
        info = SegmentInfo(final.name, self._seg_start, self._seg_end, self._seg_count)
        self.segments.append(info)
        self.write_metadata()
        return info

"""Crash-safe rosbag2 writing with rosbags (no ROS imports): a run as a sequence of short segments.

rosbags' writers keep a file's index, summary and ``metadata.yaml`` in memory until ``close()``,
so a SIGKILL loses a single-file bag. Here a run folder is written as segment files of
``segment_duration`` seconds each. A segment is written by a normal rosbags ``Writer`` inside
``<run>/.partial/`` and, once closed (complete on disk, optionally fsync'ed), renamed into the run
folder as ``<run>_NNNNN.mcap`` (or ``.db3``); then the bag's ``metadata.yaml``, listing every
complete segment as one rosbag2 bag (several ``relative_file_paths``), is atomically replaced. So
at any instant the run folder is a readable bag holding everything but the open segment: a SIGKILL
loses at most one segment (plus what was still queued in the middleware). ``recover_bag`` rebuilds
``metadata.yaml`` from the segment files and marks the run as crashed. With ``compression="zstd"``
every mcap chunk is zstd-compressed by rosbags' storage plugin (storage-side compression, as
rosbag2's mcap storage does it); a clean stop may then merge the segments into one file
(``merge.py``). See docs/recording.md.

Speed: the segment files are written through rosbags' storage plugins (``Writer.STORAGE_PLUGINS``,
the storage protocol rosbags' ``Writer`` itself uses) rather than a ``Writer`` per segment, because
``Writer`` serializes its metadata and every connection's QoS with ruamel.yaml at each open and
close, which at two segments a second cost more CPU than the messages. The frequent rewrites of
``metadata.yaml`` are emitted as JSON (a subset of YAML that rosbag2's yaml-cpp and rosbags read);
the final one at a clean stop is block YAML for humans.
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from rosbags.interfaces import (
    Connection,
    ConnectionExtRosbag2,
    MessageDefinition,
    MessageDefinitionFormat,
    Qos,
)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.enums import CompressionMode
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.typesys.store import Typestore

from superb_experiments.recording.layout import (
    BAG_VERSION,
    COMPRESSIONS,
    PARTIAL_DIR,
    STORAGES,
    RecordingError,
    RunExistsError,
    SegmentInfo,
    TopicSpec,
    bag_metadata,
    check_compression,
    dump_json_yaml,
    dump_yaml,
    fsync_path,
    segment_name,
    write_text_atomic,
)


class _SegmentFile:
    """One segment being written: a rosbags storage plugin writing one .mcap/.db3 file."""

    def __init__(self, directory: Path, plugin: StoragePlugin, topics: dict[str, TopicSpec],
                 compression: CompressionMode = CompressionMode.NONE) -> None:
        directory.mkdir(parents=True)
        self.directory = directory
        self.storage = Writer.STORAGE_PLUGINS[plugin](directory, compression)
        self.conns: dict[str, Connection] = {}
        self.counts: dict[str, int] = {}
        self.msgtypes: set[str] = set()
        self.start_ns = 2**63 - 1
        self.end_ns = 0
        self.count = 0
        for spec in topics.values():
            self.add(spec)

    def add(self, spec: TopicSpec) -> None:
        conn = Connection(
            id=len(self.conns) + 1,
            topic=spec.topic,
            msgtype=spec.msgtype,
            msgdef=MessageDefinition(MessageDefinitionFormat.MSG, spec.msgdef),
            digest=spec.rihs01,
            msgcount=0,
            ext=ConnectionExtRosbag2(serialization_format="cdr",
                                     offered_qos_profiles=list(spec.qos)),
            owner=None,
        )
        if spec.msgtype not in self.msgtypes:
            self.storage.add_msgtype(conn)
            self.msgtypes.add(spec.msgtype)
        self.storage.add_connection(conn, spec.qos_text)
        self.conns[spec.topic] = conn
        self.counts[spec.topic] = 0

    def write(self, topic: str, timestamp_ns: int, data: bytes | memoryview) -> None:
        self.storage.write(self.conns[topic], timestamp_ns, data)
        self.counts[topic] += 1
        self.count += 1
        self.start_ns = min(self.start_ns, timestamp_ns)
        self.end_ns = max(self.end_ns, timestamp_ns)

    def close(self, storage: str, topics: dict[str, TopicSpec]) -> Path:
        """Finish the file (index, summary); returns its path."""
        info = SegmentInfo(self.storage.path.name, self.start_ns, self.end_ns, self.count)
        meta = bag_metadata(
            storage, [info],
            [(t, s.msgtype, s.qos, s.rihs01, self.counts.get(t, 0)) for t, s in topics.items()],
        )["rosbag2_bagfile_information"]
        self.storage.close(BAG_VERSION, json.dumps(meta))
        return Path(self.storage.path)

    def abort(self) -> None:
        self.storage.abort()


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
        compression: str = "none",
        segment_duration: float = 0.5,
        fsync: bool = True,
        custom_data: dict[str, str] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if storage not in STORAGES:
            raise RecordingError(f"unknown storage {storage!r}; use one of {sorted(STORAGES)}")
        problem = check_compression(storage, compression)
        if problem:
            raise RecordingError(problem)
        if segment_duration <= 0:
            raise RecordingError(f"segment_duration must be > 0 s, got {segment_duration}")
        self.run_dir = Path(run_dir)
        self.typestore = typestore
        self.storage = storage
        self.plugin, self.suffix = STORAGES[storage]
        self.compression = compression
        self.segment_duration = segment_duration
        self.fsync = fsync
        self.custom_data = dict(custom_data or {})
        self.clock = clock
        self.topics: dict[str, TopicSpec] = {}
        self.segments: list[SegmentInfo] = []
        self._seg: _SegmentFile | None = None
        self._seg_stem = ""
        self._seg_opened_at = 0.0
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
        spec.qos_text = dump_yaml(dump_qos_v9(spec.qos)).strip()
        self.topics[topic] = spec
        if self._seg is not None:
            self._seg.add(spec)
        return spec

    def write(self, topic: str, timestamp_ns: int, data: bytes | memoryview) -> None:
        """Append one serialized message (receive time ``timestamp_ns``) to the open segment."""
        if not self.is_open:
            raise RecordingError("the bag is not open")
        if self._seg is not None and self.clock() - self._seg_opened_at >= self.segment_duration:
            self.close_segment()
        if self._seg is None:
            self._open_segment()
        assert self._seg is not None
        spec = self.topics[topic]
        self._seg.write(topic, timestamp_ns, data)
        spec.count += 1
        spec.nbytes += len(data)

    def maybe_rotate(self) -> bool:
        """Close the open segment if it is older than ``segment_duration`` (call from a timer)."""
        if self._seg is not None and self.clock() - self._seg_opened_at >= self.segment_duration:
            self.close_segment()
            return True
        return False

    def close(self) -> list[SegmentInfo]:
        """Close the open segment and write the final ``metadata.yaml``; returns the segments."""
        if not self.is_open:
            return self.segments
        try:
            self.close_segment(update_metadata=False)
        finally:
            self.is_open = False
            self.write_metadata(final=True)
            shutil.rmtree(self.run_dir / PARTIAL_DIR, ignore_errors=True)
        return self.segments

    def abort(self) -> None:
        """Stop without closing the open segment (its data is lost); earlier segments stay."""
        seg, self._seg = self._seg, None
        if seg is not None:
            for topic, n in seg.counts.items():
                self.topics[topic].count -= n
            seg.abort()
        if self.is_open:
            self.is_open = False
            self.write_metadata(final=True)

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

    def write_metadata(self, final: bool = False) -> None:
        """Atomically replace ``metadata.yaml`` with the list of complete segments."""
        open_counts = self._seg.counts if self._seg is not None else {}
        meta = bag_metadata(
            self.storage,
            self.segments,
            [(t.topic, t.msgtype, t.qos, t.rihs01, t.count - open_counts.get(t.topic, 0))
             for t in self.topics.values()],
            self.custom_data,
        )
        text = dump_yaml(meta) if final else dump_json_yaml(meta)
        write_text_atomic(self.run_dir / "metadata.yaml", text, fsync=self.fsync)

    # --- segments --------------------------------------------------------------------------------
    def _open_segment(self) -> None:
        index = self._next_index
        self._next_index += 1
        self._seg_stem = segment_name(self.run_dir, index, "")
        self._seg = _SegmentFile(self.run_dir / PARTIAL_DIR / self._seg_stem, self.plugin,
                                 self.topics, COMPRESSIONS[self.compression])
        self._seg_opened_at = self.clock()

    def close_segment(self, update_metadata: bool = True) -> SegmentInfo | None:
        """Close the open segment, move it into the run folder and update ``metadata.yaml``."""
        seg, self._seg = self._seg, None
        if seg is None:
            return None
        try:
            produced = seg.close(self.storage, self.topics)
        except BaseException:
            for topic, n in seg.counts.items():  # not committed: do not count it
                self.topics[topic].count -= n
            raise
        final = self.run_dir / f"{self._seg_stem}{self.suffix}"
        produced.replace(final)
        if self.fsync:
            fsync_path(final)
        shutil.rmtree(seg.directory, ignore_errors=True)
        info = SegmentInfo(final.name, seg.start_ns, seg.end_ns, seg.count)
        self.segments.append(info)
        if update_metadata:
            self.write_metadata()
        return info

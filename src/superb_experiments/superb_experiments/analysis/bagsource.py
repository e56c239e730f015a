"""Open one recorded run (bag folder + run.yaml) and stream its typed messages.

Built on ``superb_experiments.recording.reader.open_run`` (the recorder's reader: type
registration of superb_msgs, clear ``BagError`` for missing, incomplete, truncated or corrupt
bags). This module adds what the analysis needs on top: topic matching under any namespace,
type checks, and a deserialized message stream whose every failure is a :class:`BagError`
naming the bag.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from superb_experiments.recording import reader as bagio
from superb_experiments.recording.reader import BagError

__all__ = ["BagError", "RunSource", "is_run_dir", "open_run", "typestore"]

# Relative topic names of docs/graph.md.
TOPIC_BLOCKS = "loadcell/blocks"
TOPIC_JOINTS = "joint_states"
TOPIC_SETPOINTS = "drive/setpoints"
TOPIC_METADATA = "experiment/metadata"

BLOCK_TYPE = "superb_msgs/msg/LoadCellBlock"
JOINT_TYPE = "sensor_msgs/msg/JointState"
METADATA_TYPE = "superb_msgs/msg/RunMetadata"


def typestore() -> Any:
    """Jazzy standard types plus every superb_msgs message (for writing synthetic bags)."""
    return bagio.run_typestore()


@dataclass
class RunSource:
    """An opened run: folder, metadata and the topics it holds (relative name -> bag topic)."""

    path: Path
    metadata: dict[str, Any]
    complete: bool
    topics: dict[str, str]
    msgtypes: dict[str, str]
    message_counts: dict[str, int]
    _reader: Any = field(default=None, repr=False)  # the open bagio reader, reused once

    @property
    def bag_dir(self) -> Path:
        return self.path

    def require(self, *rel_topics: str) -> None:
        missing = [t for t in rel_topics if t not in self.topics]
        if missing:
            raise BagError(f"{self.path}: missing topic(s) {', '.join(missing)} "
                           f"(bag has: {', '.join(sorted(self.msgtypes)) or 'no topics'})")
        empty = [t for t in rel_topics if self.message_counts.get(t, 0) == 0]
        if empty:
            raise BagError(f"{self.path}: topic(s) {', '.join(empty)} hold no messages")

    def messages(self, rel_topics: Sequence[str]) -> Iterator[tuple[str, int, Any]]:
        """(relative topic, bag timestamp ns, deserialized message) in bag time order."""
        wanted = {self.topics[t]: t for t in rel_topics if t in self.topics}
        reader, self._reader = self._reader, None
        if reader is None:
            reader = bagio.open_run(self.path)
        with reader:
            conns = [c for c in reader.connections if c.topic in wanted]
            if not conns:  # rosbags reads every connection when given none
                return
            deser = reader.typestore.deserialize_cdr
            for conn, stamp, raw in reader.messages(conns):
                try:
                    msg = deser(raw, conn.msgtype)
                except Exception as err:  # any decoding failure is corruption
                    raise BagError(f"{self.path}: corrupt {conn.msgtype} message on "
                                   f"{conn.topic} at t={stamp} ns: {err}") from err
                yield wanted[conn.topic], stamp, msg

    def close(self) -> None:
        if self._reader is not None:
            self._reader.close()
            self._reader = None


def _match_topics(bag_topics: dict[str, str]) -> dict[str, str]:
    """Relative names of docs/graph.md -> the bag's topic (any namespace; shortest wins)."""
    out: dict[str, str] = {}
    for rel in (TOPIC_BLOCKS, TOPIC_JOINTS, TOPIC_SETPOINTS, TOPIC_METADATA):
        cands = [t for t in bag_topics if t.lstrip("/") == rel or t.endswith("/" + rel)]
        if cands:
            out[rel] = min(cands, key=len)
    return out


def is_run_dir(path: Path) -> bool:
    """A run folder: a bag (metadata.yaml or segment files) and/or run.yaml."""
    if not path.is_dir():
        return False
    return ((path / "metadata.yaml").is_file() or (path / "run.yaml").is_file()
            or any(p.suffix in bagio.SEGMENT_SUFFIXES for p in path.iterdir()))


def open_run(path: str | Path) -> RunSource:
    """Open a run folder; raise :class:`BagError` on any problem (naming the bag)."""
    path = Path(path)
    reader = bagio.open_run(path)
    try:
        meta = dict(reader.run_metadata or {})
        complete = bool(reader.complete)
        bag_topics = {name: info.msgtype for name, info in reader.topics.items()}
        counts = {name: info.msgcount for name, info in reader.topics.items()}
        src = _check(path, meta, complete, bag_topics, counts)
    except BaseException:
        reader.close()
        raise
    src._reader = reader
    return src


def _check(path: Path, meta: dict[str, Any], complete: bool, bag_topics: dict[str, str],
           counts: dict[str, int]) -> RunSource:
    topics = _match_topics(bag_topics)
    expected = {TOPIC_BLOCKS: BLOCK_TYPE, TOPIC_JOINTS: JOINT_TYPE,
                TOPIC_SETPOINTS: JOINT_TYPE, TOPIC_METADATA: METADATA_TYPE}
    for rel, topic in topics.items():
        if bag_topics[topic] != expected[rel]:
            raise BagError(f"{path}: topic {topic} has type {bag_topics[topic]}, "
                           f"expected {expected[rel]}")
    rel_counts = {rel: counts.get(topic, 0) for rel, topic in topics.items()}
    return RunSource(path=path, metadata=meta, complete=complete, topics=topics,
                     msgtypes=bag_topics, message_counts=rel_counts)

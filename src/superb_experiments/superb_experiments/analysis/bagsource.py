"""Open one recorded run (bag folder + run.yaml) and stream its typed messages.

Built on ``superb_experiments.recording.reader.open_run`` (the recorder's reader: type
registration of superb_msgs, clear ``BagError`` for missing, incomplete, truncated or corrupt
bags). This module adds what the analysis needs on top: topic matching under any namespace, type
checks, and a decoded message stream whose every failure is a :class:`BagError` naming the bag.

Messages are decoded straight from their CDR bytes (:mod:`superb_experiments.analysis.cdr`, the
layout computed from the typestore's definitions, i.e. the ``.msg`` files) in windows of
``WINDOW`` messages: the messages of one topic in a window that share a shape (the usual case)
are decoded column-wise into numpy views, so no per-message deserializer runs. What comes out
has the attributes of the rosbags message (``msg.header.stamp.sec``, ``msg.fx``, ...) as
namedtuples; arrays are read-only. Types the decoder does not handle go through rosbags.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rosbags.interfaces import Nodetype

from superb_experiments.analysis.cdr import CdrError, Field, MessageLayout, UnsupportedLayout
from superb_experiments.recording import reader as bagio
from superb_experiments.recording.reader import BagError

__all__ = ["BagError", "RunSource", "is_run_dir", "layout", "open_run", "typestore"]

# Relative topic names of docs/graph.md.
TOPIC_BLOCKS = "loadcell/blocks"
TOPIC_JOINTS = "joint_states"
TOPIC_SETPOINTS = "drive/setpoints"
TOPIC_METADATA = "experiment/metadata"

BLOCK_TYPE = "superb_msgs/msg/LoadCellBlock"
JOINT_TYPE = "sensor_msgs/msg/JointState"
METADATA_TYPE = "superb_msgs/msg/RunMetadata"
#: Messages read ahead and decoded together (bounded memory: ~4 KB per load-cell block).
WINDOW = 256


def typestore() -> Any:
    """Jazzy standard types plus every superb_msgs message (for writing synthetic bags)."""
    return bagio.run_typestore()


def _fields(store: Any, msgtype: str) -> list[Field]:
    """The typestore's definition of ``msgtype`` (nested messages expanded) as cdr Fields."""
    out = []
    for name, desc in store.fielddefs[msgtype][1]:
        node, arg = desc
        if node == Nodetype.NAME:
            out.append(Field(name, "message", arg, fields=tuple(_fields(store, arg))))
        elif node == Nodetype.BASE:
            out.append(Field(name, "base", arg[0]))
        elif node in (Nodetype.ARRAY, Nodetype.SEQUENCE):
            sub, length = arg
            kind = "array" if node == Nodetype.ARRAY else "sequence"
            if sub[0] != Nodetype.BASE:
                raise UnsupportedLayout(f"{msgtype}.{name}: {kind} of messages")
            out.append(Field(name, kind, sub[1][0], length))
        else:
            raise UnsupportedLayout(f"{msgtype}.{name}: field node {node}")
    return out


_LAYOUTS: dict[tuple[int, str], MessageLayout | None] = {}


def layout(store: Any, msgtype: str) -> MessageLayout | None:
    """The CDR layout of ``msgtype`` in ``store`` (cached), None if the decoder cannot do it."""
    key = (id(store), msgtype)
    if key not in _LAYOUTS:
        try:
            _LAYOUTS[key] = MessageLayout(msgtype, _fields(store, msgtype))
        except (UnsupportedLayout, KeyError):
            _LAYOUTS[key] = None
    return _LAYOUTS[key]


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
        """(relative topic, bag timestamp ns, decoded message) in bag time order."""
        wanted = {self.topics[t]: t for t in rel_topics if t in self.topics}
        reader, self._reader = self._reader, None
        if reader is None:
            reader = bagio.open_run(self.path)
        with reader:
            conns = [c for c in reader.connections if c.topic in wanted]
            if not conns:  # rosbags reads every connection when given none
                return
            store = reader.typestore
            window: list[tuple[Any, int, bytes]] = []
            for item in reader.messages(conns):
                window.append(item)
                if len(window) >= WINDOW:
                    yield from self._decode_window(store, wanted, window)
                    window = []
            yield from self._decode_window(store, wanted, window)

    def _decode_window(self, store: Any, wanted: dict[str, str],
                       window: list[tuple[Any, int, bytes]]) -> list[tuple[str, int, Any]]:
        """The window's messages decoded, in order: each topic's at once."""
        by_conn: dict[int, list[int]] = {}  # id() of the connection: not hashable
        for i, (conn, _stamp, _raw) in enumerate(window):
            by_conn.setdefault(id(conn), []).append(i)
        out: list[Any] = [None] * len(window)
        for idx in by_conn.values():
            conn = window[idx[0]][0]
            raws = [window[i][2] for i in idx]
            lay = layout(store, conn.msgtype)
            try:
                if lay is not None:
                    msgs = lay.decode_many(raws)
                else:
                    msgs = [store.deserialize_cdr(r, conn.msgtype) for r in raws]
            except Exception as err:  # any decoding failure is corruption
                k = idx[err.index or 0] if isinstance(err, CdrError) else None
                at = f" at t={window[k][1]} ns" if k is not None else ""
                raise BagError(f"{self.path}: corrupt {conn.msgtype} message on "
                               f"{conn.topic}{at}: {err}") from err
            rel = wanted[conn.topic]
            for i, msg in zip(idx, msgs, strict=True):
                out[i] = (rel, window[i][1], msg)
        return out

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
        bag_topics = {name: info.msgtype or "" for name, info in reader.topics.items()}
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

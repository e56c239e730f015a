"""Open one recorded run (bag folder + run.yaml) and stream its typed messages.

Uses ``superb_experiments.bagio`` when it provides ``open_run``; until then (or when it does not
expose what the analysis needs) a small private reader built on ``rosbags.rosbag2.Reader`` with
our superb_msgs types registered from their .msg files. Every failure is a :class:`BagError`
naming the bag and what is wrong.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import yaml
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

try:  # the recorder engineer's module: share its error type when it exists
    from superb_experiments.bagio import BagError as _BagioError  # type: ignore[attr-defined]
except Exception:  # noqa: BLE001 - absent or incomplete module: use our own base
    _BagioError = RuntimeError  # type: ignore[misc,assignment]

# Relative topic names of docs/graph.md.
TOPIC_BLOCKS = "loadcell/blocks"
TOPIC_JOINTS = "joint_states"
TOPIC_SETPOINTS = "drive/setpoints"
TOPIC_METADATA = "experiment/metadata"

BLOCK_TYPE = "superb_msgs/msg/LoadCellBlock"
JOINT_TYPE = "sensor_msgs/msg/JointState"
METADATA_TYPE = "superb_msgs/msg/RunMetadata"


class BagError(_BagioError):
    """A bag cannot be analysed: missing, truncated, corrupt, or without a needed topic."""


def _msg_dirs() -> list[Path]:
    """Where the superb_msgs .msg files are: the installed share directory, else the source tree."""
    dirs: list[Path] = []
    env = os.environ.get("SUPERB_MSGS_DIR")
    if env:
        dirs.append(Path(env))
    try:
        from ament_index_python.packages import get_package_share_directory

        dirs.append(Path(get_package_share_directory("superb_msgs")) / "msg")
    except Exception:  # noqa: BLE001 - not installed or no ament index: try the source tree
        pass
    for parent in Path(__file__).resolve().parents:
        cand = parent / "src" / "superb_msgs" / "msg"
        if cand.is_dir():
            dirs.append(cand)
            break
        cand = parent / "superb_msgs" / "msg"
        if cand.is_dir():
            dirs.append(cand)
            break
    return [d for d in dirs if d.is_dir()]


@lru_cache(maxsize=1)
def typestore() -> Typestore:
    """Jazzy standard types plus every superb_msgs message, registered from the .msg files."""
    store = get_typestore(Stores.ROS2_JAZZY)
    dirs = _msg_dirs()
    if not dirs:
        raise BagError("cannot find the superb_msgs .msg files (set SUPERB_MSGS_DIR)")
    types: dict[str, Any] = {}
    for path in sorted(dirs[0].glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(), f"superb_msgs/msg/{path.stem}"))
    store.register(types)
    return store


@dataclass
class RunSource:
    """An opened run: folder, metadata and the topics it holds (relative name -> bag topic)."""

    path: Path
    bag_dir: Path
    metadata: dict[str, Any]
    topics: dict[str, str]
    msgtypes: dict[str, str]
    message_counts: dict[str, int]
    start_ns: int
    end_ns: int
    _reader: Reader | None = field(default=None, repr=False)

    def has(self, rel_topic: str) -> bool:
        return rel_topic in self.topics

    def require(self, *rel_topics: str) -> None:
        missing = [t for t in rel_topics if t not in self.topics]
        if missing:
            raise BagError(f"{self.bag_dir}: missing topic(s) {', '.join(missing)} "
                           f"(bag has: {', '.join(sorted(self.msgtypes)) or 'no topics'})")
        empty = [t for t in rel_topics if self.message_counts.get(t, 0) == 0]
        if empty:
            raise BagError(f"{self.bag_dir}: topic(s) {', '.join(empty)} hold no messages")

    def messages(self, rel_topics: Sequence[str]) -> Iterator[tuple[str, int, Any]]:
        """(relative topic, bag timestamp ns, deserialized message) in bag time order."""
        store = typestore()
        wanted = {self.topics[t]: t for t in rel_topics if t in self.topics}
        try:
            with Reader(self.bag_dir) as reader:
                conns = [c for c in reader.connections if c.topic in wanted]
                deser = store.deserialize_cdr
                for conn, stamp, raw in reader.messages(connections=conns):
                    try:
                        msg = deser(raw, conn.msgtype)
                    except Exception as err:  # noqa: BLE001 - any decoding failure is corruption
                        raise BagError(f"{self.bag_dir}: corrupt {conn.msgtype} message on "
                                       f"{conn.topic} at t={stamp} ns: {err}") from err
                    yield wanted[conn.topic], stamp, msg
        except BagError:
            raise
        except Exception as err:  # noqa: BLE001 - rosbags raises several types for bad files
            raise BagError(f"{self.bag_dir}: cannot read the bag (truncated or corrupt?): "
                           f"{type(err).__name__}: {err}") from err


def _match_topics(bag_topics: dict[str, str]) -> dict[str, str]:
    """Relative names of docs/graph.md -> the bag's topic (any namespace; shortest wins)."""
    out: dict[str, str] = {}
    for rel in (TOPIC_BLOCKS, TOPIC_JOINTS, TOPIC_SETPOINTS, TOPIC_METADATA):
        cands = [t for t in bag_topics if t.lstrip("/") == rel or t.endswith("/" + rel)]
        if cands:
            out[rel] = min(cands, key=len)
    return out


def find_bag_dir(path: Path) -> Path:
    """The rosbag2 folder of a run: ``path`` itself (metadata.yaml inside) or one level down."""
    if (path / "metadata.yaml").is_file():
        return path
    subs = [p for p in sorted(path.iterdir()) if (p / "metadata.yaml").is_file()] \
        if path.is_dir() else []
    if len(subs) == 1:
        return subs[0]
    raise BagError(f"{path}: not a rosbag2 bag folder (no metadata.yaml); "
                   "an interrupted recording may need reindexing")


def is_run_dir(path: Path) -> bool:
    return path.is_dir() and ((path / "metadata.yaml").is_file() or (path / "run.yaml").is_file())


def load_run_yaml(path: Path) -> dict[str, Any]:
    f = path / "run.yaml"
    if not f.is_file():
        return {}
    try:
        data = yaml.safe_load(f.read_text()) or {}
    except yaml.YAMLError as err:
        raise BagError(f"{f}: invalid YAML: {err}") from err
    if not isinstance(data, dict):
        raise BagError(f"{f}: expected a mapping at the top level")
    return data


def open_run(path: str | Path) -> RunSource:
    """Open a run folder (or a bare bag folder); raise :class:`BagError` on any problem."""
    path = Path(path)
    if not path.exists():
        raise BagError(f"{path}: no such run folder")
    bag_dir = find_bag_dir(path)
    meta = load_run_yaml(path) or load_run_yaml(bag_dir)
    try:
        with Reader(bag_dir) as reader:
            bag_topics = {c.topic: c.msgtype for c in reader.connections}
            counts: dict[str, int] = {}
            for c in reader.connections:
                counts[c.topic] = counts.get(c.topic, 0) + c.msgcount
            start, end = reader.start_time, reader.end_time
    except Exception as err:  # noqa: BLE001 - rosbags ReaderError and lower-level errors
        raise BagError(f"{bag_dir}: cannot open the bag (truncated or corrupt?): "
                       f"{type(err).__name__}: {err}") from err
    topics = _match_topics(bag_topics)
    expected = {TOPIC_BLOCKS: BLOCK_TYPE, TOPIC_JOINTS: JOINT_TYPE,
                TOPIC_SETPOINTS: JOINT_TYPE, TOPIC_METADATA: METADATA_TYPE}
    for rel, topic in topics.items():
        if bag_topics[topic] != expected[rel]:
            raise BagError(f"{bag_dir}: topic {topic} has type {bag_topics[topic]}, "
                           f"expected {expected[rel]}")
    rel_counts = {rel: counts.get(topic, 0) for rel, topic in topics.items()}
    return RunSource(path=path, bag_dir=bag_dir, metadata=meta, topics=topics,
                     msgtypes=bag_topics, message_counts=rel_counts, start_ns=start, end_ns=end)

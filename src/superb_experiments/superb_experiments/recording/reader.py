"""Read Super-B run bags with rosbags only (no ROS imports): the one entry point is ``open_run``.

A run folder ``bags/<campaign>/<run_id>/`` is a rosbag2 bag (``metadata.yaml`` plus one or more
segment files ``<run_id>_NNNNN.mcap`` or ``.db3``) with ``run.yaml`` beside it (see
docs/recording.md). The bags embed every message definition, so they read anywhere; our custom
``superb_msgs`` types are also registered from their ``.msg`` files (found through the ament index
when installed, else in the source tree), so bags written without definitions read too.

Stable API (the analysis builds on it)::

    from superb_experiments.recording.reader import open_run, BagError
    with open_run("bags/thesis/dof1_bal_1g6", required_topics=["loadcell/blocks"]) as run:
        run.run_metadata["campaign"]              # run.yaml as a dict ({} if absent)
        run.complete                              # False if the recording did not stop cleanly
        for conn, t_ns, raw in run.messages(topics=["loadcell/blocks"]): ...
        for t_ns, msg in run.read("loadcell/blocks"): ...   # deserialized, in time order

A run is either segments or, after a clean stop, one merged file ``<run_id>.mcap``
(``merge.py``); ``metadata.yaml`` lists a complete set at every instant, and ``open_run`` reads
it again if it was replaced while the bag was being opened.

``open_run`` raises ``BagError`` (message names the bag and what is wrong) for a missing path, a
folder that is not a bag, an incomplete bag (no ``metadata.yaml``: crashed recording; the message
gives the recovery command), truncated or corrupt files, and missing or empty required topics.
Errors found while iterating (a corrupt chunk) are raised as ``BagError`` too.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Generator, Iterable, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any, Literal

from rosbags.highlevel import AnyReader
from rosbags.interfaces import Connection
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

__all__ = [
    "SEGMENT_SUFFIXES",
    "BagError",
    "RunReader",
    "custom_types",
    "find_msg_dirs",
    "open_run",
    "run_typestore",
]

#: Storage file suffixes of a run's segments.
SEGMENT_SUFFIXES = (".mcap", ".db3")
#: Packages whose .msg files are registered by default.
CUSTOM_PACKAGES = ("superb_msgs",)


class BagError(Exception):
    """A run bag cannot be read as asked; the message names the bag and the problem."""


def _norm_topic(topic: str) -> str:
    return topic if topic.startswith("/") else "/" + topic


def find_msg_dirs(package: str) -> list[Path]:
    """Folders holding ``package``'s .msg files: installed (ament index) first, then source tree.

    The ament index is read from ``AMENT_PREFIX_PATH`` directly (no ROS import); the source tree
    fallback is ``src/<package>/msg`` next to this package's source folder.
    """
    found: list[Path] = []
    for prefix in filter(None, os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)):
        marker = Path(prefix, "share", "ament_index", "resource_index", "packages", package)
        msg_dir = Path(prefix, "share", package, "msg")
        if marker.exists() and msg_dir.is_dir():
            found.append(msg_dir)
    here = Path(__file__).resolve()
    for parent in here.parents[1:5]:
        candidate = parent / package / "msg"
        if candidate.is_dir() and candidate not in found:
            found.append(candidate)
    return found


def custom_types(packages: Iterable[str] = CUSTOM_PACKAGES) -> dict[str, Any]:
    """rosbags type definitions parsed from the .msg files of ``packages``."""
    types: dict[str, Any] = {}
    for package in packages:
        dirs = find_msg_dirs(package)
        if not dirs:
            raise BagError(
                f"cannot find the .msg files of {package!r} (not in AMENT_PREFIX_PATH, no source "
                "tree next to superb_experiments)"
            )
        for msg_file in sorted(dirs[0].glob("*.msg")):
            name = f"{package}/msg/{msg_file.stem}"
            types.update(get_types_from_msg(msg_file.read_text(encoding="utf-8"), name))
    return types


@functools.cache
def run_typestore() -> Typestore:
    """The ROS 2 Jazzy typestore plus our custom types (cached; do not mutate)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(custom_types())
    return store


def _bag_problem(path: Path) -> str | None:
    """Why ``path`` is not a readable rosbag2 folder, or None if it looks like one."""
    if not path.exists():
        return "no such file or folder"
    if not path.is_dir():
        return "not a folder (a run bag is a rosbag2 folder holding metadata.yaml)"
    if not (path / "metadata.yaml").is_file():
        segments = [p for p in path.iterdir() if p.suffix in SEGMENT_SUFFIXES]
        if segments or (path / ".partial").exists():
            return (
                "incomplete bag: no metadata.yaml (the recording crashed or is still running); "
                f"recover it with: ros2 run superb_experiments recover_bag {path}"
            )
        return "not a rosbag2 bag (no metadata.yaml, no segment files)"
    return None


def _load_run_yaml(path: Path) -> dict[str, Any]:
    run_yaml = path / "run.yaml"
    if not run_yaml.is_file():
        return {}
    from ruamel.yaml import YAML, YAMLError

    try:
        data = YAML(typ="safe").load(run_yaml.read_text(encoding="utf-8"))
    except (OSError, YAMLError) as exc:
        raise BagError(f"{path}: cannot read run.yaml: {exc}") from None
    return data if isinstance(data, dict) else {}


class RunReader(AnyReader):
    """An open ``rosbags.highlevel.AnyReader`` on one run, with run metadata and checked errors.

    Use it as a context manager (it is already open; leaving the block closes it).
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        super().__init__([path], default_typestore=run_typestore())
        self.run_metadata: dict[str, Any] = _load_run_yaml(path)

    @property
    def complete(self) -> bool:
        """True when the recorder stopped cleanly (a stop reason other than a crash)."""
        reason = str(self.run_metadata.get("stop_reason") or "")
        return bool(reason) and not reason.startswith("crashed")

    @property
    def topic_names(self) -> list[str]:
        """Topic names (with leading slash) present in the bag."""
        return sorted(self.topics)

    def connections_for(self, topics: Sequence[str]) -> list[Connection]:
        """Connections of ``topics`` (names with or without leading slash); BagError if absent."""
        wanted = {_norm_topic(t) for t in topics}
        conns = [c for c in self.connections if c.topic in wanted]
        missing = wanted - {c.topic for c in conns}
        if missing:
            raise BagError(
                f"{self.path}: missing topic(s) {sorted(missing)}; bag has {self.topic_names}"
            )
        return conns

    def messages(  # type: ignore[override]
        self,
        connections: Sequence[Connection] = (),
        start: int | None = None,
        stop: int | None = None,
        *,
        topics: Sequence[str] | None = None,
    ) -> Generator[tuple[Connection, int, bytes], None, None]:
        """(connection, receive time ns, raw CDR) in time order; ``topics`` filters by name."""
        if topics is not None:
            connections = [*connections, *self.connections_for(topics)]
        try:
            yield from super().messages(connections, start, stop)
        except BagError:
            raise
        except Exception as exc:  # rosbags raises several types for corrupt data
            raise BagError(f"{self.path}: corrupt or truncated data while reading: {exc}") from exc

    def read(
        self, topic: str, start: int | None = None, stop: int | None = None
    ) -> Generator[tuple[int, Any], None, None]:
        """(receive time ns, deserialized message) of one topic, in time order."""
        for conn, t_ns, raw in self.messages(start=start, stop=stop, topics=[topic]):
            try:
                msg = self.deserialize(raw, conn.msgtype)
            except Exception as exc:
                raise BagError(
                    f"{self.path}: cannot deserialize a {conn.msgtype} on {conn.topic} at "
                    f"t={t_ns} ns: {exc}"
                ) from exc
            yield t_ns, msg

    def __enter__(self) -> RunReader:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> Literal[False]:
        if self.stack is not None:
            self.close()
        return False


def _metadata_identity(bag: Path) -> tuple[int, int] | None:
    try:
        st = (bag / "metadata.yaml").stat()
    except OSError:
        return None
    return st.st_ino, st.st_mtime_ns


def open_run(path: str | os.PathLike[str], *, required_topics: Sequence[str] = ()) -> RunReader:
    """Open and check the run bag at ``path``; every problem is a ``BagError`` naming the bag.

    ``required_topics`` must be present with at least one message each.
    """
    bag = Path(path)
    problem = _bag_problem(bag)
    if problem:
        raise BagError(f"{bag}: {problem}")
    for attempt in range(3):
        before = _metadata_identity(bag)
        try:
            reader = RunReader(bag)
            reader.open()
            break
        except BagError:
            raise
        except Exception as exc:
            if attempt < 2 and _metadata_identity(bag) != before:
                continue  # metadata.yaml replaced meanwhile (a merge committing): read it again
            raise BagError(f"{bag}: cannot open bag (truncated or corrupt?): {exc}") from exc
    try:
        if required_topics:
            topics = reader.topics
            for topic in required_topics:
                info = topics.get(_norm_topic(topic))
                if info is None:
                    raise BagError(
                        f"{bag}: missing topic {_norm_topic(topic)}; bag has {reader.topic_names}"
                    )
                if info.msgcount == 0:
                    raise BagError(f"{bag}: topic {_norm_topic(topic)} has no messages")
    except BaseException:
        reader.close()
        raise
    return reader

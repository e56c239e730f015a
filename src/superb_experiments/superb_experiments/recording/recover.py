"""Recover a run bag after a crash: ``recover_bag PATH [--json] [--delete-partial]``.

The recorder keeps ``metadata.yaml`` current after every complete segment, so a crashed run is
usually readable as is; this command makes it whole and honest: it checks every segment file,
rebuilds ``metadata.yaml`` from the segments that read, reports (and with ``--delete-partial``
removes) the incomplete segment that was open at the crash, appends a final
``experiment/metadata`` message whose stop reason says the run crashed and was recovered, and
updates ``run.yaml`` the same way. A merge interrupted by the crash is settled first
(``merge.settle_merge``: undone before its commit point, finished after it). Uses rosbags only
(runs without ROS). Idempotent.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from rosbags.interfaces import ConnectionExtRosbag2
from rosbags.rosbag2 import Reader, Writer
from ruamel.yaml import YAML

from superb_experiments.recording.layout import (
    BAG_VERSION,
    PARTIAL_DIR,
    STORAGES,
    SegmentInfo,
    bag_metadata,
    dump_yaml,
    segment_index,
    segment_name,
    write_text_atomic,
)
from superb_experiments.recording.merge import is_merged_name, settle_merge
from superb_experiments.recording.reader import run_typestore

METADATA_TOPIC = "/experiment/metadata"
RUN_METADATA = "superb_msgs/msg/RunMetadata"


@dataclass
class Recovery:
    """What ``recover`` found and did."""

    path: str
    kept: list[str] = field(default_factory=list)
    dropped: list[dict[str, Any]] = field(default_factory=list)
    messages: int = 0
    topics: dict[str, int] = field(default_factory=dict)
    last_message_ns: int = 0
    stop_reason: str = ""
    merge: list[str] = field(default_factory=list)


def _segments(run_dir: Path) -> list[Path]:
    """The run's bag files: its merged file (index -1) and segments, in order."""
    found = [(-1 if is_merged_name(run_dir, p.name) else segment_index(run_dir, p.name), p)
             for p in run_dir.iterdir() if p.is_file()]
    return [p for i, p in sorted((i, p) for i, p in found if i is not None)]


def recover(run_dir: Path, delete_partial: bool = False) -> Recovery:
    """Rebuild ``run_dir``'s metadata from its complete segments; see the module docstring."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise FileNotFoundError(f"{run_dir}: not a folder")
    result = Recovery(str(run_dir))
    result.merge = settle_merge(run_dir)  # an interrupted merge: undone or finished first
    infos: list[SegmentInfo] = []
    topics: dict[str, list[Any]] = {}  # name -> [type, qos, digest, count]
    last_meta: bytes | None = None
    suffixes = set()
    for path in _segments(run_dir):
        try:
            with Reader(path) as reader:
                count = reader.message_count
                for conn in reader.connections:
                    ext = conn.ext
                    qos = ext.offered_qos_profiles if isinstance(ext, ConnectionExtRosbag2) else []
                    entry = topics.setdefault(conn.topic, [conn.msgtype, qos, conn.digest, 0])
                    entry[3] += conn.msgcount
                    if conn.topic == METADATA_TOPIC and conn.msgcount:
                        for _, _, raw in reader.messages([conn]):
                            last_meta = bytes(raw)
                start, end = (reader.start_time, reader.end_time - 1) if count else (0, 0)
        except Exception as exc:  # a segment that does not read is dropped, and said so
            result.dropped.append({"file": path.name, "bytes": path.stat().st_size,
                                   "why": f"unreadable: {exc}"})
            path.rename(path.with_name(path.name + ".corrupt"))
            continue
        suffixes.add(path.suffix)
        infos.append(SegmentInfo(path.name, start, end, count))
        result.kept.append(path.name)
    partial = run_dir / PARTIAL_DIR
    if partial.is_dir():
        for item in sorted(partial.rglob("*")):
            if item.is_file() and item.suffix in (".mcap", ".db3"):
                result.dropped.append({"file": str(item.relative_to(run_dir)),
                                       "bytes": item.stat().st_size,
                                       "why": "incomplete segment open at the crash"})
        if delete_partial:
            shutil.rmtree(partial)
    if len(suffixes) > 1:
        raise ValueError(f"{run_dir}: segments of mixed storage {sorted(suffixes)}")
    storage = "sqlite3" if suffixes == {".db3"} else "mcap"

    run_yaml = run_dir / "run.yaml"
    run_doc: dict[str, Any] = {}
    if run_yaml.is_file():
        loaded = YAML(typ="safe").load(run_yaml.read_text(encoding="utf-8"))
        run_doc = loaded if isinstance(loaded, dict) else {}
    reason = str(run_doc.get("stop_reason") or "")
    if not reason:  # a clean stop keeps its reason; an earlier recovery keeps its own
        reason = (f"crashed (recovered by recover_bag: {len(result.kept)} segments kept, "
                  f"{len(result.dropped)} dropped)")
    result.stop_reason = reason

    # a final metadata message carrying the stop reason, unless one with it is there already
    ts = run_typestore()
    meta: Any = ts.deserialize_cdr(last_meta, RUN_METADATA) if last_meta else None
    if infos and meta is not None and not meta.stop_reason:
        meta.stop_reason = reason
        index = max(segment_index(run_dir, i.name) or 0 for i in infos) + 1
        t_ns = max(i.end_ns for i in infos) + 1
        name = _write_metadata_segment(run_dir, storage, index, t_ns,
                                       bytes(ts.serialize_cdr(meta, RUN_METADATA)),
                                       topics.get(METADATA_TOPIC))
        infos.append(SegmentInfo(name, t_ns, t_ns, 1))
        result.kept.append(name)
        topics.setdefault(METADATA_TOPIC, [RUN_METADATA, [], ts.hash_rihs01(RUN_METADATA), 0])
        topics[METADATA_TOPIC][3] += 1

    custom = {"campaign": str(run_doc.get("campaign", "")), "run_id": run_dir.name}
    meta_doc = bag_metadata(storage, infos,
                            [(n, t, q, d, c) for n, (t, q, d, c) in topics.items()], custom)
    write_text_atomic(run_dir / "metadata.yaml", dump_yaml(meta_doc), fsync=True)
    result.messages = sum(i.count for i in infos)
    result.topics = {n: v[3] for n, v in topics.items()}
    result.last_message_ns = max((i.end_ns for i in infos if i.count), default=0)

    run_doc.update(
        stop_reason=reason,
        message_counts=result.topics,
        segments=[i.name for i in infos],
        recovered={"time": datetime.now(UTC).isoformat(), "kept": result.kept,
                   "dropped": result.dropped},
    )
    write_text_atomic(run_yaml, dump_yaml(run_doc), fsync=True)
    return result


def _write_metadata_segment(run_dir: Path, storage: str, index: int, t_ns: int, data: bytes,
                            existing: list[Any] | None) -> str:
    plugin, suffix = STORAGES[storage]
    stem = Path(segment_name(run_dir, index, "")).name
    tmp = run_dir / PARTIAL_DIR / f"recover-{stem}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.parent.mkdir(exist_ok=True)
    ts = run_typestore()
    qos = existing[1] if existing else []
    with Writer(tmp, version=BAG_VERSION, storage_plugin=plugin) as writer:
        conn = writer.add_connection(METADATA_TOPIC, RUN_METADATA, typestore=ts,
                                     offered_qos_profiles=qos)
        writer.write(conn, t_ns, data)
    produced = next(tmp.glob(f"*{suffix}"))
    final = run_dir / f"{stem}{suffix}"
    produced.replace(final)
    shutil.rmtree(tmp, ignore_errors=True)
    if not any((run_dir / PARTIAL_DIR).iterdir()):
        (run_dir / PARTIAL_DIR).rmdir()
    return final.name


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="recover_bag",
        description="Make a crashed run bag whole: rebuild metadata.yaml from the complete "
        "segments, report what was lost, mark the run as crashed (docs/recording.md).",
    )
    parser.add_argument("path", type=Path, help="run folder bags/<campaign>/<run_id>")
    parser.add_argument("--delete-partial", action="store_true",
                        help="remove the incomplete segment left by the crash")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    args = parser.parse_args(argv)
    try:
        result = recover(args.path, delete_partial=args.delete_partial)
    except (OSError, ValueError) as exc:
        print(f"recover_bag: {exc}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(result.__dict__, indent=2))
    else:
        print(f"{result.path}: {result.messages} messages in {len(result.kept)} segments kept")
        for topic, count in sorted(result.topics.items()):
            print(f"  {topic}: {count}")
        for d in result.dropped:
            print(f"  dropped {d['file']} ({d['bytes']} bytes): {d['why']}")
        for note in result.merge:
            print(f"  {note}")
        print(f"  stop reason: {result.stop_reason}")
    return 0 if result.kept else 1


if __name__ == "__main__":
    sys.exit(main())

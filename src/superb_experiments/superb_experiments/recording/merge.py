"""Merge a run's segments into one bag file, verified first: ``merge_bag RUN... [--json]``.

The recorder writes a run as short segment files (crash safety, ``writer.py``); for Foxglove and
``ros2 bag`` one file per run is handier. After a clean stop the recorder runs this module in a
child process (``merge_jobs.BackgroundMerges``); ``merge_bag`` does the same by hand. No ROS
imports.

Steps, each safe to interrupt at any instant:

1. every message of the segments (read through the bag's ``metadata.yaml``, in time order) is
   written to ``.merge/<run_id>/<run_id>.mcap`` (same storage, compression as asked);
2. the new file is read back in full: the message count and the sum of the messages' CRC-32 per
   topic must equal those read from the segments, the counts those of ``metadata.yaml``, and the
   time span the segments'; otherwise the merge is refused and the segments stay;
3. the file is moved to ``<run>/<run_id>.mcap`` and ``metadata.yaml`` atomically replaced by one
   listing only it: **this is the commit point**;
4. ``run.yaml`` gets ``segments: [<run_id>.mcap]`` and ``merge: {state: done, ...}``, then the
   segment files and ``.merge/`` are deleted.

At every instant ``metadata.yaml`` lists a complete set of files (the segments before step 3,
the merged file after), so readers never see half a merge. ``settle_merge`` (used by
``merge_bag`` and ``recover_bag``) finishes an interrupted one: before the commit point it rolls
back (removes ``.merge/`` and an uncommitted merged file), after it rolls forward (removes the
leftover segments, completes ``run.yaml``).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import sys
import time
import zlib
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from rosbags.interfaces import Connection, ConnectionExtRosbag2
from rosbags.rosbag2 import Reader, Writer
from rosbags.rosbag2.metadata import dump_qos_v9
from ruamel.yaml import YAML

from superb_experiments.recording.layout import (
    BAG_VERSION,
    COMPRESSIONS,
    PARTIAL_DIR,
    STORAGES,
    SegmentInfo,
    bag_metadata,
    check_compression,
    dump_yaml,
    segment_index,
    write_text_atomic,
)

MERGE_DIR = ".merge"
#: Stop reasons of faults: the recorder keeps such runs as segments (docs/recording.md).
FAULT_PREFIXES = ("aborted", "disk full", "crashed")


class MergeError(Exception):
    """The run cannot be merged (message says why); its segments are untouched."""


@dataclass
class MergeResult:
    """What ``merge_run`` did; ``state`` is ``done``, ``already merged`` or ``failed``."""

    path: str
    state: str
    file: str = ""
    segments: int = 0
    messages: int = 0
    bytes_before: int = 0
    bytes_after: int = 0
    seconds: float = 0.0
    compression: str = ""
    why: str = ""
    notes: list[str] = field(default_factory=list)


def merged_name(run_dir: Path, suffix: str) -> str:
    """The merged file of ``run_dir``: ``<run_id>.mcap`` (or ``.db3``)."""
    return f"{run_dir.name}{suffix}"


def is_merged_name(run_dir: Path, name: str) -> bool:
    return name in (merged_name(run_dir, s) for _, s in STORAGES.values())


def is_fault(stop_reason: str) -> bool:
    """True for the stop reasons of a fault (the recorder does not merge such runs)."""
    return not stop_reason or stop_reason.startswith(FAULT_PREFIXES)


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def load_yaml(path: Path) -> dict[str, Any]:
    if not path.is_file():
        return {}
    loaded = YAML(typ="safe").load(path.read_text(encoding="utf-8"))
    return loaded if isinstance(loaded, dict) else {}


def _bag_info(run_dir: Path) -> dict[str, Any]:
    info = load_yaml(run_dir / "metadata.yaml").get("rosbag2_bagfile_information")
    if not isinstance(info, dict):
        raise MergeError(f"{run_dir}: no readable metadata.yaml (not a bag, or crashed: "
                         f"recover_bag first)")
    return info


def _digest(messages: Any) -> tuple[dict[str, list[int]], int, int]:
    """Per topic [count, sum of CRC-32 mod 2**64] of ``(conn, t, raw)``, and the time span."""
    per_topic: dict[str, list[int]] = {}
    start, end = 2**63 - 1, 0
    for conn, t_ns, raw in messages:
        entry = per_topic.setdefault(conn.topic, [0, 0])
        entry[0] += 1
        entry[1] = (entry[1] + zlib.crc32(raw)) % 2**64
        start, end = min(start, t_ns), max(end, t_ns)
    return per_topic, start, end


def settle_merge(run_dir: Path) -> list[str]:
    """Finish a merge that was interrupted (see the module docstring); returns what was done."""
    run_dir = Path(run_dir)
    notes: list[str] = []
    if (run_dir / MERGE_DIR).exists():
        shutil.rmtree(run_dir / MERGE_DIR)
        notes.append(f"incomplete merge in {MERGE_DIR}/ removed")
    info = load_yaml(run_dir / "metadata.yaml").get("rosbag2_bagfile_information")
    if not isinstance(info, dict):
        return notes  # not a bag (yet): nothing of a merge to settle
    listed = list(info.get("relative_file_paths") or [])
    merged = [p for p in run_dir.iterdir() if p.is_file() and is_merged_name(run_dir, p.name)]
    committed = len(listed) == 1 and is_merged_name(run_dir, listed[0])
    if committed:
        leftovers = [p for p in run_dir.iterdir()
                     if p.is_file() and segment_index(run_dir, p.name) is not None]
        for p in leftovers:
            p.unlink()
        if leftovers:
            notes.append(f"merge committed: removed {len(leftovers)} leftover segment files")
        run_yaml = run_dir / "run.yaml"
        doc = load_yaml(run_yaml)
        if doc and (doc.get("merge") or {}).get("state") != "done":
            doc["segments"] = listed
            doc["merge"] = {**(doc.get("merge") or {}), "state": "done", "file": listed[0],
                            "settled": "run.yaml completed after an interrupted merge"}
            write_text_atomic(run_yaml, dump_yaml(doc), fsync=True)
            notes.append("merge committed: run.yaml completed")
    elif merged and listed and all((run_dir / f).is_file() for f in listed):
        for p in merged:  # not listed by metadata.yaml: not committed, the segments stand
            p.unlink()
            notes.append(f"uncommitted merged file {p.name} removed (the segments are complete)")
    return notes


def merge_run(run_dir: Path, *, compression: str | None = None, fsync: bool = True,
              min_free_mb: float = 0.0) -> MergeResult:
    """Merge the segments of ``run_dir`` into one verified file; MergeError if it cannot.

    ``compression``: ``none`` or ``zstd``; None = the recorder's setting in ``run.yaml``.
    """
    t0 = time.monotonic()
    run_dir = Path(run_dir)
    if (run_dir / PARTIAL_DIR).exists():
        raise MergeError(f"{run_dir}: {PARTIAL_DIR}/ exists: still recording, or crashed "
                         "(recover_bag first)")
    notes = settle_merge(run_dir)
    info = _bag_info(run_dir)
    files = list(info.get("relative_file_paths") or [])
    storage = str(info.get("storage_identifier", "mcap"))
    if storage not in STORAGES:
        raise MergeError(f"{run_dir}: unknown storage {storage!r}")
    plugin, suffix = STORAGES[storage]
    target = run_dir / merged_name(run_dir, suffix)
    result = MergeResult(str(run_dir), "done", target.name, notes=notes)
    if files == [target.name]:
        result.state = "already merged"
        return result
    if not files or any(segment_index(run_dir, f) is None for f in files):
        raise MergeError(f"{run_dir}: metadata.yaml lists {files}, not segments of this run")
    run_doc = load_yaml(run_dir / "run.yaml")
    if compression is None:
        compression = str((run_doc.get("recorder") or {}).get("compression") or "none")
    problem = check_compression(storage, compression)
    if problem:
        raise MergeError(problem)
    result.compression = compression
    result.segments = len(files)
    result.bytes_before = sum((run_dir / f).stat().st_size for f in files)
    free = shutil.disk_usage(run_dir).free / 1e6
    if free - result.bytes_before / 1e6 < min_free_mb:
        raise MergeError(f"{run_dir}: {free:.0f} MB free, the merge needs "
                         f"{result.bytes_before / 1e6:.0f} MB plus min_free_mb={min_free_mb:g}")
    expected = {e["topic_metadata"]["name"]: int(e["message_count"])
                for e in info.get("topics_with_message_count", [])}

    work = run_dir / MERGE_DIR / run_dir.name
    work.mkdir(parents=True)
    try:
        storage_writer = Writer.STORAGE_PLUGINS[plugin](work, COMPRESSIONS[compression])
        conns: dict[str, Connection] = {}

        def copied() -> Any:  # segment by segment (one open file at a time), each in time order
            for name in files:
                with Reader(run_dir / name) as reader:
                    _add_connections(storage_writer, reader.connections, conns)
                    for conn, t_ns, raw in reader.messages():
                        out = conns[conn.topic]
                        storage_writer.write(out, t_ns, raw)
                        yield out, t_ns, raw

        try:
            source, start, end = _digest(copied())
            counts = {t: source.get(t, [0, 0])[0] for t in conns}
            topics = [(c.topic, c.msgtype, _qos(c), c.digest, counts[c.topic])
                      for c in conns.values()]
            info_one = SegmentInfo(target.name, start, end, sum(counts.values()))
            meta = bag_metadata(storage, [info_one], topics, info.get("custom_data"))
            _keep_topic_metadata(meta, info)
            storage_writer.close(BAG_VERSION, json.dumps(meta["rosbag2_bagfile_information"]))
        except BaseException:
            storage_writer.abort()
            raise
        produced = Path(storage_writer.path)
        if fsync:
            _fsync(produced)
        with Reader(produced) as check:
            written, w_start, w_end = _digest(check.messages())
        _verify(run_dir, expected, source, written, (start, end), (w_start, w_end))
        # commit: the verified file into the run folder, then metadata.yaml naming only it
        produced.replace(target)
        if fsync:
            _fsync(target)
        write_text_atomic(run_dir / "metadata.yaml", dump_yaml(meta), fsync=fsync)
    except BaseException:
        shutil.rmtree(run_dir / MERGE_DIR, ignore_errors=True)
        raise
    result.messages = info_one.count
    result.bytes_after = target.stat().st_size
    result.seconds = round(time.monotonic() - t0, 3)
    if run_doc:
        run_doc["segments"] = [target.name]
        run_doc["merge"] = {k: v for k, v in asdict(result).items()
                            if k not in ("path", "notes", "why")}
        run_doc["merge"]["verified"] = "count and CRC-32 sum per topic, time span"
        write_text_atomic(run_dir / "run.yaml", dump_yaml(run_doc), fsync=fsync)
    for name in files:
        (run_dir / name).unlink(missing_ok=True)
    shutil.rmtree(run_dir / MERGE_DIR, ignore_errors=True)
    return result


def _keep_topic_metadata(meta: dict[str, Any], info: dict[str, Any]) -> None:
    """The segments' type hashes and offered QoS, as their metadata.yaml lists them (the mcap
    files carry no type hash)."""
    original = {e["topic_metadata"]["name"]: e["topic_metadata"]
                for e in info.get("topics_with_message_count", [])}
    for entry in meta["rosbag2_bagfile_information"]["topics_with_message_count"]:
        old = original.get(entry["topic_metadata"]["name"])
        if old:
            for key in ("type_description_hash", "offered_qos_profiles"):
                if key in old:
                    entry["topic_metadata"][key] = old[key]


def _qos(conn: Connection) -> list[Any]:
    ext = conn.ext
    return list(ext.offered_qos_profiles) if isinstance(ext, ConnectionExtRosbag2) else []


def _add_connections(storage_writer: Any, connections: Sequence[Connection],
                     out: dict[str, Connection]) -> None:
    """Add the topics not in ``out`` yet to the new file (ids from 1, in the order met), with
    their type definitions and QoS."""
    msgtypes = {c.msgtype for c in out.values()}
    for conn in connections:
        if conn.topic in out:
            continue
        new = Connection(id=len(out) + 1, topic=conn.topic, msgtype=conn.msgtype,
                         msgdef=conn.msgdef, digest=conn.digest, msgcount=0,
                         ext=ConnectionExtRosbag2("cdr", _qos(conn)), owner=None)
        if conn.msgtype not in msgtypes:
            storage_writer.add_msgtype(new)
            msgtypes.add(conn.msgtype)
        storage_writer.add_connection(new, dump_yaml(dump_qos_v9(_qos(conn))).strip())
        out[conn.topic] = new


def _verify(run_dir: Path, expected: dict[str, int], source: dict[str, list[int]],
            written: dict[str, list[int]], span: tuple[int, int], w_span: tuple[int, int]
            ) -> None:
    """MergeError unless the written file holds exactly what the segments held."""
    problems = []
    for topic in sorted(set(expected) | set(source) | set(written)):
        want = expected.get(topic, 0)
        got_in, got_out = source.get(topic, [0, 0]), written.get(topic, [0, 0])
        if got_in[0] != want:
            problems.append(f"{topic}: segments hold {got_in[0]}, metadata.yaml says {want}")
        if got_out != got_in:
            problems.append(f"{topic}: merged file holds {got_out[0]} messages (CRC sum "
                            f"{got_out[1]:#x}), segments {got_in[0]} ({got_in[1]:#x})")
    if sum(v[0] for v in source.values()) and w_span != span:
        problems.append(f"time span {w_span} != segments' {span}")
    if problems:
        raise MergeError(f"{run_dir}: merged file not verified, segments kept: "
                         + "; ".join(problems))


def record_failure(run_dir: Path, why: str) -> None:
    """Note a failed merge in ``run.yaml`` (the segments stay the bag)."""
    run_yaml = Path(run_dir) / "run.yaml"
    doc = load_yaml(run_yaml)
    if doc:
        doc["merge"] = {"state": "failed", "why": why}
        write_text_atomic(run_yaml, dump_yaml(doc), fsync=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="merge_bag",
        description="Merge the segments of cleanly recorded runs into one verified bag file "
        "<run_id>.mcap each (the segments are removed only after the file has been read back "
        "and matches them); finish or undo an interrupted merge (docs/recording.md).")
    parser.add_argument("runs", nargs="+", type=Path, help="run folders bags/<campaign>/<run_id>")
    parser.add_argument("--compression", choices=sorted(COMPRESSIONS),
                        help="of the merged file (default: the recorder's, from run.yaml)")
    parser.add_argument("--min-free-mb", type=float, default=0.0,
                        help="refuse unless this much space stays free after the merge")
    parser.add_argument("--no-fsync", action="store_true", help="do not fsync the new files")
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    parser.add_argument("--background", action="store_true",
                        help="(the recorder's child) lower priority, ignore SIGINT, note a "
                        "failure in run.yaml")
    args = parser.parse_args(argv)
    if args.background:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        os.nice(10)
    results, code = [], 0
    for run_dir in args.runs:
        try:
            result = merge_run(run_dir, compression=args.compression,
                               fsync=not args.no_fsync, min_free_mb=args.min_free_mb)
        except (OSError, MergeError, ValueError) as exc:
            result, code = MergeResult(str(run_dir), "failed", why=str(exc)), 1
            if args.background:
                record_failure(run_dir, str(exc))
        except Exception as exc:  # a segment rosbags cannot read: say so, keep the segments
            result, code = MergeResult(str(run_dir), "failed", why=f"cannot read: {exc}"), 1
            if args.background:
                record_failure(run_dir, result.why)
        results.append(result)
        if not args.json:
            line = f"{result.path}: {result.state}"
            if result.state == "done":
                line += (f" -> {result.file}: {result.messages} messages from {result.segments} "
                         f"segments, {result.bytes_before / 1e6:.1f} -> "
                         f"{result.bytes_after / 1e6:.1f} MB ({result.compression}), "
                         f"{result.seconds:.2f} s")
            line += "".join(f"; {n}" for n in result.notes)
            out = sys.stderr if result.why else sys.stdout
            out.write(line + (f": {result.why}" if result.why else "") + "\n")
    if args.json:
        sys.stdout.write(json.dumps([asdict(r) for r in results], indent=2) + "\n")
    return code


if __name__ == "__main__":
    sys.exit(main())

"""Export recorded runs as per-sample tables (Parquet or CSV), streamed with bounded memory.

One pass over the bag (``analysis.bagsource``: messages decoded straight from their CDR bytes):
load-cell blocks become one row per sample, ``joint_states`` one row per message,
``drive/setpoints`` one row per SYNC cycle (k cycles per message, cycle j at
``stamp + j / setpoint_rate``). Rows are buffered up to ``row_group`` samples and written as one
Parquet row group (or CSV chunk), so memory does not grow with the length of the run.
Output of a run, under ``out/<run_id>/``: ``loadcells``, ``joint_states``, ``setpoints`` (when
recorded) and ``run.json`` (the run metadata); of a campaign, under ``out/<campaign>/``: the runs'
folders plus ``runs`` (one row per run: status, counts, flattened metadata).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from superb_experiments.analysis.bagsource import (
    TOPIC_BLOCKS,
    TOPIC_JOINTS,
    TOPIC_METADATA,
    TOPIC_SETPOINTS,
    BagError,
    RunSource,
    is_run_dir,
    open_run,
)
from superb_experiments.export.rows import JointRows, LoadCellRows
from superb_experiments.export.tables import (
    FORMATS,
    Column,
    TableWriter,
    loadcell_columns,
)

__all__ = ["ExportOptions", "ExportResult", "export_campaign", "export_run", "runs_table"]

#: progress(run id, messages done, messages in the run)
Progress = Callable[[str, int, int], None]


@dataclass
class ExportOptions:
    fmt: str = "parquet"
    setpoint_rate: float = 1000.0  # Hz between the cycles batched in one drive/setpoints message
    row_group: int = 1 << 17       # load-cell samples per row group / CSV chunk (~13 s at 10 kHz)
    overwrite: bool = False


@dataclass
class ExportResult:
    """What was written for one run."""

    run_id: str
    campaign: str
    path: Path                     # the run's output folder
    files: dict[str, Path]         # table name -> file
    rows: dict[str, int]           # table name -> rows written
    metadata: dict[str, Any] = field(repr=False, default_factory=dict)


def _flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key + "_"))
        else:
            out[key] = v
    return out


def run_metadata(src: RunSource, bag_meta: dict[str, Any] | None) -> dict[str, Any]:
    """run.yaml, its gaps filled from the bag's experiment/metadata (as the analysis does)."""
    meta = dict(src.metadata)
    for k, v in (bag_meta or {}).items():
        meta.setdefault(k, v)
    meta.setdefault("run_id", src.path.name)
    meta.setdefault("campaign", src.path.parent.name)
    return meta


def _bag_metadata(bag: Path, msgs: list[Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for msg in msgs:
        try:
            doc = yaml.safe_load(msg.metadata_yaml or "") or {}
        except yaml.YAMLError as err:
            raise BagError(f"{bag}: experiment/metadata holds invalid YAML: {err}") from err
        if isinstance(doc, dict):
            out.update(doc)
        out.setdefault("campaign", msg.campaign)
        out.setdefault("run_id", msg.run_id)
        if msg.stop_reason:
            out["stop_reason"] = msg.stop_reason
    return out


def export_run(run_dir: str | Path, out: str | Path, opts: ExportOptions | None = None,
               progress: Progress | None = None) -> ExportResult:
    """Export one run folder into ``out/<run_id>/``; raise :class:`BagError` on any problem."""
    opts = opts or ExportOptions()
    if opts.fmt not in FORMATS:
        raise ValueError(f"unknown format {opts.fmt!r} (one of {', '.join(FORMATS)})")
    if not opts.setpoint_rate > 0:
        raise ValueError(f"setpoint rate {opts.setpoint_rate} must be > 0")
    src = open_run(run_dir)
    try:
        return _export(src, Path(out), opts, progress)
    finally:
        src.close()


def _export(src: RunSource, out: Path, opts: ExportOptions,
            progress: Progress | None) -> ExportResult:
    bag = src.bag_dir
    src.require(TOPIC_BLOCKS)
    run_id = str(src.metadata.get("run_id") or bag.name)
    dest = out / run_id
    suffix = FORMATS[opts.fmt]
    names = {"loadcells": TOPIC_BLOCKS, "joint_states": TOPIC_JOINTS,
             "setpoints": TOPIC_SETPOINTS}
    files = {t: dest / f"{t}{suffix}" for t, topic in names.items() if topic in src.topics}
    existing = [p for p in files.values() if p.exists()]
    if existing and not opts.overwrite:
        raise FileExistsError(f"{existing[0]} exists (use --overwrite to replace it)")
    dest.mkdir(parents=True, exist_ok=True)
    file_meta = {"superb.run_id": run_id, "superb.bag": str(bag),
                 "superb.run": _jsonable(src.metadata)}
    lc = LoadCellRows(bag, TableWriter(files["loadcells"], loadcell_columns(), opts.fmt,
                                        {**file_meta, "superb.table": "loadcells"}),
                       opts.row_group)
    joints = {topic: JointRows(bag, topic, files[t], opts.fmt,
                                opts.setpoint_rate if topic == TOPIC_SETPOINTS else 1.0,
                                opts.row_group // 10, {**file_meta, "superb.table": t})
              for t, topic in names.items() if topic != TOPIC_BLOCKS and t in files}
    total = sum(src.message_counts.get(t, 0) for t in (*names.values(), TOPIC_METADATA))
    meta_msgs: list[Any] = []
    done = 0
    writers: list[TableWriter] = [lc.writer]
    try:
        topics = [t for t in (*names.values(), TOPIC_METADATA) if t in src.topics]
        for topic, _stamp, msg in src.messages(topics):
            done += 1
            if topic == TOPIC_BLOCKS:
                lc.add(msg)
            elif topic == TOPIC_METADATA:
                meta_msgs.append(msg)
            else:
                jr = joints[topic]
                jr.add(msg)
                if jr.writer is not None and jr.writer not in writers:
                    writers.append(jr.writer)
                if lc.t0_ns is not None and jr.pending >= jr.row_group:
                    jr.flush(lc.t0_ns)
            if progress is not None and done % 4096 == 0:
                progress(run_id, done, total)
        lc.flush()
        t0 = lc.t0_ns if lc.t0_ns is not None else 0
        for jr in joints.values():
            jr.flush(t0)
        for w in writers:
            w.close()
    except BaseException:
        for w in writers:
            w.abort()
        raise
    if progress is not None:
        progress(run_id, total, total)
    meta = run_metadata(src, _bag_metadata(bag, meta_msgs))
    (dest / "run.json").write_text(json.dumps(_jsonable(meta), indent=2) + "\n",
                                   encoding="utf-8")
    rows = {"loadcells": lc.writer.rows}
    written = {"loadcells": files["loadcells"]}
    for t, topic in names.items():
        jr_ = joints.get(topic)
        if jr_ is not None and jr_.writer is not None:
            rows[t] = jr_.rows
            written[t] = files[t]
    return ExportResult(run_id=run_id, campaign=str(meta.get("campaign", "")), path=dest,
                        files=written, rows=rows, metadata=meta)


def _jsonable(v: Any) -> Any:
    return json.loads(json.dumps(v, default=str))


def export_campaign(path: str | Path, out: str | Path, opts: ExportOptions | None = None,
                    progress: Progress | None = None
                    ) -> tuple[list[ExportResult], list[str], Path]:
    """Export every run of a campaign folder into ``out/<campaign>/`` plus the runs table.

    Returns the results, the errors (one line per run that could not be exported, naming the
    bag) and the runs table's path. A run folder given instead is exported on its own.
    """
    opts = opts or ExportOptions()
    path = Path(path)
    if not path.is_dir():
        raise BagError(f"{path}: no such run or campaign folder")
    runs = sorted(p for p in path.iterdir() if is_run_dir(p))
    if not runs:
        raise BagError(f"{path}: no runs found (a run folder holds a bag's metadata.yaml and "
                       "run.yaml)")
    dest = Path(out) / path.name
    table = dest / f"runs{FORMATS[opts.fmt]}"
    if table.exists() and not opts.overwrite:
        raise FileExistsError(f"{table} exists (use --overwrite to replace it)")
    results, errors = [], []
    for run in runs:
        try:
            results.append(export_run(run, dest, opts, progress))
        except BagError as err:
            errors.append(str(err))
    runs_table(results, table, opts.fmt)
    return results, errors, table


def runs_table(results: list[ExportResult], path: Path, fmt: str) -> None:
    """One row per run: id, status, rows per table, files, and the flattened metadata."""
    from superb_experiments.analysis.run import run_status

    rows: list[dict[str, Any]] = []
    for r in results:
        meta = _flatten(_jsonable(r.metadata))
        row: dict[str, Any] = {
            "campaign": r.campaign, "run_id": r.run_id,
            "status": run_status(meta.get("stop_reason")),
            "loadcell_samples": r.rows.get("loadcells", 0),
            "joint_states": r.rows.get("joint_states", 0),
            "setpoints": r.rows.get("setpoints", 0),
            "export_dir": str(r.path),
        }
        for k, v in meta.items():
            row.setdefault(k, v)
        rows.append(row)
    keys: list[str] = []
    for row in rows:
        keys += [k for k in row if k not in keys]
    cols = [_runs_column(k, [row.get(k) for row in rows]) for k in keys]
    data = {c.name: v for c, v in cols}
    w = TableWriter(path, [c for c, _ in cols], fmt, {"superb.table": "runs"})
    try:
        w.write(data)
    except BaseException:
        w.abort()
        raise
    w.close()


def _runs_column(name: str, values: list[Any]) -> tuple[Column, Any]:
    """A plain-typed column: bool, int64, float64 or string (lists as JSON text)."""
    import pyarrow as pa

    present = [v for v in values if v is not None]
    if present and all(isinstance(v, bool) for v in present):
        return Column(name, pa.bool_(), "", name), values
    if present and all(isinstance(v, int) and not isinstance(v, bool) for v in present):
        return Column(name, pa.int64(), "", name), values
    if present and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
        return Column(name, pa.float64(), "", name), [None if v is None else float(v)
                                                      for v in values]
    text = [None if v is None else v if isinstance(v, str) else json.dumps(v) for v in values]
    return Column(name, pa.string(), "", name), text

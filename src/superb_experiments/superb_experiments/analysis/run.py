"""Per-run analysis: one streaming pass over a bag, then the figures of docs/analysis.md.

:func:`analyze_run` opens the run, reads the topics it needs in one pass (the load-cell blocks
into a :class:`~superb_experiments.analysis.streams.LoadCellStream`, bounded memory; joint states
and, for sweeps, setpoints into :class:`~superb_experiments.analysis.streams.JointStream`), merges
the metadata of run.yaml and the bag, and hands over to
:func:`~superb_experiments.analysis.figures.run_figures`.
"""

from __future__ import annotations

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
    open_run,
)
from superb_experiments.analysis.figures import run_figures
from superb_experiments.analysis.options import AnalysisOptions
from superb_experiments.analysis.result import STATUS_OK, RunResult, run_status
from superb_experiments.analysis.streams import JointStream, LoadCellStream

# the per-run entry point with its options and result (imported from here by the CLI and tools)
__all__ = ["STATUS_OK", "AnalysisOptions", "RunResult", "analyze_run", "run_status"]


def flatten_metadata(meta: dict[str, Any]) -> dict[str, Any]:
    """The recorder nests the sequencer's run metadata under ``run`` (run.yaml, docs/recording.md):
    lift its keys (dof, build, kind, profile, ...) to the top level, existing keys winning."""
    out = dict(meta)
    inner = meta.get("run")
    if isinstance(inner, dict):
        for k, v in inner.items():
            out.setdefault(k, v)
    return out


def analyze_run(path: str | Path, opts: AnalysisOptions | None = None) -> RunResult:
    """Analyse one run folder; raise :class:`BagError` if the bag cannot be analysed."""
    opts = opts or AnalysisOptions()
    src = open_run(path)
    try:
        src.require(TOPIC_BLOCKS, TOPIC_JOINTS)
        return _analyze(src, opts)
    finally:
        src.close()


def _analyze(src: RunSource, opts: AnalysisOptions) -> RunResult:
    bag = src.bag_dir
    lc = LoadCellStream(bag, opts)
    js = JointStream(bag, TOPIC_JOINTS)
    sp = JointStream(bag, TOPIC_SETPOINTS, rate=opts.setpoint_rate)
    meta = flatten_metadata(src.metadata)
    pending: list[tuple[str, Any]] = []  # joint messages seen before the first block
    bag_stop: str | None = None
    topics = [TOPIC_BLOCKS, TOPIC_JOINTS, TOPIC_METADATA]
    if str(meta.get("kind") or "sweep") == "sweep":  # setpoints are only needed for sweeps
        topics.append(TOPIC_SETPOINTS)
    for topic, _stamp, msg in src.messages(topics):
        if topic == TOPIC_BLOCKS:
            lc.add(msg)
            if pending:
                for ptopic, pmsg in pending:
                    (js if ptopic == TOPIC_JOINTS else sp).add(pmsg, lc.origin_ns)
                pending.clear()
        elif topic == TOPIC_METADATA:
            try:
                bag_meta = yaml.safe_load(msg.metadata_yaml or "") or {}
            except yaml.YAMLError as err:
                raise BagError(f"{bag}: experiment/metadata holds invalid YAML: {err}") from err
            if isinstance(bag_meta, dict):
                for k, v in flatten_metadata(bag_meta).items():
                    meta.setdefault(k, v)
            meta.setdefault("campaign", msg.campaign)
            meta.setdefault("run_id", msg.run_id)
            if msg.stop_reason:  # the stop message (the start one has none)
                bag_stop = str(msg.stop_reason)
        elif lc.t0_ns is None:
            pending.append((topic, msg))
        else:
            (js if topic == TOPIC_JOINTS else sp).add(msg, lc.t0_ns)
    if lc.samples == 0:
        raise BagError(f"{bag}: loadcell/blocks holds no samples")
    lc.finish()
    # run.yaml's stop reason wins (recover_bag updates it); else the bag's stop message
    stop = src.metadata.get("stop_reason") or bag_stop or None
    meta["stop_reason"] = str(stop) if stop is not None else None
    return run_figures(src, meta, lc, js, sp, opts)

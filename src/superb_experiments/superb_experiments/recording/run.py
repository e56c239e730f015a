"""The recorder's run decisions, free of ROS: whether a run may start and where it goes, which
topics a stop waits for, what a stop reports, and the run's metadata document.

``recording.node.Recorder`` calls these and does the ROS side (subscriptions, timers, the
metadata message, the logger); everything here is a function of its arguments or of a
:class:`Recording`, so it is unit-tested without a ROS graph (docs/recording.md).
"""

from __future__ import annotations

import errno
import os
import re
import time
from collections.abc import Callable, Collection, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from ruamel.yaml import YAML, YAMLError

from superb_experiments.recording.drain import STAMP_CLOCK_TOLERANCE_NS, StopDrain, header_stamp_ns
from superb_experiments.recording.writer import SegmentedBagWriter

__all__ = [
    "NAME_RE",
    "RECORDED_PARAMETERS",
    "SIGNAL_DRAIN_MAX_S",
    "CliStop",
    "Recording",
    "StartPlan",
    "StopAction",
    "StopResult",
    "disk_full",
    "drain_timeout",
    "metadata_doc",
    "not_recording",
    "plan_drain",
    "plan_start",
    "progress_line",
    "run_yaml_doc",
    "stop_message",
    "stop_reason_for",
]

SIGNAL_DRAIN_MAX_S = 1.0  # s; SIGINT/SIGTERM drain at most this long (a second signal: at once)
NAME_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.\-]*")  # campaign and run_id
#: The recorder parameters a run's metadata document records, in this order.
RECORDED_PARAMETERS = ("topics", "bags_root", "storage", "compression", "merge_at_stop",
                       "segment_duration", "min_free_mb", "queue_depth", "fsync", "on_exists",
                       "stop_drain_timeout", "stop_drain_exclude")
#: (success, message, bag path, messages written): a stop's answer.
StopResult = tuple[bool, str, str, int]


@dataclass
class Recording:
    """The run being recorded: its writer, its metadata message (``metadata``, a RunMetadata,
    left untyped so this module needs no ROS), and the stop drain once one is under way."""

    campaign: str
    run_id: str
    run_dir: Path
    writer: SegmentedBagWriter
    metadata: Any
    start_reason: str
    started_wall: float  # s, time.time() at the start
    started_mono: float  # s, time.monotonic() at the start
    rename_note: str = ""
    user_meta: Any = None
    last_progress: dict[str, int] = field(default_factory=dict)  # topic -> count last logged
    last_rx: dict[str, tuple[int, Any]] = field(default_factory=dict)  # topic -> (ns, data)
    drain: StopDrain | None = None
    drain_reason: str = ""
    drain_report: dict[str, Any] | None = None
    waiters: list[Callable[[StopResult], None]] = field(default_factory=list)

    def end_drain(self) -> dict[str, Any]:
        """End the drain under way, if any (its report kept in ``drain_report``); the report."""
        if self.drain is not None:
            self.drain_report = self.drain.finish()
            self.drain = None
        return self.drain_report or {}


@dataclass(frozen=True)
class StartPlan:
    """Where a started run goes: ``run_dir`` (renamed if asked), ``note`` (said in the reply
    when renamed), ``user_meta`` (the parsed metadata_yaml)."""

    run_dir: Path
    note: str
    user_meta: Any


def plan_start(campaign: str, run_id: str, metadata_yaml: str, root: Path, free_mb: float,
               min_free_mb: float, on_exists: str,
               exists: Callable[[Path], bool] = Path.exists) -> StartPlan | str:
    """The start decision: a :class:`StartPlan`, or the refusal's message (nothing created).

    Refused: a campaign or run_id not matching :data:`NAME_RE`; metadata_yaml not valid YAML;
    ``free_mb`` (MB free under ``root``) below ``min_free_mb``. An existing run folder is left
    to the writer to refuse unless ``on_exists`` is ``"rename"``: then the first free
    ``<run_id>_2``, ``_3``, ... is chosen.
    """
    for what, value in (("campaign", campaign), ("run_id", run_id)):
        if not NAME_RE.fullmatch(value or ""):
            return f"invalid {what} {value!r}: use letters, digits, _ . -"
    try:
        user_meta = YAML(typ="safe").load(metadata_yaml) if metadata_yaml.strip() else {}
    except YAMLError as exc:
        return f"metadata_yaml is not valid YAML: {exc}"
    if free_mb < min_free_mb:
        return (f"refused: only {free_mb:.0f} MB free under {root}, below "
                f"min_free_mb={min_free_mb:.0f}")
    run_dir = root / campaign / run_id
    note = ""
    if on_exists == "rename" and exists(run_dir):
        k = 2
        while exists(root / campaign / f"{run_id}_{k}"):
            k += 1
        run_dir = root / campaign / f"{run_id}_{k}"
        note = f" (run folder {run_id} exists: recording as {run_dir.name})"
    return StartPlan(run_dir, note, user_meta)


def drain_timeout(configured_s: float, max_drain_s: float | None) -> float:
    """The stop drain's bound in s: ``stop_drain_timeout``, at most ``max_drain_s`` if given
    (a signal's stop); 0 or less means close at once."""
    return configured_s if max_drain_s is None else min(configured_s, max_drain_s)


def plan_drain(stop_ns: int, timeout_s: float, topics: Iterable[str],
               last_rx: Mapping[str, tuple[int, Any]], exclude: Collection[str],
               publishers: Callable[[str], int], has_header: Mapping[str, bool],
               clock: Callable[[], float] | None = None) -> StopDrain:
    """The topics a stop at ``stop_ns`` (receive clock, ns) waits for, at most ``timeout_s``.

    Skipped (with the reason in the report): a topic in ``exclude``, without a publisher
    (``publishers(topic) == 0``), without a message in the run, or silent for longer than the
    timeout. The others are waited for, dated by header stamp when the type has a header
    (``has_header``) whose last stamp was within ``STAMP_CLOCK_TOLERANCE_NS`` of its receive
    time, else by receive time. ``clock`` (s, monotonic) is the drain's, for tests.
    """
    drain = StopDrain(stop_ns, timeout_s) if clock is None else StopDrain(stop_ns, timeout_s,
                                                                          clock)
    for topic in topics:
        last = last_rx.get(topic)
        if topic in exclude:
            drain.skip(topic, "excluded (stop_drain_exclude)")
        elif publishers(topic) == 0:
            drain.skip(topic, "no publisher")
        elif last is None:
            drain.skip(topic, "no message during the run")
        elif stop_ns - last[0] > timeout_s * 1e9:
            drain.skip(topic, f"silent for {(stop_ns - last[0]) * 1e-9:.1f} s")
        else:
            stamp = header_stamp_ns(last[1]) if has_header.get(topic) else None
            on_our_clock = stamp is not None and abs(last[0] - stamp) <= STAMP_CLOCK_TOLERANCE_NS
            drain.wait_for(topic, by_stamp=on_our_clock)
    return drain


def not_recording(last_stop: Mapping[str, Any] | None) -> StopResult:
    """The answer to a stop when no run is open: false, with the last run's stop reason, bag
    path and messages (``last_stop``, None before the first run)."""
    if last_stop is None:
        return False, "not recording", "", 0
    return (False, f"not recording; last run stopped: {last_stop['stop_reason']}",
            last_stop["bag_path"], last_stop["messages"])


def disk_full(free_mb: float, min_free_mb: float) -> str | None:
    """The stop reason when ``free_mb`` (MB free under the run) fell below ``min_free_mb``."""
    if free_mb < min_free_mb:
        return f"disk full: {free_mb:.0f} MB free, below min_free_mb={min_free_mb:.0f}"
    return None


def stop_reason_for(exc: BaseException) -> str:
    """The stop reason after a failed write: ``disk full: ...`` for ENOSPC, else ``aborted``."""
    if isinstance(exc, OSError) and exc.errno == errno.ENOSPC:
        return f"disk full: {exc}"
    return f"aborted: write error: {exc}"


def stop_message(rec: Recording, reason: str, merged_name: str | None) -> str:
    """The stop answer's text after the bag closed: counts, size, where, the background merge
    into ``merged_name`` (None: no merge), and the drain's duration and time-outs."""
    w = rec.writer
    message = (f"stopped ({reason}): {w.committed_count} messages, {w.byte_count / 1e6:.1f} MB "
               f"in {len(w.segments)} segments at {rec.run_dir}")
    if merged_name is not None:
        message += f"; merging into {merged_name} in the background"
    if rec.drain_report is not None:
        d = rec.drain_report
        message += f"; drained {d['duration_s']:.3f} s"
        if d["timed_out"]:
            message += f" (timed out waiting for {', '.join(d['timed_out'])})"
    return message


def metadata_doc(rec: Recording, parameters: Mapping[str, Any], software_version: str,
                 git_commit: str, now_wall: float, now_mono: float,
                 stopped: bool = False) -> dict[str, Any]:
    """The run's metadata document (in the RunMetadata message and in run.yaml).

    ``parameters``: the recorder's values of :data:`RECORDED_PARAMETERS`; ``now_wall`` (s,
    time.time()) and ``now_mono`` (s, time.monotonic()) date a stop. ``stopped`` adds the stop
    time, duration (s), message counts per topic, bytes and the drain report.
    """
    params = {name: parameters[name] for name in RECORDED_PARAMETERS}
    params["topics"] = list(params["topics"])
    params["stop_drain_exclude"] = list(params["stop_drain_exclude"])
    doc: dict[str, Any] = {
        "campaign": rec.campaign,
        "run_id": rec.run_id,
        "bag_path": str(rec.run_dir),
        "software_version": software_version,
        "git_commit": git_commit,
        "start_reason": rec.start_reason,
        "stop_reason": rec.metadata.stop_reason,
        "start_time": datetime.fromtimestamp(rec.started_wall, UTC).isoformat(),
        "host": os.uname().nodename,
        "recorder": params,
        "run": rec.user_meta,
    }
    if stopped:
        doc["stop_time"] = datetime.fromtimestamp(now_wall, UTC).isoformat()
        doc["duration_s"] = round(now_mono - rec.started_mono, 3)
        doc["message_counts"] = {t: s.count for t, s in rec.writer.topics.items()}
        doc["bytes"] = rec.writer.byte_count
        doc["stop_drain"] = rec.drain_report
    return doc


def run_yaml_doc(rec: Recording, metadata: dict[str, Any], merge_pending: bool) -> dict[str, Any]:
    """run.yaml: the metadata document plus the segments, storage, compression and, when a
    merge is queued, ``merge: {state: pending}``."""
    doc = dict(metadata)
    doc["segments"] = [s.name for s in rec.writer.segments]
    doc["storage"] = rec.writer.storage
    doc["compression"] = rec.writer.compression
    if merge_pending:
        doc["merge"] = {"state": "pending"}
    return doc


def progress_line(rec: Recording, elapsed_s: float) -> str:
    """The progress log line: messages (and the increase since the last line) and MB per topic.
    Updates ``rec.last_progress``."""
    parts = []
    for topic, spec in sorted(rec.writer.topics.items()):
        delta = spec.count - rec.last_progress.get(topic, 0)
        rec.last_progress[topic] = spec.count
        parts.append(f"{topic} {spec.count} (+{delta}, {spec.nbytes / 1e6:.1f} MB)")
    return (f"{rec.campaign}/{rec.run_id} {elapsed_s:.0f} s, {len(rec.writer.segments)} "
            f"segments: " + "; ".join(parts))


@dataclass(frozen=True)
class StopAction:
    """How to stop: ``at_once`` (close now), else drain at most ``max_drain_s`` s (None: the
    ``stop_drain_timeout``)."""

    reason: str
    at_once: bool = False
    max_drain_s: float | None = None


class CliStop:
    """When the command-line mode (``recorder --campaign``) stops its run.

    The first SIGINT/SIGTERM drains at most :data:`SIGNAL_DRAIN_MAX_S`; a second signal, or a
    signal while a drain is under way, closes at once; ``duration_s`` after :meth:`started`
    the run stops with the full drain. ``clock``: s, monotonic.
    """

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        self.clock = clock
        self.handled = 0  # signals acted on
        self.deadline: float | None = None

    def started(self, duration_s: float) -> None:
        """The run started; it lasts ``duration_s`` s (0: until a signal)."""
        self.deadline = self.clock() + duration_s if duration_s > 0 else None

    def decide(self, signals: Sequence[str], recording: bool,
               draining: bool) -> StopAction | None:
        """The stop to make now, or None. ``signals``: the names of the signals received so
        far; ``recording``/``draining``: the recorder's state."""
        if len(signals) > self.handled:
            self.handled = len(signals)
            if not recording:
                return None
            reason = f"interrupted: {signals[0]}"
            if self.handled > 1 or draining:
                return StopAction(reason, at_once=True)
            return StopAction(reason, max_drain_s=SIGNAL_DRAIN_MAX_S)
        if self.deadline is not None and self.clock() >= self.deadline and recording \
                and not draining:
            self.deadline = None
            return StopAction("completed: duration elapsed")
        return None

"""The bag recorder: raw subscriptions written to crash-safe segmented rosbag2 bags, one per run.

Service mode (used by the sequencer): ``recorder/start`` (superb_msgs/StartRecording) opens
``<bags_root>/<campaign>/<run_id>/``, ``recorder/stop`` (superb_msgs/StopRecording) closes it.
CLI mode: ``recorder --campaign C --run R [--duration S]`` records at once until the duration
elapses or SIGINT/SIGTERM. Messages are received serialized (``raw=True``) on an EventsExecutor
and written as bytes by ``writer.SegmentedBagWriter`` (see docs/recording.md). The run
metadata (superb_msgs/RunMetadata) is published latched on ``experiment/metadata``, written into
the bag at start and stop, and kept beside the bag as ``run.yaml``.

A stop (service, ``--duration``, signal) first *drains*: recording goes on until every live topic
has delivered a message dated at or after the stop time, or ``stop_drain_timeout`` expires
(``drain.StopDrain``), so messages still in flight are not lost. The services run on a
second node (``recorder_services``) in its own thread, because the stop answer has to wait for
the drain while the EventsExecutor (no asynchronous service callbacks) keeps receiving; the
requests themselves execute on the executor's thread (``create_task``), so the bag writer is
only ever touched by that one thread.
"""

from __future__ import annotations

import argparse
import errno
import os
import re
import sys
import time
from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rclpy.serialization import serialize_message
from rclpy.utilities import remove_ros_args
from rosbags.interfaces import (
    Qos,
)
from rosbags.typesys import Stores, get_typestore
from ruamel.yaml import YAML, YAMLError

from superb_common import NodeParameters, NodeRunner, Param, ParameterError
from superb_experiments.recording.drain import (
    STAMP_CLOCK_TOLERANCE_NS,
    StopDrain,
    header_stamp_ns,
    message_has_header,
)
from superb_experiments.recording.merge import is_fault, merged_name
from superb_experiments.recording.merge_jobs import BackgroundMerges
from superb_experiments.recording.msgtypes import (
    KNOWN_TYPES,
    import_msg_type,
    parse_topic_entry,
    to_bag_qos,
)
from superb_experiments.recording.provenance import (
    checkout_root,
    free_mb,
    git_commit,
    software_version,
)
from superb_experiments.recording.reader import custom_types
from superb_experiments.recording.services import RecorderServices
from superb_experiments.recording.writer import (
    COMPRESSIONS,
    RecordingError,
    RunExistsError,
    SegmentedBagWriter,
    check_compression,
    dump_yaml,
    write_text_atomic,
)
from superb_msgs.msg import RunMetadata

METADATA_TOPIC = "experiment/metadata"
DEFAULT_TOPICS = list(KNOWN_TYPES)
#: Published on events, not streamed: a stop cannot wait for their next message
#: (the sequencer, which calls recorder/stop, publishes experiment/status itself).
DEFAULT_DRAIN_EXCLUDE = ["experiment/status", "diagnostics"]
SIGNAL_DRAIN_MAX_S = 1.0  # SIGINT/SIGTERM: drain at most this long (a second signal: at once)
NAME_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.\-]*")
METADATA_QOS = QoSProfile(
    depth=1,
    history=HistoryPolicy.KEEP_LAST,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


@dataclass
class Recording:
    """The run being recorded."""

    campaign: str
    run_id: str
    run_dir: Path
    writer: SegmentedBagWriter
    metadata: Any
    start_reason: str
    started_wall: float
    started_mono: float
    rename_note: str = ""
    user_meta: Any = None
    last_progress: dict[str, int] = field(default_factory=dict)
    last_rx: dict[str, tuple[int, Any]] = field(default_factory=dict)  # topic -> (ns, data)
    drain: StopDrain | None = None
    drain_reason: str = ""
    drain_timer: Any = None
    drain_report: dict[str, Any] | None = None
    waiters: list[Callable[[tuple[bool, str, str, int]], None]] = field(default_factory=list)


def parameter_table(root: Path) -> dict[str, Param]:
    """The recorder's parameters. Read-only: what its subscriptions and timers are made of at
    start-up; the others are read where they are used (docs/recording.md)."""
    return {
        "topics": Param(DEFAULT_TOPICS, "topics to record: name or name:pkg/msg/Type",
                        read_only=True),
        "bags_root": Param(str(root / "bags"), "folder holding <campaign>/<run_id>/ (from the "
                           "next run)"),
        "storage": Param("mcap", "rosbag2 storage of the segments (from the next run)",
                         choices=("mcap", "sqlite3")),
        "compression": Param("none", "zstd: compress every mcap chunk (storage mcap only; from "
                             "the next run)", choices=tuple(COMPRESSIONS)),
        "merge_at_stop": Param(True, "after a clean stop, merge the run's segments into one "
                               "verified <run_id>.mcap in the background (from the next stop)"),
        "segment_duration": Param(0.5, "s, length of a segment file = worst-case data lost on "
                                  "SIGKILL", (0.05, 60.0), read_only=True),
        "min_free_mb": Param(500.0, "MB; refuse to start below this free space, stop with "
                             "'disk full' during", (0.0, 1e12)),
        "queue_depth": Param(2000, "subscription history depth (messages) per topic",
                             (1, 100000), read_only=True),
        "progress_period": Param(5.0, "s between progress log lines (0 = off)", (0.0, 3600.0),
                                 read_only=True),
        "fsync": Param(True, "fsync each segment when it is closed (power-loss safety; from "
                       "the next run)"),
        "on_exists": Param("refuse", "when the run folder exists: refuse, or rename (append "
                           "_2, _3, ...)", choices=("refuse", "rename")),
        "stop_drain_timeout": Param(2.0, "s; at a stop, keep recording until every live topic "
                                    "delivered a message stamped at or after the stop time, at "
                                    "most this long (0 = close at once)", (0.0, 60.0)),
        "stop_drain_exclude": Param(DEFAULT_DRAIN_EXCLUDE, "topics a stop does not wait for "
                                    "(published on events or rarely)"),
    }


class Recorder(Node):
    """Subscribes raw to the configured topics and records runs on request."""

    def __init__(self) -> None:
        super().__init__("recorder")
        root = checkout_root()
        self.params = NodeParameters(self)
        self.params.declare_all(parameter_table(root))
        self.params.on_change(check=self._check_params)
        self.add_post_set_parameters_callback(self._on_sim_time)

        self.typestore = get_typestore(Stores.ROS2_JAZZY)
        self.typestore.register(custom_types())
        self.git_commit = git_commit(root)
        self.software_version = software_version()
        self.recording: Recording | None = None
        self.last_stop: dict[str, Any] | None = None
        self.pending: dict[str, str | None] = {}
        self.subs: dict[str, Any] = {}
        self.sub_types: dict[str, str] = {}
        self.sub_reliability: dict[str, ReliabilityPolicy] = {}
        self.has_header: dict[str, bool] = {}  # by fully qualified topic
        for entry in self.get_parameter("topics").value:
            name, msgtype = parse_topic_entry(entry)
            if name != METADATA_TOPIC:  # our own output, written directly
                self.pending[name] = msgtype

        self._pick_clock()
        self._discover_ticks = 0
        self.meta_pub = self.create_publisher(RunMetadata, METADATA_TOPIC, METADATA_QOS)
        self._discover()
        self.create_timer(1.0, self._discover)
        seg = float(self.get_parameter("segment_duration").value)
        self.create_timer(min(0.25, seg / 2), self._rotate)
        self.create_timer(1.0, self._check_disk)
        self.merges = BackgroundMerges(self.get_logger().info, self.get_logger().warn)
        self.create_timer(0.5, self.merges.poll)
        period = float(self.get_parameter("progress_period").value)
        if period > 0:
            self.create_timer(period, self._progress)
        self.get_logger().info(
            f"recorder ready: {len(self.subs)} topics subscribed, {len(self.pending)} waiting for "
            f"a publisher, bags in "
            f"{self.get_parameter('bags_root').value}, commit {self.git_commit or '?'}"
        )

    # --- parameters ------------------------------------------------------------------------------
    @staticmethod
    def _check_params(values: Mapping[str, Any], changed: Collection[str]) -> str | None:
        """Every run-time parameter is read where it is used (the next run, the next stop, the
        next disk check), so an accepted change needs nothing applied; only bad values are
        refused here."""
        if not str(values["bags_root"]).strip():
            return "bags_root must name a folder"
        problem = check_compression(str(values["storage"]), str(values["compression"]))
        if problem:
            return problem
        for topic in values["stop_drain_exclude"]:
            if not str(topic).strip():
                return "stop_drain_exclude: empty topic name"
        if "topics" in changed:  # (read-only: only the start-up value comes here)
            try:
                [parse_topic_entry(e) for e in values["topics"]]
            except ValueError as exc:
                return str(exc)
        return None

    def _on_sim_time(self, params: list[Parameter]) -> None:
        """use_sim_time (rclpy's own parameter) switches the receive clock at run time too."""
        if any(p.name == "use_sim_time" for p in params):
            self._pick_clock()

    def _pick_clock(self) -> None:
        # receive stamps: wall time (cheap) unless the graph runs on sim time
        sim = self.get_parameter("use_sim_time").value
        self._now_ns = (lambda: self.get_clock().now().nanoseconds) if sim else time.time_ns

    # --- subscriptions -----------------------------------------------------------------------
    def _publisher_qos(self, name: str) -> list[QoSProfile]:
        return [i.qos_profile for i in self.get_publishers_info_by_topic(self._fq(name))]

    def _fq(self, name: str) -> str:
        return self.resolve_topic_name(name)

    def _discover(self) -> None:
        """Subscribe to configured topics (type known or seen on the graph); adapt reliability."""
        graph_types: dict[str, list[str]] | None = None
        for name, configured in list(self.pending.items()):
            msgtype = configured
            if msgtype is None:
                if graph_types is None:
                    graph_types = dict(self.get_topic_names_and_types())
                found = graph_types.get(self._fq(name))
                if not found:
                    continue
                msgtype = found[0]
            self._subscribe(name, msgtype)
            del self.pending[name]
        self._discover_ticks += 1
        if self._discover_ticks % 3:
            return  # the reliability check below every 3 s is enough
        for name in list(self.subs):
            offered = self._publisher_qos(name)
            if (
                self.sub_reliability[name] == ReliabilityPolicy.RELIABLE
                and any(q.reliability == ReliabilityPolicy.BEST_EFFORT for q in offered)
            ):
                self.get_logger().warn(f"{name}: a publisher is best-effort; resubscribing so")
                self.destroy_subscription(self.subs.pop(name))
                self._subscribe(name, self.sub_types[name], ReliabilityPolicy.BEST_EFFORT)

    def _subscribe(self, name: str, msgtype: str,
                   reliability: ReliabilityPolicy | None = None) -> None:
        try:
            msg_class = import_msg_type(msgtype)
        except (ImportError, AttributeError, ValueError) as exc:
            self.get_logger().error(f"cannot record {name}: type {msgtype} not importable: {exc}")
            return
        offered = self._publisher_qos(name)
        if reliability is None:
            best_effort = any(q.reliability == ReliabilityPolicy.BEST_EFFORT for q in offered)
            reliability = ReliabilityPolicy.BEST_EFFORT if best_effort else \
                ReliabilityPolicy.RELIABLE
        latched = bool(offered) and all(
            q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered
        )
        qos = QoSProfile(
            depth=int(self.get_parameter("queue_depth").value),
            history=HistoryPolicy.KEEP_LAST,
            reliability=reliability,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        )
        topic = self._fq(name)
        self.has_header[topic] = message_has_header(self.typestore, msgtype)
        def on_raw(data: bytes, t: str = topic, m: str = msgtype) -> None:
            self._on_message(t, m, data)

        self.subs[name] = self.create_subscription(msg_class, name, on_raw, qos, raw=True)
        self.sub_types[name] = msgtype
        self.sub_reliability[name] = reliability

    def _on_message(self, topic: str, msgtype: str, data: bytes) -> None:
        rec = self.recording
        if rec is None:
            return
        now = self._now_ns()
        try:
            if topic not in rec.writer.topics:
                rec.writer.add_topic(topic, msgtype, self._offered(topic))
            rec.writer.write(topic, now, data)
        except (OSError, RecordingError) as exc:
            self._fail(exc)
            return
        rec.last_rx[topic] = (now, data)  # a reference: the writer has copied the bytes
        if rec.drain is not None:
            rec.drain.observe(topic, data, now)
            if rec.drain.complete:
                self._finish_drain()

    def _offered(self, topic: str) -> list[Qos]:
        return [to_bag_qos(q) for q in self._publisher_qos(topic)]

    # --- start / stop ------------------------------------------------------------------------
    def start(self, campaign: str, run_id: str, metadata_yaml: str, reason: str) -> tuple[bool,
                                                                                          str, str]:
        """Open a run; returns (success, message, bag_path)."""
        if self.recording is not None:
            r = self.recording
            return False, f"already recording {r.campaign}/{r.run_id}", str(r.run_dir)
        for what, value in (("campaign", campaign), ("run_id", run_id)):
            if not NAME_RE.fullmatch(value or ""):
                return False, f"invalid {what} {value!r}: use letters, digits, _ . -", ""
        try:
            user_meta = YAML(typ="safe").load(metadata_yaml) if metadata_yaml.strip() else {}
        except YAMLError as exc:
            return False, f"metadata_yaml is not valid YAML: {exc}", ""
        root = Path(str(self.get_parameter("bags_root").value))
        threshold = float(self.get_parameter("min_free_mb").value)
        free = free_mb(root)
        if free < threshold:
            return False, (f"refused: only {free:.0f} MB free under {root}, below "
                           f"min_free_mb={threshold:.0f}"), ""
        run_dir = root / campaign / run_id
        note = ""
        if run_dir.exists() and self.get_parameter("on_exists").value == "rename":
            k = 2
            while (root / campaign / f"{run_id}_{k}").exists():
                k += 1
            run_dir = root / campaign / f"{run_id}_{k}"
            note = f" (run folder {run_id} exists: recording as {run_dir.name})"
        writer = SegmentedBagWriter(
            run_dir, self.typestore,
            storage=str(self.get_parameter("storage").value),
            compression=str(self.get_parameter("compression").value),
            segment_duration=float(self.get_parameter("segment_duration").value),
            fsync=bool(self.get_parameter("fsync").value),
            custom_data={"campaign": campaign, "run_id": run_dir.name},
        )
        try:
            writer.open()
        except RunExistsError as exc:
            return False, f"refused: {exc}", str(run_dir)
        except (OSError, RecordingError) as exc:
            return False, f"cannot create {run_dir}: {exc}", str(run_dir)
        meta = RunMetadata()
        meta.header.stamp = self.get_clock().now().to_msg()
        meta.campaign, meta.run_id, meta.bag_path = campaign, run_dir.name, str(run_dir)
        meta.software_version, meta.git_commit = self.software_version, self.git_commit
        meta.start_reason, meta.stop_reason = reason, ""
        rec = Recording(campaign, run_dir.name, run_dir, writer, meta, reason, time.time(),
                        time.monotonic(), note, user_meta)
        meta.metadata_yaml = dump_yaml(self._metadata_doc(rec))
        self.recording = rec
        try:
            for name, msgtype in self.sub_types.items():  # every subscribed topic, even if silent
                writer.add_topic(self._fq(name), msgtype, self._offered(name))
            self._emit_metadata(rec)
            self._write_run_yaml(rec)
        except (OSError, RecordingError) as exc:
            self._fail(exc)
            return False, f"cannot start recording: {exc}", str(run_dir)
        self.get_logger().info(f"recording {campaign}/{run_dir.name} to {run_dir}{note}")
        return True, f"recording to {run_dir}{note}", str(run_dir)

    def stop(self, reason: str) -> tuple[bool, str, str, int]:
        """Close the run; returns (success, message, bag_path, messages_written)."""
        rec = self.recording
        if rec is None:
            if self.last_stop is not None:
                last = self.last_stop
                return (False, f"not recording; last run stopped: {last['stop_reason']}",
                        last["bag_path"], last["messages"])
            return False, "not recording", "", 0
        self.recording = None
        if rec.drain is not None:  # stopped while draining (e.g. disk full): report so far
            rec.drain_report = rec.drain.finish()
            rec.drain = None
        if rec.drain_timer is not None:
            self.destroy_timer(rec.drain_timer)
            rec.drain_timer = None
        reason = reason or "stopped"
        rec.metadata.stop_reason = reason
        rec.metadata.header.stamp = self.get_clock().now().to_msg()
        ok, message = True, ""
        rec.metadata.metadata_yaml = dump_yaml(self._metadata_doc(rec, stopped=True))
        if rec.writer.is_open:
            try:
                self._emit_metadata(rec, publish=False)
                rec.writer.close()
            except (OSError, RecordingError) as exc:
                ok, message = False, f"error closing the bag: {exc}; "
                rec.writer.abort()
        count = rec.writer.committed_count
        merge = ok and not is_fault(reason) and bool(self.get_parameter("merge_at_stop").value)
        try:
            self._write_run_yaml(rec, stopped=True, merge_pending=merge)
        except OSError as exc:
            ok, merge, message = False, False, message + f"cannot write run.yaml: {exc}; "
        self.last_stop = {"stop_reason": reason, "bag_path": str(rec.run_dir), "messages": count}
        # last: whoever hears of the stop (the sequencer) finds bag, run.yaml and last_stop final
        self.meta_pub.publish(rec.metadata)
        message += (f"stopped ({reason}): {count} messages, {rec.writer.byte_count / 1e6:.1f} MB "
                    f"in {len(rec.writer.segments)} segments at {rec.run_dir}")
        if merge:  # after the answer's facts are final: the child rewrites the bag's files
            self.merges.submit(rec.run_dir, fsync=rec.writer.fsync,
                               min_free_mb=float(self.get_parameter("min_free_mb").value))
            message += (f"; merging into {merged_name(rec.run_dir, rec.writer.suffix)} in the "
                        f"background")
        if rec.drain_report is not None:
            d = rec.drain_report
            message += f"; drained {d['duration_s']:.3f} s"
            if d["timed_out"]:
                message += f" (timed out waiting for {', '.join(d['timed_out'])})"
        # rclpy fixes a call site's severity on first use: one call site per severity
        if ok:
            self.get_logger().info(message)
        else:
            self.get_logger().error(message)
        result = (ok, message, str(rec.run_dir), count)
        for waiter in rec.waiters:
            waiter(result)
        rec.waiters.clear()
        return result

    @property
    def draining(self) -> bool:
        return self.recording is not None and self.recording.drain is not None

    def request_stop(self, reason: str,
                     on_done: Callable[[tuple[bool, str, str, int]], None] | None = None,
                     max_drain_s: float | None = None) -> None:
        """Stop after draining in-flight messages; ``on_done`` gets :meth:`stop`'s result.

        Asynchronous: returns at once; the bag closes when the last live topic delivered a
        message from after now, or when the drain timeout expires (checked every 20 ms).
        """
        rec = self.recording
        if rec is None:
            result = self.stop(reason)
            if on_done is not None:
                on_done(result)
            return
        if on_done is not None:
            rec.waiters.append(on_done)
        if rec.drain is not None:  # already draining: the first reason stands
            return
        timeout = float(self.get_parameter("stop_drain_timeout").value)
        if max_drain_s is not None:
            timeout = min(timeout, max_drain_s)
        if timeout <= 0:
            self.stop(reason)
            return
        stop_ns = self._now_ns()
        drain = StopDrain(stop_ns, timeout)
        exclude = {self._fq(t) for t in self.get_parameter("stop_drain_exclude").value}
        for topic in rec.writer.topics:
            if topic == self._fq(METADATA_TOPIC):
                continue
            last = rec.last_rx.get(topic)
            if topic in exclude:
                drain.skip(topic, "excluded (stop_drain_exclude)")
            elif self.count_publishers(topic) == 0:
                drain.skip(topic, "no publisher")
            elif last is None:
                drain.skip(topic, "no message during the run")
            elif stop_ns - last[0] > timeout * 1e9:
                drain.skip(topic, f"silent for {(stop_ns - last[0]) * 1e-9:.1f} s")
            else:
                stamp = header_stamp_ns(last[1]) if self.has_header.get(topic) else None
                on_our_clock = stamp is not None and \
                    abs(last[0] - stamp) <= STAMP_CLOCK_TOLERANCE_NS
                drain.wait_for(topic, by_stamp=on_our_clock)
        rec.drain, rec.drain_reason = drain, reason
        if drain.complete:
            self._finish_drain()
            return
        self.get_logger().info(f"stopping {rec.campaign}/{rec.run_id} ({reason}): waiting up to "
                               f"{timeout:g} s for {', '.join(sorted(drain.waiting))}")
        rec.drain_timer = self.create_timer(0.02, self._drain_tick)

    def _drain_tick(self) -> None:
        rec = self.recording
        if rec is not None and rec.drain is not None and rec.drain.expired():
            self._finish_drain()

    def _finish_drain(self) -> None:
        rec = self.recording
        if rec is None or rec.drain is None:
            return
        rec.drain_report = rec.drain.finish()
        rec.drain = None
        late = rec.drain_report["timed_out"]
        if late:
            self.get_logger().warn(
                f"{rec.campaign}/{rec.run_id}: no message from after the stop within "
                f"{rec.drain_report['timeout_s']:g} s on {', '.join(late)}")
        self.stop(rec.drain_reason)

    def _fail(self, exc: BaseException) -> None:
        """A write failed (e.g. disk full): stop, keeping all complete segments."""
        rec = self.recording
        if rec is None:
            return
        self.get_logger().error(f"write failed on {rec.run_dir}: {exc}")
        full = isinstance(exc, OSError) and exc.errno == errno.ENOSPC
        try:
            rec.writer.abort()
        except OSError as exc2:
            self.get_logger().error(f"abort failed too: {exc2}")
        self.stop(f"disk full: {exc}" if full else f"aborted: write error: {exc}")

    def _metadata_doc(self, rec: Recording, stopped: bool = False) -> dict:
        params = {
            name: self.get_parameter(name).value
            for name in ("topics", "bags_root", "storage", "compression", "merge_at_stop",
                         "segment_duration", "min_free_mb", "queue_depth", "fsync", "on_exists",
                         "stop_drain_timeout", "stop_drain_exclude")
        }
        params["topics"] = list(params["topics"])
        params["stop_drain_exclude"] = list(params["stop_drain_exclude"])
        doc: dict[str, Any] = {
            "campaign": rec.campaign,
            "run_id": rec.run_id,
            "bag_path": str(rec.run_dir),
            "software_version": self.software_version,
            "git_commit": self.git_commit,
            "start_reason": rec.start_reason,
            "stop_reason": rec.metadata.stop_reason,
            "start_time": datetime.fromtimestamp(rec.started_wall, UTC).isoformat(),
            "host": os.uname().nodename,
            "recorder": params,
            "run": rec.user_meta,
        }
        if stopped:
            doc["stop_time"] = datetime.now(UTC).isoformat()
            doc["duration_s"] = round(time.monotonic() - rec.started_mono, 3)
            doc["message_counts"] = {t: s.count for t, s in rec.writer.topics.items()}
            doc["bytes"] = rec.writer.byte_count
            doc["stop_drain"] = rec.drain_report
        return doc

    def _emit_metadata(self, rec: Recording, publish: bool = True) -> None:
        """Write the run's metadata message into the bag (and publish it)."""
        if publish:
            self.meta_pub.publish(rec.metadata)
        topic = self._fq(METADATA_TOPIC)
        rec.writer.add_topic(topic, "superb_msgs/msg/RunMetadata", [to_bag_qos(METADATA_QOS)])
        rec.writer.write(topic, self._now_ns(), serialize_message(rec.metadata))

    def _write_run_yaml(self, rec: Recording, stopped: bool = False,
                        merge_pending: bool = False) -> None:
        doc = self._metadata_doc(rec, stopped)
        doc["segments"] = [s.name for s in rec.writer.segments]
        doc["storage"] = rec.writer.storage
        doc["compression"] = rec.writer.compression
        if merge_pending:
            doc["merge"] = {"state": "pending"}
        write_text_atomic(rec.run_dir / "run.yaml", dump_yaml(doc))

    # --- timers ------------------------------------------------------------------------------
    def _rotate(self) -> None:
        rec = self.recording
        if rec is None:
            return
        try:
            rec.writer.maybe_rotate()
        except (OSError, RecordingError) as exc:
            self._fail(exc)

    def _check_disk(self) -> None:
        rec = self.recording
        if rec is None:
            return
        threshold = float(self.get_parameter("min_free_mb").value)
        free = free_mb(rec.run_dir)
        if free < threshold:
            self.get_logger().error(f"disk full: {free:.0f} MB free < min_free_mb={threshold:.0f}")
            self.stop(f"disk full: {free:.0f} MB free, below min_free_mb={threshold:.0f}")

    def _progress(self) -> None:
        rec = self.recording
        if rec is None:
            return
        parts = []
        for topic, spec in sorted(rec.writer.topics.items()):
            delta = spec.count - rec.last_progress.get(topic, 0)
            rec.last_progress[topic] = spec.count
            parts.append(f"{topic} {spec.count} (+{delta}, {spec.nbytes / 1e6:.1f} MB)")
        self.get_logger().info(
            f"{rec.campaign}/{rec.run_id} {time.monotonic() - rec.started_mono:.0f} s, "
            f"{len(rec.writer.segments)} segments: " + "; ".join(parts)
        )


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="recorder",
        description="Record the rig's topics to crash-safe rosbag2 bags (docs/recording.md). "
        "Without --campaign: wait for recorder/start and recorder/stop service calls.",
    )
    parser.add_argument("--campaign", help="record one run now into <bags_root>/CAMPAIGN/RUN/")
    parser.add_argument("--run", help="run id (with --campaign)")
    parser.add_argument("--duration", type=float, default=0.0,
                        help="s; stop after this long (default: until SIGINT/SIGTERM)")
    parser.add_argument("--metadata-yaml", default="", help="YAML text stored as run metadata")
    parser.add_argument("--bags-root", help="override the bags_root parameter")
    parser.add_argument("--storage", choices=["mcap", "sqlite3"], help="override storage")
    parser.add_argument("--compression", choices=sorted(COMPRESSIONS),
                        help="override compression (zstd: mcap chunks)")
    parser.add_argument("--topics", nargs="+", help="override the topics parameter")
    args = parser.parse_args(list(argv))
    if bool(args.campaign) != bool(args.run):
        parser.error("--campaign and --run go together")
    if args.duration < 0:
        parser.error("--duration must be >= 0")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv if argv is None else argv)
    args = parse_args(remove_ros_args(argv)[1:])
    overrides = []
    if args.bags_root:
        overrides += ["-p", f"bags_root:={args.bags_root}"]
    if args.storage:
        overrides += ["-p", f"storage:={args.storage}"]
    if args.compression:
        overrides += ["-p", f"compression:={args.compression}"]
    if args.topics:
        overrides += ["-p", "topics:=[" + ",".join(f"'{t}'" for t in args.topics) + "]"]
    ros_argv = argv + (["--ros-args", *overrides] if overrides else [])
    # the first signal drains and closes the bag; a second one closes it at once
    with NodeRunner(ros_argv, raise_on_second_sigint=False) as runner:
        try:
            node = runner.add(Recorder())
        except (ParameterError, ParameterException) as exc:
            print(f"recorder: refused to start: {exc}", file=sys.stderr)
            return 2
        services = RecorderServices(node, runner.executor.create_task)
        # (at_stop runs last-registered first: the merges queued by the stop below run to the
        # end unless a second signal comes)
        runner.at_stop(lambda: node.merges.finish(lambda: len(runner.stop.names) < 2))
        runner.at_stop(services.close)
        # (at_stop runs last-registered first: an open bag is closed before the services go)
        runner.at_stop(lambda: node.recording is not None and node.stop(
            f"interrupted: {runner.stop.names[0]}" if runner.stop.names else "interrupted"))
        services.start()
        deadline = None
        if args.campaign:
            ok, message, _ = node.start(args.campaign, args.run, args.metadata_yaml,
                                        f"cli (duration {args.duration:g} s)")
            if not ok:
                node.get_logger().error(message)
                return 2
            if args.duration > 0:
                deadline = time.monotonic() + args.duration
        handled = 0

        def done() -> bool:
            nonlocal handled, deadline
            signals = runner.stop.names
            if len(signals) > handled:
                handled = len(signals)
                if node.recording is None:
                    return True
                if handled > 1 or node.draining:  # a second signal: close at once
                    node.stop(f"interrupted: {signals[0]}")
                    return True
                node.request_stop(f"interrupted: {signals[0]}", max_drain_s=SIGNAL_DRAIN_MAX_S)
            if deadline is not None and time.monotonic() >= deadline and node.recording \
                    is not None and not node.draining:
                node.request_stop("completed: duration elapsed")
                deadline = None
            # stopped (drained), by itself (disk full, write error) or by service
            return bool(args.campaign or signals) and node.recording is None

        runner.spin(done, stop_on_signal=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())

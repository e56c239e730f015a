"""The bag recorder node: raw subscriptions written to crash-safe segmented bags, one per run.

Service mode (used by the sequencer): ``recorder/start`` (superb_msgs/StartRecording) opens
``<bags_root>/<campaign>/<run_id>/``, ``recorder/stop`` (superb_msgs/StopRecording) drains, then
closes it (``services``). CLI mode: ``recorder --campaign C --run R [--duration S]`` records at
once until the duration elapses or SIGINT/SIGTERM. The run metadata (superb_msgs/RunMetadata)
is published latched on ``experiment/metadata``, written into the bag at start and stop, and
kept beside it as ``run.yaml``. The decisions (start refusals, the drain, the stop's report,
the CLI's stops) are in the ROS-free ``run``; this node does the ROS side, on one thread: the
writer is only touched by the executor's thread (docs/recording.md).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from rclpy.utilities import remove_ros_args
from rosbags.typesys import Stores, get_typestore

from superb_common import NodeParameters, NodeRunner, ParameterError
from superb_experiments.recording.layout import (
    RecordingError,
    RunExistsError,
    dump_yaml,
    write_text_atomic,
)
from superb_experiments.recording.merge import is_fault, merged_name
from superb_experiments.recording.merge_jobs import BackgroundMerges
from superb_experiments.recording.msgtypes import (
    METADATA_QOS,
    METADATA_TOPIC,
    parse_topic_entry,
    to_bag_qos,
)
from superb_experiments.recording.parameters import (
    check_parameters,
    parameter_overrides,
    parameter_table,
    parse_args,
)
from superb_experiments.recording.provenance import (
    checkout_root,
    free_mb,
    git_commit,
    software_version,
)
from superb_experiments.recording.reader import custom_types
from superb_experiments.recording.run import (
    RECORDED_PARAMETERS,
    CliStop,
    Recording,
    StopResult,
    disk_full,
    drain_timeout,
    metadata_doc,
    not_recording,
    plan_drain,
    plan_start,
    progress_line,
    run_yaml_doc,
    stop_message,
    stop_reason_for,
)
from superb_experiments.recording.services import RecorderServices
from superb_experiments.recording.subscriptions import RawSubscriptions
from superb_experiments.recording.writer import SegmentedBagWriter
from superb_msgs.msg import RunMetadata


class Recorder(Node):
    """Subscribes raw to the configured topics and records runs on request."""

    def __init__(self) -> None:
        super().__init__("recorder")
        root = checkout_root()
        self.params = NodeParameters(self)
        self.params.declare_all(parameter_table(root))
        self.params.on_change(check=check_parameters)
        self.add_post_set_parameters_callback(self._on_sim_time)

        self.typestore = get_typestore(Stores.ROS2_JAZZY)
        self.typestore.register(custom_types())
        self.git_commit = git_commit(root)
        self.software_version = software_version()
        self.recording: Recording | None = None
        self._drain_timer: Any = None
        self.last_stop: dict[str, Any] | None = None
        entries = [parse_topic_entry(e) for e in self.get_parameter("topics").value]
        self.raw_subs = RawSubscriptions(
            self, [(n, t) for n, t in entries if n != METADATA_TOPIC],  # ours: written directly
            int(self.get_parameter("queue_depth").value), self.typestore, self._on_message)
        self._on_sim_time()
        self.meta_pub = self.create_publisher(RunMetadata, METADATA_TOPIC, METADATA_QOS)
        self.raw_subs.discover()
        self.create_timer(1.0, self.raw_subs.discover)
        seg = float(self.get_parameter("segment_duration").value)
        self.create_timer(min(0.25, seg / 2), self._rotate)
        self.create_timer(1.0, self._check_disk)
        self.merges = BackgroundMerges(self.get_logger().info, self.get_logger().warn)
        self.create_timer(0.5, self.merges.poll)
        period = float(self.get_parameter("progress_period").value)
        if period > 0:
            self.create_timer(period, self._progress)
        self.get_logger().info(
            f"recorder ready: {len(self.raw_subs.subs)} topics subscribed, "
            f"{len(self.raw_subs.pending)} waiting for a publisher, bags in "
            f"{self.get_parameter('bags_root').value}, commit {self.git_commit or '?'}"
        )

    # --- parameters ------------------------------------------------------------------------------
    def _on_sim_time(self, params: list[Parameter] | None = None) -> None:
        """The receive clock: wall time (cheap) unless use_sim_time (rclpy's own parameter),
        switched at run time too."""
        if params is None or any(p.name == "use_sim_time" for p in params):
            sim = self.get_parameter("use_sim_time").value
            self._now_ns = (lambda: self.get_clock().now().nanoseconds) if sim else time.time_ns

    # --- messages ----------------------------------------------------------------------------
    def _on_message(self, topic: str, msgtype: str, data: bytes) -> None:
        rec = self.recording
        if rec is None:
            return
        now = self._now_ns()
        try:
            if topic not in rec.writer.topics:
                rec.writer.add_topic(topic, msgtype, self.raw_subs.offered(topic))
            rec.writer.write(topic, now, data)
        except (OSError, RecordingError) as exc:
            self._fail(exc)
            return
        rec.last_rx[topic] = (now, data)  # a reference: the writer has copied the bytes
        if rec.drain is not None:
            rec.drain.observe(topic, data, now)
            if rec.drain.complete:
                self._finish_drain()

    # --- start / stop ------------------------------------------------------------------------
    def start(self, campaign: str, run_id: str, metadata_yaml: str,
              reason: str) -> tuple[bool, str, str]:
        """Open a run; returns (success, message, bag_path). Refusals: ``run.plan_start``, an
        existing run folder, a writer that cannot open."""
        if self.recording is not None:
            r = self.recording
            return False, f"already recording {r.campaign}/{r.run_id}", str(r.run_dir)
        root = Path(str(self.get_parameter("bags_root").value))
        plan = plan_start(campaign, run_id, metadata_yaml, root, free_mb(root),
                          float(self.get_parameter("min_free_mb").value),
                          str(self.get_parameter("on_exists").value))
        if isinstance(plan, str):
            return False, plan, ""
        run_dir, note = plan.run_dir, plan.note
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
                        time.monotonic(), note, plan.user_meta)
        meta.metadata_yaml = dump_yaml(self._metadata_doc(rec))
        self.recording = rec
        try:
            for name, msgtype in self.raw_subs.types.items():  # every topic, even if silent
                writer.add_topic(self.raw_subs.fq(name), msgtype, self.raw_subs.offered(name))
            self._emit_metadata(rec)
            self._write_run_yaml(rec)
        except (OSError, RecordingError) as exc:
            self._fail(exc)
            return False, f"cannot start recording: {exc}", str(run_dir)
        self.get_logger().info(f"recording {campaign}/{run_dir.name} to {run_dir}{note}")
        return True, f"recording to {run_dir}{note}", str(run_dir)

    def stop(self, reason: str) -> StopResult:
        """Close the run at once; returns (success, message, bag_path, messages_written)."""
        rec = self.recording
        if rec is None:
            return not_recording(self.last_stop)
        self.recording = None
        rec.end_drain()  # stopped while draining (e.g. disk full): the report so far
        if self._drain_timer is not None:
            self.destroy_timer(self._drain_timer)
            self._drain_timer = None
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
        message += stop_message(rec, reason, merged_name(rec.run_dir, rec.writer.suffix)
                                if merge else None)
        if merge:  # after the answer's facts are final: the child rewrites the bag's files
            self.merges.submit(rec.run_dir, fsync=rec.writer.fsync,
                               min_free_mb=float(self.get_parameter("min_free_mb").value))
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
        """Whether a stop is waiting for in-flight messages."""
        return self.recording is not None and self.recording.drain is not None

    def request_stop(self, reason: str, on_done: Callable[[StopResult], None] | None = None,
                     max_drain_s: float | None = None) -> None:
        """Stop after draining in-flight messages (``run.plan_drain``); ``on_done`` gets
        :meth:`stop`'s result.

        Asynchronous: returns at once; the bag closes when the last live topic delivered a
        message from after now, or when the drain timeout (s, at most ``max_drain_s``) expires
        (checked every 20 ms). While draining, a second request only adds its ``on_done``.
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
        timeout = drain_timeout(float(self.get_parameter("stop_drain_timeout").value),
                                max_drain_s)
        if timeout <= 0:
            self.stop(reason)
            return
        own = self.raw_subs.fq(METADATA_TOPIC)
        drain = plan_drain(
            self._now_ns(), timeout, [t for t in rec.writer.topics if t != own], rec.last_rx,
            {self.raw_subs.fq(t) for t in self.get_parameter("stop_drain_exclude").value},
            self.count_publishers, self.raw_subs.has_header)
        rec.drain, rec.drain_reason = drain, reason
        if drain.complete:
            self._finish_drain()
            return
        self.get_logger().info(f"stopping {rec.campaign}/{rec.run_id} ({reason}): waiting up to "
                               f"{timeout:g} s for {', '.join(sorted(drain.waiting))}")
        self._drain_timer = self.create_timer(0.02, self._drain_tick)

    def _drain_tick(self) -> None:
        rec = self.recording
        if rec is not None and rec.drain is not None and rec.drain.expired():
            self._finish_drain()

    def _finish_drain(self) -> None:
        rec = self.recording
        if rec is None or rec.drain is None:
            return
        report = rec.end_drain()
        if report["timed_out"]:
            self.get_logger().warn(
                f"{rec.campaign}/{rec.run_id}: no message from after the stop within "
                f"{report['timeout_s']:g} s on {', '.join(report['timed_out'])}")
        self.stop(rec.drain_reason)

    def _fail(self, exc: BaseException) -> None:
        """A write failed (e.g. disk full): stop, keeping all complete segments."""
        rec = self.recording
        if rec is None:
            return
        self.get_logger().error(f"write failed on {rec.run_dir}: {exc}")
        try:
            rec.writer.abort()
        except OSError as exc2:
            self.get_logger().error(f"abort failed too: {exc2}")
        self.stop(stop_reason_for(exc))

    def _metadata_doc(self, rec: Recording, stopped: bool = False) -> dict[str, Any]:
        values = {name: self.get_parameter(name).value for name in RECORDED_PARAMETERS}
        return metadata_doc(rec, values, self.software_version, self.git_commit, time.time(),
                            time.monotonic(), stopped)

    def _emit_metadata(self, rec: Recording, publish: bool = True) -> None:
        """Write the run's metadata message into the bag (and publish it)."""
        if publish:
            self.meta_pub.publish(rec.metadata)
        topic = self.raw_subs.fq(METADATA_TOPIC)
        rec.writer.add_topic(topic, "superb_msgs/msg/RunMetadata", [to_bag_qos(METADATA_QOS)])
        rec.writer.write(topic, self._now_ns(), serialize_message(rec.metadata))

    def _write_run_yaml(self, rec: Recording, stopped: bool = False,
                        merge_pending: bool = False) -> None:
        doc = run_yaml_doc(rec, self._metadata_doc(rec, stopped), merge_pending)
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
        reason = disk_full(free_mb(rec.run_dir), float(self.get_parameter("min_free_mb").value))
        if reason is not None:
            self.get_logger().error(reason)
            self.stop(reason)

    def _progress(self) -> None:
        rec = self.recording
        if rec is not None:
            self.get_logger().info(progress_line(rec, time.monotonic() - rec.started_mono))


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv if argv is None else argv)
    args = parse_args(remove_ros_args(argv)[1:])
    overrides = parameter_overrides(args)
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
        stopper = CliStop()
        if args.campaign:
            ok, message, _ = node.start(args.campaign, args.run, args.metadata_yaml,
                                        f"cli (duration {args.duration:g} s)")
            if not ok:
                node.get_logger().error(message)
                return 2
            stopper.started(args.duration)

        def done() -> bool:
            signals = runner.stop.names
            action = stopper.decide(signals, node.recording is not None, node.draining)
            if action is not None and action.at_once:
                node.stop(action.reason)
            elif action is not None:
                node.request_stop(action.reason, max_drain_s=action.max_drain_s)
            # stopped (drained), by itself (disk full, write error) or by service
            return bool(args.campaign or signals) and node.recording is None

        runner.spin(done, stop_on_signal=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())

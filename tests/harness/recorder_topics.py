"""Shared helpers of the recorder, recovery, replay and analysis tests.

``FakeRig`` publishes the rig's topics from the test node like the real drivers would (load-cell
blocks of 100 samples at 100 Hz with a gap-free sample counter, joint states, drive state,
wrench, diagnostics), so what reaches the bag can be checked message by message.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
from ruamel.yaml import YAML

BLOCK_SAMPLES = 100


def qos_reliable(depth: int = 1000) -> Any:
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)


class FakeRig:
    """Publishers of the rig topics on ``node``, driven by a 100 Hz timer while ``running``."""

    def __init__(self, node: Any, rate_hz: float = 100.0) -> None:
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
        from geometry_msgs.msg import WrenchStamped
        from sensor_msgs.msg import JointState

        from superb_msgs.msg import DriveAxisState, DriveState, LoadCellBlock

        self.node = node
        self.types = (LoadCellBlock, JointState, DriveState, DriveAxisState, WrenchStamped,
                      DiagnosticArray, DiagnosticStatus)
        q = qos_reliable()
        self.pub_blocks = node.create_publisher(LoadCellBlock, "loadcell/blocks", q)
        self.pub_joints = node.create_publisher(JointState, "joint_states", q)
        self.pub_drive = node.create_publisher(DriveState, "drive/state", q)
        self.pub_wrench = node.create_publisher(WrenchStamped, "loadcell/wrench", q)
        self.pub_diag = node.create_publisher(DiagnosticArray, "diagnostics", q)
        self.sent = 0  # blocks published
        self.running = False
        self.timer = node.create_timer(1.0 / rate_hz, self.tick)

    def tick(self) -> None:
        if not self.running:
            return
        (LoadCellBlock, JointState, DriveState, DriveAxisState, WrenchStamped, DiagnosticArray,
         DiagnosticStatus) = self.types
        i = self.sent
        n = BLOCK_SAMPLES
        stamp = self.node.get_clock().now().to_msg()
        block = LoadCellBlock(first_sample_index=i * n, sample_rate=10_000.0, sample_count=n)
        block.header.stamp = stamp
        block.header.frame_id = "loadcell_link"
        block.raw_counts = (np.arange(3 * n, dtype=np.int32) * 7 + i) % 8_000_000
        block.cell_forces = np.full(3 * n, 0.5 * i, dtype=np.float32)
        block.fx = np.sin(np.arange(n, dtype=np.float32) + i).astype(np.float32)
        block.fy = np.full(n, -1.0, dtype=np.float32)
        block.mz = np.linspace(0.0, 1.0, n, dtype=np.float32)
        block.saturation = np.zeros(n, dtype=np.uint8)
        self.pub_blocks.publish(block)
        joints = JointState(name=["actuator_1", "actuator_2"], position=[0.001 * i, -0.5],
                            velocity=[0.1, 0.0], effort=[0.2, 0.0])
        joints.header.stamp = stamp
        self.pub_joints.publish(joints)
        wrench = WrenchStamped()
        wrench.header.stamp = stamp
        wrench.wrench.force.x = float(i)
        self.pub_wrench.publish(wrench)
        if i % 10 == 0:
            drive = DriveState(armed=True, sync_period=0.001, malformed_frames=i)
            drive.header.stamp = stamp
            drive.axes = [DriveAxisState(joint_name=f"actuator_{k}", node_id=k,
                                         state="OPERATION_ENABLED", position=0.1 * k)
                          for k in (1, 2)]
            self.pub_drive.publish(drive)
            diag = DiagnosticArray(status=[DiagnosticStatus(name="loadcell", message=f"ok {i}")])
            diag.header.stamp = stamp
            self.pub_diag.publish(diag)
        self.sent += 1

    @property
    def publishers(self) -> list[Any]:
        return [self.pub_blocks, self.pub_joints, self.pub_drive, self.pub_wrench, self.pub_diag]


def committed(run_dir: Path, topic: str) -> int:
    """Messages of ``topic`` in the complete segments listed by the bag's metadata.yaml."""
    path = Path(run_dir) / "metadata.yaml"
    if not path.is_file():
        return 0
    try:
        meta = YAML(typ="safe").load(path.read_text())["rosbag2_bagfile_information"]
    except Exception:  # being replaced right now: try again at the next poll
        return 0
    for entry in meta["topics_with_message_count"]:
        if entry["topic_metadata"]["name"] == topic:
            return int(entry["message_count"])
    return 0


def run_yaml(run_dir: Path) -> dict[str, Any]:
    path = Path(run_dir) / "run.yaml"
    return YAML(typ="safe").load(path.read_text()) if path.is_file() else {}


def start_recorder(ros_graph: Any, bags: Path, *params: str, args: tuple[str, ...] = (),
                   merge: bool = False) -> Any:
    """Start the real ``recorder`` on ``bags`` (``params``: more ``-p name:=value`` ros args).

    ``merge`` is ``merge_at_stop``: off unless a test is about the merged file, so that the
    others check the segments the recorder wrote without racing the background merge.
    """
    return ros_graph.start(
        "superb_experiments", "recorder", *args,
        ros_args=["-p", f"bags_root:={bags}", "-p", f"merge_at_stop:={str(merge).lower()}",
                  *params],
    )


@dataclasses.dataclass
class RecorderSession:
    """A started recorder (its process), the test node's ``FakeRig`` it subscribes to, and the
    ``recorder/start`` and ``recorder/stop`` clients."""

    process: Any
    rig: FakeRig
    start: Any
    stop: Any


def recorder_session(ros_graph: Any, bags: Path, *params: str, merge: bool = False
                     ) -> RecorderSession:
    """:func:`start_recorder`, a ``FakeRig`` on the test node and the service clients, returned
    once the recorder has subscribed to every rig topic."""
    process = start_recorder(ros_graph, bags, *params, merge=merge)
    rig = FakeRig(ros_graph.node)
    start, stop = recorder_clients(ros_graph.node)
    wait_recorder_subscribed(ros_graph, rig)
    return RecorderSession(process, rig, start, stop)


def merge_state(run_dir: Path) -> str:
    """``merge.state`` of the run's run.yaml (``pending``, ``done``, ``failed``), or ``""``."""
    try:
        return str((run_yaml(run_dir).get("merge") or {}).get("state", ""))
    except Exception:  # being replaced right now: try again at the next poll
        return ""


def wait_merged(ros_graph: Any, run_dir: Path, timeout: float = 30.0) -> None:
    """Wait until the recorder's background merge of ``run_dir`` has finished, and succeeded."""
    ros_graph.wait_until(lambda: merge_state(run_dir) in ("done", "failed"), timeout,
                         f"the merge of {run_dir.name}")
    assert merge_state(run_dir) == "done", run_yaml(run_dir).get("merge")


def recorder_clients(node: Any) -> tuple[Any, Any]:
    from superb_msgs.srv import StartRecording, StopRecording

    return (node.create_client(StartRecording, "recorder/start"),
            node.create_client(StopRecording, "recorder/stop"))


def start_req(campaign: str, run_id: str, metadata_yaml: str = "") -> Any:
    from superb_msgs.srv import StartRecording

    return StartRecording.Request(campaign=campaign, run_id=run_id, metadata_yaml=metadata_yaml)


def stop_req(reason: str) -> Any:
    from superb_msgs.srv import StopRecording

    return StopRecording.Request(reason=reason)


def wait_recorder_subscribed(ros_graph: Any, rig: FakeRig) -> None:
    ros_graph.wait_until(
        lambda: all(p.get_subscription_count() > 0 for p in rig.publishers), 30,
        "the recorder subscribing to every rig topic",
    )


def values_equal(a: Any, b: Any, path: str = "msg") -> str | None:
    """None if two deserialized (rosbags) messages are equal by value, else where they differ."""
    if dataclasses.is_dataclass(a) and dataclasses.is_dataclass(b):
        if type(a).__name__ != type(b).__name__:
            return f"{path}: type {type(a).__name__} != {type(b).__name__}"
        for f in dataclasses.fields(a):
            diff = values_equal(getattr(a, f.name), getattr(b, f.name), f"{path}.{f.name}")
            if diff:
                return diff
        return None
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return None if np.array_equal(np.asarray(a), np.asarray(b)) else f"{path}: arrays differ"
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        if len(a) != len(b):
            return f"{path}: length {len(a)} != {len(b)}"
        for k, (x, y) in enumerate(zip(a, b, strict=True)):
            diff = values_equal(x, y, f"{path}[{k}]")
            if diff:
                return diff
        return None
    return None if a == b else f"{path}: {a!r} != {b!r}"


def rerecord(src_run: Path, dst_root: Path, *, compression: str, merge: bool,
             segment_s: float = 0.5) -> Path:
    """``src_run`` written again as the recorder writes a run: segments of ``segment_s`` of
    receive time through ``SegmentedBagWriter`` with ``compression``, its run.yaml beside, then
    merged into one file when ``merge``. Returns ``dst_root/<campaign>/<run_id>``."""
    from superb_experiments.recording.layout import dump_yaml
    from superb_experiments.recording.merge import merge_run
    from superb_experiments.recording.reader import open_run, run_typestore
    from superb_experiments.recording.writer import SegmentedBagWriter

    src_run = Path(src_run)
    dst = Path(dst_root) / src_run.parent.name / src_run.name
    now = [0.0]
    writer = SegmentedBagWriter(dst, run_typestore(), compression=compression,
                                segment_duration=segment_s, fsync=False, clock=lambda: now[0])
    writer.open()
    with open_run(src_run) as run:
        for conn in run.connections:
            ext = conn.ext
            writer.add_topic(conn.topic, conn.msgtype, getattr(ext, "offered_qos_profiles", []))
        for conn, t_ns, raw in run.messages():
            now[0] = t_ns * 1e-9
            writer.write(conn.topic, t_ns, raw)
        doc = dict(run.run_metadata)
    writer.close()
    assert len(writer.segments) > 1
    doc.update(segments=[s.name for s in writer.segments], compression=compression,
               recorder={**(doc.get("recorder") or {}), "compression": compression})
    (dst / "run.yaml").write_text(dump_yaml(doc))
    if merge:
        merge_run(dst, fsync=False)
    return dst

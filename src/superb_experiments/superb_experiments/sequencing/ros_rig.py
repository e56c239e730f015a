"""The sequencer's rig over ROS: :class:`RosRig` meets ``sequencing.rig.Rig`` with the
drive_node (``drive/state``, ``drive/command``, ``drive/set_lock``, ``drive/run_profile``), the
load-cell node (``loadcell/blocks``, ``loadcell/tare``) and the recorder (``recorder/start``,
``recorder/stop``, ``experiment/metadata``); :class:`RosProfile` is a running
``drive/run_profile`` goal. Calls block on futures (at most ``SERVICE_TIMEOUT`` s) while the
node's other threads keep receiving.
"""

from __future__ import annotations

import shutil
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml
from builtin_interfaces.msg import Duration
from rcl_interfaces.srv import GetParameters
from rclpy.action import ActionClient
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from superb_experiments.sequencing.blockhdr import block_counters, block_end_stamp
from superb_experiments.sequencing.planner import Motion
from superb_experiments.sequencing.rig import (
    AxisSnapshot,
    DriveSnapshot,
    LoadCellSnapshot,
    Reply,
)
from superb_experiments.sequencing.spec import Experiment
from superb_msgs.action import RunProfile
from superb_msgs.msg import (
    DriveState,
    ExperimentSpec,
    LoadCellBlock,
    ProfileSpec,
    RunMetadata,
)
from superb_msgs.srv import DriveCommand, SetAxisLock, StartRecording, StopRecording, Tare

__all__ = ["RosProfile", "RosRig", "experiment_from_msg", "trajectory_msg"]

COMMANDS = {"enable": DriveCommand.Request.ENABLE, "disable": DriveCommand.Request.DISABLE,
            "quick_stop": DriveCommand.Request.QUICK_STOP,
            "fault_reset": DriveCommand.Request.FAULT_RESET}
METADATA_QOS = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
BLOCK_QOS = QoSProfile(depth=200, history=HistoryPolicy.KEEP_LAST,
                       reliability=ReliabilityPolicy.RELIABLE)
SERVICE_TIMEOUT = 10.0  # s for a service answer (tare: plus its duration)
#: who an automatic lock confirmation names (SetAxisLock confirmed_by; drive_node refuses it on
#: a bus that is not simulated)
AUTO_CONFIRMER = "simulation"


def experiment_from_msg(spec: ExperimentSpec) -> Experiment:
    """superb_msgs/ExperimentSpec -> core Experiment (0 means "default" in ProfileSpec)."""
    p = spec.profile
    if p.mode == ProfileSpec.MODE_END_EFFECTOR:
        raise ValueError("profile.mode MODE_END_EFFECTOR is not a sequencer experiment "
                         "(use MODE_SINGLE_ACTUATOR or MODE_CHIRP)")
    if p.mode not in (ProfileSpec.MODE_SINGLE_ACTUATOR, ProfileSpec.MODE_CHIRP):
        raise ValueError(f"profile.mode {p.mode} unknown")

    def opt(v: float) -> float | None:
        return float(v) if v else None

    plan_entry: dict[str, Any] = {}
    notes = spec.notes
    try:
        parsed = yaml.safe_load(notes) if notes.strip() else None
    except yaml.YAMLError:
        parsed = None
    if isinstance(parsed, dict) and isinstance(parsed.get("plan_entry"), dict):
        plan_entry = parsed["plan_entry"]
        notes = str(parsed.get("notes", ""))
    return Experiment(
        campaign=spec.campaign, run_id=spec.run_id, dof=int(p.dof),
        build=spec.build or p.build or "balanced",
        kind="sweep" if p.mode == ProfileSpec.MODE_CHIRP else "profile",
        start_theta=(float(p.start_theta[0]), float(p.start_theta[1])),
        goal_theta=(float(p.goal_theta[0]), float(p.goal_theta[1])),
        peak_tip_accel_g=opt(p.peak_tip_accel_g), max_velocity=opt(p.max_velocity),
        max_acceleration=opt(p.max_acceleration), max_jerk=opt(p.max_jerk),
        sample_rate=float(p.sample_rate) or 1000.0, chirp_f0=float(p.chirp_f0),
        chirp_f1=float(p.chirp_f1), chirp_duration=float(p.chirp_duration),
        chirp_amplitude=float(p.chirp_amplitude), repetitions=int(spec.repetitions or 1),
        settle_time=float(spec.settle_time), tare_duration=float(spec.tare_duration),
        notes=notes, plan_entry=plan_entry,
    )


def trajectory_msg(motion: Motion) -> JointTrajectory:
    """Motion -> trajectory_msgs/JointTrajectory (effort = torque feedforward)."""
    msg = JointTrajectory()
    msg.joint_names = list(motion.joint_names)
    t0 = float(motion.t[0])
    points = []
    for i in range(motion.t.size):
        pt = JointTrajectoryPoint()
        pt.positions = motion.q[i].tolist()
        pt.velocities = motion.qd[i].tolist()
        pt.accelerations = motion.qdd[i].tolist()
        pt.effort = motion.tau[i].tolist()
        ns = round((float(motion.t[i]) - t0) * 1e9)
        pt.time_from_start = Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        points.append(pt)
    msg.points = points
    return msg


class RosProfile:
    """A drive/run_profile goal in flight (core.ProfileHandle)."""

    def __init__(self, client: ActionClient, motion: Motion, timeout: float) -> None:
        self._lock = threading.Lock()
        self._progress = 0.0
        self._done = threading.Event()
        self._result: tuple[bool, str] = (False, "no result")
        self._goal_handle: Any = None
        if not client.wait_for_server(timeout_sec=timeout):
            self._finish(False, "drive/run_profile action server not available")
            return
        goal = RunProfile.Goal(trajectory=trajectory_msg(motion))
        future = client.send_goal_async(goal, feedback_callback=self._on_feedback)
        future.add_done_callback(self._on_goal)

    def _finish(self, ok: bool, message: str) -> None:
        with self._lock:
            if not self._done.is_set():
                self._result = (ok, message)
                self._done.set()

    def _on_feedback(self, fb: Any) -> None:
        self._progress = float(fb.feedback.progress)

    def _on_goal(self, future: Any) -> None:
        exc = future.exception()
        if exc is not None:
            self._finish(False, f"sending the goal failed: {exc}")
            return
        handle = future.result()
        if not handle.accepted:
            self._finish(False, "goal rejected by drive_node")
            return
        self._goal_handle = handle
        if self._done.is_set():
            # cancelled (or aborted) while the goal was on its way: the motion must not go on
            handle.cancel_goal_async()
            return
        handle.get_result_async().add_done_callback(self._on_result)

    def _on_result(self, future: Any) -> None:
        exc = future.exception()
        if exc is not None:
            self._finish(False, f"no result: {exc}")
            return
        res = future.result().result
        self._finish(bool(res.success), res.message or ("ok" if res.success else "failed"))

    def done(self) -> bool:
        return self._done.is_set()

    def result(self) -> tuple[bool, str]:
        return self._result

    def progress(self) -> float:
        return self._progress

    def cancel(self) -> None:
        handle = self._goal_handle
        if handle is not None and not self._done.is_set():
            handle.cancel_goal_async()
        self._finish(False, "cancelled")


class RosRig:
    """core.Rig over ROS: newest topic data plus blocking service calls (with timeouts)."""

    def __init__(self, node: Node, group: ReentrantCallbackGroup, bags_root: Path,
                 monitor: Node | None = None) -> None:
        """``monitor``: the node that takes the topic subscriptions (default ``node``); see
        :class:`TopicMonitor`."""
        self.node = node
        self.bags_root = bags_root
        self._lock = threading.Lock()
        self._drive: DriveSnapshot | None = None
        self._lc = LoadCellSnapshot(last_block=None)
        self._stopped: dict[str, str] = {}
        sub_node = node if monitor is None else monitor
        sub_group = group if monitor is None else None  # the monitor's default group
        sub_node.create_subscription(DriveState, "drive/state", self._on_drive, 20,
                                     callback_group=sub_group)
        sub_node.create_subscription(LoadCellBlock, "loadcell/blocks", self._on_block,
                                     BLOCK_QOS, raw=True, callback_group=sub_group)
        sub_node.create_subscription(RunMetadata, "experiment/metadata", self._on_metadata,
                                     METADATA_QOS, callback_group=sub_group)
        self.cmd = node.create_client(DriveCommand, "drive/command", callback_group=group)
        self.lock_cli = node.create_client(SetAxisLock, "drive/set_lock", callback_group=group)
        self.sim_params_cli = node.create_client(GetParameters, "/sim_rig/get_parameters",
                                                 callback_group=group)
        self.tare_cli = node.create_client(Tare, "loadcell/tare", callback_group=group)
        self.start_cli = node.create_client(StartRecording, "recorder/start",
                                            callback_group=group)
        self.stop_cli = node.create_client(StopRecording, "recorder/stop", callback_group=group)
        self.profile_cli = ActionClient(node, RunProfile, "drive/run_profile",
                                        callback_group=group)

    # --- topics ------------------------------------------------------------------------------
    def _on_drive(self, msg: DriveState) -> None:
        axes = {a.joint_name: AxisSnapshot(
            name=a.joint_name, state=a.state, enabled=a.enabled, locked=a.locked,
            lock_pending=a.lock_pending, fault=a.fault, fault_reason=a.fault_reason,
            last_emcy_code=a.last_emcy_code, position=a.position, heartbeat_ok=a.heartbeat_ok,
            velocity=a.velocity)
            for a in msg.axes}
        snap = DriveSnapshot(received=time.monotonic(), armed=msg.armed,
                             running_profile=msg.running_profile, axes=axes,
                             malformed_frames=msg.malformed_frames,
                             simulated_bus=msg.simulated_bus)
        with self._lock:
            self._drive = snap

    def _on_block(self, data: bytes) -> None:
        counters = block_counters(data)  # raw: only the counters are read (100 blocks/s)
        if counters is None:
            msg = deserialize_message(data, LoadCellBlock)
            counters = (msg.first_sample_index, msg.sample_count, msg.gap_before)
        _first, count, gap = counters
        end = block_end_stamp(data)
        mono = time.monotonic()
        # the samples' stamps are ROS (wall) time; the core runs on monotonic time
        until = None if end is None else end - (time.time() - mono)
        with self._lock:
            lc = self._lc
            self._lc = LoadCellSnapshot(last_block=mono, blocks=lc.blocks + 1,
                                        samples=lc.samples + count,
                                        gap_samples=lc.gap_samples + gap,
                                        data_until=until if until is not None
                                        else lc.data_until)

    def _on_metadata(self, msg: RunMetadata) -> None:
        if msg.stop_reason:
            with self._lock:
                self._stopped[msg.bag_path] = msg.stop_reason

    # --- core.Rig ----------------------------------------------------------------------------
    def now(self) -> float:
        return time.monotonic()

    def wait(self, seconds: float) -> None:
        time.sleep(max(0.0, seconds))

    def drive_state(self) -> DriveSnapshot | None:
        with self._lock:
            return self._drive

    def loadcells(self) -> LoadCellSnapshot:
        with self._lock:
            return self._lc

    def recorder_ready(self) -> bool:
        return self.start_cli.wait_for_service(timeout_sec=2.0)

    def recorder_stop_reason(self, bag_path: str) -> str | None:
        with self._lock:
            return self._stopped.get(bag_path)

    def free_disk_mb(self) -> float:
        probe = self.bags_root
        while not probe.exists() and probe != probe.parent:
            probe = probe.parent
        return shutil.disk_usage(probe).free / 1e6

    def _call(self, client: Any, request: Any, timeout: float = SERVICE_TIMEOUT) -> Any:
        """The response, or a string saying why there is none."""
        if not client.wait_for_service(timeout_sec=min(timeout, 5.0)):
            return f"service {client.srv_name} not available"
        done = threading.Event()
        future = client.call_async(request)
        future.add_done_callback(lambda _f: done.set())
        if not done.wait(timeout):
            client.remove_pending_request(future)
            return f"no answer from {client.srv_name} within {timeout:g} s"
        exc = future.exception()
        if exc is not None:
            return f"{client.srv_name} failed: {exc}"
        return future.result()

    def simulated_plant(self) -> dict[str, str] | None:
        """Which as-built parameters the simulated plant uses (sim_rig's ``as_built_name`` and
        ``as_built_sha256``), for the run metadata; None on a rig without sim_rig."""
        if not self.sim_params_cli.wait_for_service(timeout_sec=0.5):
            return None
        res = self._call(self.sim_params_cli,
                         GetParameters.Request(names=["as_built_name", "as_built_sha256"]), 2.0)
        if isinstance(res, str) or len(res.values) != 2:
            return None
        return {"as_built_name": res.values[0].string_value,
                "as_built_sha256": res.values[1].string_value}

    def drive_command(self, command: str, joints: Sequence[str]) -> Reply:
        timeout = 3.0 if command == "quick_stop" else SERVICE_TIMEOUT  # aborts stay quick
        res = self._call(self.cmd, DriveCommand.Request(command=COMMANDS[command],
                                                        joint_names=list(joints)), timeout)
        return Reply(False, res) if isinstance(res, str) else Reply(res.success, res.message)

    def set_lock(self, joint: str, lock: bool, confirmed: bool) -> Reply:
        """drive/set_lock; the sequencer confirms only automatically (``auto_confirm_locks``,
        a simulated bus), so a confirmation it sends names :data:`AUTO_CONFIRMER`."""
        res = self._call(self.lock_cli, SetAxisLock.Request(
            joint_name=joint, lock=lock, confirmed=confirmed,
            confirmed_by=AUTO_CONFIRMER if confirmed else ""))
        return Reply(False, res) if isinstance(res, str) else Reply(res.success, res.message)

    def tare(self, duration: float) -> Reply:
        res = self._call(self.tare_cli, Tare.Request(duration=float(duration)),
                         SERVICE_TIMEOUT + duration)
        if isinstance(res, str):
            return Reply(False, res)
        return Reply(res.success, res.message, data={
            "offsets": [float(v) for v in res.offsets], "samples_used": int(res.samples_used)})

    def start_recording(self, campaign: str, run_id: str, metadata_yaml: str) -> Reply:
        res = self._call(self.start_cli, StartRecording.Request(
            campaign=campaign, run_id=run_id, metadata_yaml=metadata_yaml))
        if isinstance(res, str):
            return Reply(False, res)
        return Reply(res.success, res.message, bag_path=res.bag_path)

    def stop_recording(self, reason: str) -> Reply:
        res = self._call(self.stop_cli, StopRecording.Request(reason=reason))
        if isinstance(res, str):
            return Reply(False, res)
        return Reply(res.success, res.message, bag_path=res.bag_path,
                     data={"messages_written": int(res.messages_written)})

    def start_profile(self, motion: Motion) -> RosProfile:
        return RosProfile(self.profile_cli, motion, timeout=5.0)

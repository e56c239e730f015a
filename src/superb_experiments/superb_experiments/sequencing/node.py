"""The experiment sequencer node: action server ``experiment/run`` (superb_msgs/RunExperiment).

Thin ROS shell around ``sequencing.core.ExperimentRunner``: :class:`RosRig` implements the rig
interface with the drive_node (``drive/state``, ``drive/command``, ``drive/set_lock``,
``drive/run_profile``), the load-cell node (``loadcell/blocks``, ``loadcell/tare``) and the
recorder (``recorder/start``, ``recorder/stop``, ``experiment/metadata``). Profiles are planned
in-process with superb_kinematics (see sequencing/planner.py). One experiment at a time; the
run executes in an executor thread and blocks on futures, the other threads keep receiving.
Progress goes to the action feedback and to ``experiment/status``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import yaml
from builtin_interfaces.msg import Duration
from rcl_interfaces.srv import GetParameters
from rclpy.action import ActionClient, ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.utilities import remove_ros_args
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from superb_common import NodeParameters, NodeRunner, Param, SpinThread, make_executor
from superb_experiments.sequencing.blockhdr import block_counters, block_end_stamp
from superb_experiments.sequencing.core import (
    AxisSnapshot,
    DriveSnapshot,
    ExperimentRunner,
    LoadCellSnapshot,
    Progress,
    Reply,
    SequencerConfig,
    State,
    auto_confirm_refusal,
)
from superb_experiments.sequencing.planner import Motion, Planner, SlowMoveLimits
from superb_experiments.sequencing.spec import Experiment
from superb_msgs.action import RunExperiment, RunProfile
from superb_msgs.msg import (
    DriveState,
    ExperimentSpec,
    ExperimentStatus,
    LoadCellBlock,
    ProfileSpec,
    RunMetadata,
)
from superb_msgs.srv import DriveCommand, SetAxisLock, StartRecording, StopRecording, Tare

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
        kw = {"callback_group": group}
        sub_node, sub_kw = (node, kw) if monitor is None else (monitor, {})
        sub_node.create_subscription(DriveState, "drive/state", self._on_drive, 20, **sub_kw)
        sub_node.create_subscription(LoadCellBlock, "loadcell/blocks", self._on_block,
                                     BLOCK_QOS, raw=True, **sub_kw)
        sub_node.create_subscription(RunMetadata, "experiment/metadata", self._on_metadata,
                                     METADATA_QOS, **sub_kw)
        self.cmd = node.create_client(DriveCommand, "drive/command", **kw)
        self.lock_cli = node.create_client(SetAxisLock, "drive/set_lock", **kw)
        self.sim_params_cli = node.create_client(GetParameters, "/sim_rig/get_parameters", **kw)
        self.tare_cli = node.create_client(Tare, "loadcell/tare", **kw)
        self.start_cli = node.create_client(StartRecording, "recorder/start", **kw)
        self.stop_cli = node.create_client(StopRecording, "recorder/stop", **kw)
        self.profile_cli = ActionClient(node, RunProfile, "drive/run_profile", **kw)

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


def parameter_table(bags_root: Path) -> dict[str, Param]:
    """The sequencer's parameters: the model is read-only (the planner is built from it at
    start-up); every other one is applied from the next experiment on (a running one keeps the
    configuration it started with)."""
    d, s = SequencerConfig(), SlowMoveLimits()
    return {
        "auto_confirm_locks": Param(False, "confirm mechanical locks automatically, simulated "
                                    "drive bus only (drive/state simulated_bus: a change to "
                                    "true is refused otherwise, and so is a run); false = wait "
                                    "for the operator's drive/set_lock confirmed=true"),
        "model_params": Param("superb", "superb_kinematics parameter set (superb | ds4 | YAML "
                              "path)", read_only=True),
        "bags_root": Param(str(bags_root), "folder the recorder writes to (for the free-space "
                           "check)"),
        "lock_timeout": Param(d.lock_timeout, "s for an automatic lock to show", (0.1, 600.0)),
        "operator_timeout": Param(d.operator_timeout, "s to wait for the operator to confirm "
                                  "a lock", (1.0, 86400.0)),
        "enable_timeout": Param(d.enable_timeout, "s for ENABLE to show", (0.1, 600.0)),
        "drive_timeout": Param(d.drive_timeout, "s without drive/state = drive_node lost "
                               "(abort)", (0.05, 60.0)),
        "loadcell_timeout": Param(d.loadcell_timeout, "s without loadcell/blocks = DAQ "
                                  "disconnected (abort)", (0.05, 60.0)),
        "preflight_window": Param(d.preflight_window, "s of gap-free load-cell blocks required "
                                  "in preflight", (0.0, 60.0)),
        "min_free_mb": Param(d.min_free_mb, "MB free for bags required in preflight",
                             (0.0, 1e12)),
        "pre_roll": Param(d.pre_roll, "s recorded at rest before the motion", (0.0, 60.0)),
        "flush_time": Param(d.flush_time, "s recorded beyond the settle time, for messages "
                            "still in flight to the recorder", (0.0, 60.0)),
        "enable_attempts": Param(d.enable_attempts, "ENABLE tries before a run is aborted "
                                 "(transient SDO errors)", (1, 10)),
        "position_tolerance": Param(d.position_tolerance, "rad allowed between the rig and "
                                    "the start pose", (1e-5, 1.0)),
        "motion_margin": Param(d.motion_margin, "s allowed beyond a motion's planned duration",
                               (0.1, 600.0)),
        "move_max_velocity": Param(s.max_velocity, "rad/s of the positioning moves",
                                   (0.01, 10.0)),
        "move_max_acceleration": Param(s.max_acceleration, "rad/s^2 of the positioning moves",
                                       (0.01, 100.0)),
        "move_max_jerk": Param(s.max_jerk, "rad/s^3 of the positioning moves", (0.1, 10000.0)),
    }


#: SequencerConfig fields set from the parameter of the same name
CONFIG_PARAMETERS = ("auto_confirm_locks", "lock_timeout", "operator_timeout", "enable_timeout",
                     "drive_timeout", "loadcell_timeout", "preflight_window", "min_free_mb",
                     "pre_roll", "flush_time", "enable_attempts", "position_tolerance",
                     "motion_margin")


def sequencer_config(values: Mapping[str, Any]) -> SequencerConfig:
    return replace(SequencerConfig(), **{name: values[name] for name in CONFIG_PARAMETERS})


def slow_move_limits(values: Mapping[str, Any]) -> SlowMoveLimits:
    return SlowMoveLimits(max_velocity=values["move_max_velocity"],
                          max_acceleration=values["move_max_acceleration"],
                          max_jerk=values["move_max_jerk"])


class TopicMonitor:
    """A node ``sequencer_monitor`` for the sequencer's subscriptions, spun by its own
    EventsExecutor thread.

    loadcell/blocks arrive at 100 Hz; on the sequencer's MultiThreadedExecutor (needed for the
    blocking service calls of a run) every message cost about 2 ms of CPU, a quarter of a core
    in total, on a 2-core machine that also runs the simulated rig. The EventsExecutor costs a
    fraction of that; the callbacks only update snapshots under a lock.
    """

    def __init__(self) -> None:
        self.node = Node("sequencer_monitor")
        executor = make_executor("events")
        executor.add_node(self.node)
        self._spinner = SpinThread(executor, "sequencer-monitor").start()

    def close(self) -> None:
        self._spinner.close()
        self.node.destroy_node()


class Sequencer(Node):
    """Action server experiment/run; one experiment at a time."""

    def __init__(self, monitor: Node | None = None) -> None:
        super().__init__("sequencer")
        root = Path(os.environ.get("SUPERB_ROOT") or os.getcwd()) / "bags"
        self.params = NodeParameters(self)
        p = self.params.declare_all(parameter_table(root))
        self.config = sequencer_config(p)
        self.planner = Planner(str(p["model_params"]), slow_move_limits(p))
        bags_root = p["bags_root"]
        self.group = ReentrantCallbackGroup()
        self.rig = RosRig(self, self.group, Path(str(bags_root)), monitor)
        # (start-up values pass: drive/state says later whether the bus is simulated, and a run
        # with auto_confirm_locks is refused in its preflight when it is not)
        self._started = False
        self.params.on_change(self._apply_parameters, self._check_parameters)
        self._started = True
        self.status_pub = self.create_publisher(ExperimentStatus, "experiment/status", 10)
        self._busy = threading.Lock()
        self.shutting_down = False
        self._last_fb = 0.0
        self._last_state = ""
        self.server = ActionServer(
            self, RunExperiment, "experiment/run", execute_callback=self._execute,
            goal_callback=self._on_goal, cancel_callback=lambda _g: CancelResponse.ACCEPT,
            callback_group=self.group)
        self.get_logger().info(
            f"sequencer ready (auto_confirm_locks={self.config.auto_confirm_locks}, "
            f"model {self.planner.params.name})")

    def _check_parameters(self, values: Mapping[str, Any], changed: Any) -> str | None:
        """A run-time change of ``auto_confirm_locks`` to true is refused unless the newest
        drive/state says the drive bus is simulated."""
        if self._started and "auto_confirm_locks" in changed and values["auto_confirm_locks"]:
            return auto_confirm_refusal(self.rig.drive_state())
        return None

    def _apply_parameters(self, values: Mapping[str, Any], _changed: Any) -> None:
        """From the next experiment on: each run takes ``self.config`` and ``self.planner`` when
        it starts (a running one keeps its own)."""
        self.config = sequencer_config(values)
        self.planner = Planner(self.planner.params, slow_move_limits(values))
        self.rig.bags_root = Path(str(values["bags_root"]))

    def busy(self) -> bool:
        return self._busy.locked()

    def _on_goal(self, _goal: Any) -> GoalResponse:
        if self._busy.locked() or self.shutting_down:
            self.get_logger().warn("goal rejected: an experiment is running")
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def _status(self, exp: Experiment, p: Progress, goal_handle: Any) -> None:
        now = time.monotonic()
        if p.state.value == self._last_state and now - self._last_fb < 0.1 and p.progress < 1:
            return
        self._last_fb, self._last_state = now, p.state.value
        msg = ExperimentStatus(campaign=exp.campaign, run_id=exp.run_id, state=p.state.value,
                               repetition=p.repetition, repetitions=p.repetitions,
                               progress=float(p.progress), message=p.message)
        msg.header.stamp = self.get_clock().now().to_msg()
        self.status_pub.publish(msg)
        goal_handle.publish_feedback(RunExperiment.Feedback(
            state=p.state.value, repetition=p.repetition, progress=float(p.progress),
            message=p.message))

    def _execute(self, goal_handle: Any) -> RunExperiment.Result:
        result = RunExperiment.Result()
        if not self._busy.acquire(blocking=False):
            goal_handle.abort()
            result.message = "another experiment is running"
            return result
        try:
            try:
                exp = experiment_from_msg(goal_handle.request.spec)
            except ValueError as exc:
                goal_handle.abort()
                result.message = f"refused: {exc}"
                return result
            self.get_logger().info(f"experiment {exp.campaign}/{exp.run_id}: dof {exp.dof} "
                                   f"{exp.kind} {exp.build} x{exp.repetitions}")
            self._last_state = ""
            runner = ExperimentRunner(
                self.rig, self.planner, self.config,
                feedback=lambda p: self._status(exp, p, goal_handle),
                cancelled=lambda: goal_handle.is_cancel_requested or self.shutting_down,
                extra_metadata=self.rig.simulated_plant)
            out = runner.run(exp)
            result.success, result.message = out.success, out.message
            result.bag_paths, result.repetitions_done = out.bag_paths, out.repetitions_done
            # (rclpy fixes a call site's severity at its first call: two separate calls)
            if out.success:
                self.get_logger().info(f"experiment {exp.campaign}/{exp.run_id}: {out.message}")
            else:
                self.get_logger().error(f"experiment {exp.campaign}/{exp.run_id}: {out.message}")
            if out.success:
                goal_handle.succeed()
            elif goal_handle.is_cancel_requested and out.message == "aborted: cancelled":
                goal_handle.canceled()
            else:
                goal_handle.abort()
            return result
        finally:
            self._busy.release()
            idle = ExperimentStatus(state=State.IDLE.value)
            idle.header.stamp = self.get_clock().now().to_msg()
            self.status_pub.publish(idle)


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv if argv is None else argv)
    parser = argparse.ArgumentParser(
        prog="sequencer", description="Action server experiment/run (superb_msgs/RunExperiment):"
        " preflight, move to start, lock, tare, record, run, settle, unlock. Parameters: "
        "auto_confirm_locks (simulation), model_params, bags_root, timeouts (see "
        "docs/experiments.md).")
    parser.parse_args(remove_ros_args(argv)[1:])
    # a second signal does not cut the safe abort of a running experiment short
    with NodeRunner(argv, executor="multi", num_threads=4,
                    raise_on_second_sigint=False) as runner:
        monitor = TopicMonitor()
        runner.at_exit(monitor.close)
        node = runner.add(Sequencer(monitor.node))
        runner.spin()
        # a running experiment aborts safely (quick stop, bag closed) before the node goes
        node.shutting_down = True
        runner.spin_until(lambda: not node.busy(), 15.0, period=0.1)
    return 0


if __name__ == "__main__":
    sys.exit(main())

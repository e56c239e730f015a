"""drive_node: the ROS 2 face of the CiA 402 drive master (superb_drivers.drive.master).

Publishes ``joint_states`` (250 Hz), ``drive/state`` (20 Hz), ``drive/setpoints`` (every SYNC
cycle while an axis is enabled, published in batches) and ``diagnostics`` (1 Hz); serves
``drive/command``, ``drive/set_lock`` and the ``drive/run_profile`` action. All safety logic
lives in the master; this node converts messages and parameters.

The periodic topics are published by one thread of the node (not executor timers): a timer
callback costs the Python executor ~0.5 ms of wait-set bookkeeping, which at 290 callbacks/s was
the largest CPU cost of the simulated rig, and the publishing does not depend on the executor the
node is composed into. :meth:`DriveNode.stop` ends the thread and the master (SYNC) before the
node is destroyed.

Runs against real hardware (``interface:=socketcan channel:=can0``), against ``sim_drives`` in
another process (``interface:=unix channel:=/tmp/superb_can.sock``), or composed in ``sim_rig``.
"""

from __future__ import annotations

import argparse
import gc
import math
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Collection, Mapping
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState

from superb_common import NodeParameters, NodeRunner, Param, ParameterError
from superb_drivers.drive.bus import make_bus
from superb_drivers.drive.limits import (
    AxisLimits,
    TrajectoryRejected,
    model_axis_limits,
    resample,
)
from superb_drivers.drive.master import HIST, DriveError, DriveMaster, MasterConfig
from superb_msgs.action import RunProfile
from superb_msgs.msg import DriveAxisState, DriveState
from superb_msgs.srv import DriveCommand, SetAxisLock

NODE_NAME = "drive_node"


#: s of joint_states the publisher keeps for a subscriber that stopped acknowledging (a link
#: outage between the rig and the lab host): longer than the sequencer's drive watchdog
#: (drive_timeout, 1.5 s on a loaded machine), so an outage the run survives loses none of them
#: on the way to the recorder (100 were 0.4 s: a 0.5 s outage lost 52). drive/state keeps 10:
#: a full history makes Fast DDS repair a reader at once, a deeper one waits for the next
#: heartbeat, and the sequencer's watchdog needs it back soonest (docs/lab-network.md)
OUTAGE_HISTORY_S = 2.0
MAX_JOINT_BURST = 64  # joint_states messages per publishing tick at most (after a stall)
#: the python-can interface of the simulated rig's bus (sim_rig composes drive_node on it)
SIMULATED_BUS = "virtual"
#: parameters that only make sense against the simulated drives: on any other interface they
#: must keep their defaults (refused at start-up and at run time)
SIMULATION_ONLY = ("sync_catch_up", "sync_catch_up_in_profile", "auto_confirm_lock")
#: read-only: fixed at start-up (the bus, the drives' identity, what is written to the drives over
#: SDO at configuration, the publishing schedule); the others are applied at run time (the
#: master's next cycle, or its next profile for the trajectory limits), docs/drives.md
PARAMETERS: dict[str, Param] = {
    "interface": Param("virtual", "python-can interface (socketcan, pcan, ...), virtual (one "
                       "process: the simulated rig) or unix (bridge to sim_drives)",
                       read_only=True),
    "channel": Param("superb_can", "python-can channel (can0, ...; socket path for unix)",
                     read_only=True),
    "bitrate": Param(1_000_000, "CAN bitrate, bit/s", (10_000, 1_000_000), read_only=True),
    "node_ids": Param([1, 2], "CANopen node ids of the drives, in joint order", read_only=True),
    "joint_names": Param(["actuator_1", "actuator_2"], "joint names of the drives "
                         "(docs/graph.md)", read_only=True),
    "eds_path": Param("", "EDS file of the drives; empty = the one installed with the package",
                      read_only=True),
    "master_node_id": Param(127, "node id of this master's heartbeat", (1, 127), read_only=True),
    "sync_rate": Param(1000.0, "SYNC / setpoint rate, Hz (written to the drives, 0x1006)",
                       (10.0, 5000.0), read_only=True),
    "sync_catch_up": Param(0.0, "simulation only (interface virtual), 0 = off (real bus): s a "
                           "SYNC cycle may be late and still be sent (back to back, stamped with "
                           "the time it was due) instead of skipped; docs/drives.md", (0.0, 1.0),
                           read_only=True),
    "sync_catch_up_in_profile": Param(0.0, "simulation only (interface virtual): "
                                      "sync_catch_up while a profile runs (a slip mid-motion "
                                      "jolts the lock-stepped plant)", (0.0, 2.0)),
    "joint_state_rate": Param(250.0, "joint_states rate, Hz: the feedback of every "
                              "(sync_rate / joint_state_rate)-th SYNC", (1.0, 1000.0),
                              read_only=True),
    "state_rate": Param(20.0, "drive/state publish rate, Hz", (0.5, 200.0), read_only=True),
    "params_set": Param("superb", "model parameter set (name or path) for the actuator ranges",
                        read_only=True),
    "range_margin": Param(0.0, "rad removed from both ends of each actuator range (the ranges "
                          "are written to the drives, 0x607D)", (0.0, 0.5), read_only=True),
    "velocity_limit": Param(0.0, "rad/s; 0 = model actuator limit (checked on the next "
                            "profile)", (0.0, 1000.0)),
    "acceleration_limit": Param(3000.0, "rad/s^2 actuator acceleration limit (checked on the "
                                "next profile)", (1.0, 1e6)),
    "torque_limit": Param(0.0, "Nm feedforward / drive max torque (written to the drives, "
                          "0x6072); 0 = model limit", (0.0, 1000.0), read_only=True),
    "following_error_limit": Param(0.05, "rad; beyond it the drives are quick-stopped (below "
                                   "drive_following_error_window)", (1e-5, 1.0)),
    "drive_following_error_window": Param(0.2, "rad, 0x6065: the drive faults beyond it",
                                          (1e-5, 3.0), read_only=True),
    "lock_tolerance": Param(0.002, "rad a locked axis may move before the run faults",
                            (1e-5, 0.5)),
    "start_tolerance": Param(0.01, "rad between the axis and the first trajectory point",
                             (1e-5, 0.5)),
    "drive_heartbeat_period": Param(0.02, "s, heartbeat producer time of the drives (0x1017)",
                                    (0.001, 1.0), read_only=True),
    "drive_heartbeat_timeout": Param(0.2, "s without a drive heartbeat before stopping (above "
                                     "drive_heartbeat_period)", (0.005, 5.0)),
    "master_heartbeat_period": Param(0.02, "s, this master's heartbeat period", (0.001, 1.0),
                                     read_only=True),
    "drive_consumer_timeout": Param(0.2, "s, the drives stop when our heartbeat is missing this "
                                    "long (0x1016; above master_heartbeat_period)", (0.005, 5.0),
                                    read_only=True),
    "feedback_timeout": Param(0.05, "s without a TPDO from an enabled axis before stopping (its "
                              "heartbeat alone does not show it follows; above one SYNC "
                              "period)", (0.002, 5.0)),
    "rpdo_deadline": Param(0.05, "s, RPDO deadline monitored by the drives (0x1400 sub 5)",
                           (0.0, 1.0), read_only=True),
    "sdo_timeout": Param(0.5, "s to wait for an SDO response", (0.01, 10.0)),
    "state_timeout": Param(1.0, "s for a drive to reach a requested CiA 402 state",
                           (0.05, 30.0)),
    "quick_stop_deceleration": Param(100.0, "rad/s^2, drive quick stop ramp (0x6085)",
                                     (1.0, 1e5), read_only=True),
    "cancel_deceleration": Param(200.0, "rad/s^2, controlled stop of a cancelled profile",
                                 (1.0, 1e5)),
    "servo_gains": Param([0.0], "[kp Nm/rad, kd Nm s/rad, ki Nm/(rad s)] written to "
                         "0x2000-0x2002; [0] = keep the drive's own", read_only=True),
    "auto_confirm_lock": Param(False, "simulation only (interface virtual): treat every lock "
                               "request as confirmed"),
    "setpoint_batch": Param(50, "SYNC cycles collected per drive/setpoints burst (each cycle "
                            "is one JointState message)", (1, 1000), read_only=True),
}


def check_parameters(values: Mapping[str, Any], _changed: Collection[str] = ()) -> str | None:
    """Why a set of drive_node parameter values is refused (None: accepted); the checks a range
    cannot express, at start-up and for every run-time change."""
    interface = values["interface"]
    if interface != SIMULATED_BUS:
        for name in SIMULATION_ONLY:
            default = PARAMETERS[name].default
            if values[name] != default:
                return (f"{name} is simulation only: on interface {interface!r} it must stay "
                        f"{default!r} (only the simulated rig's bus, interface "
                        f"{SIMULATED_BUS!r}, may change it; docs/drives.md)")
    pairs = (("following_error_limit", "drive_following_error_window",
              "the master must stop the drives before their own following error window faults "
              "them"),
             ("drive_heartbeat_period", "drive_heartbeat_timeout",
              "a heartbeat timeout within one heartbeat period fires between two heartbeats"),
             ("master_heartbeat_period", "drive_consumer_timeout",
              "the drives would miss our heartbeat between two of them"))
    for lower, upper, why in pairs:
        if not values[lower] < values[upper]:
            return f"{lower} ({values[lower]:g}) must be below {upper} ({values[upper]:g}): {why}"
    if not values["feedback_timeout"] > 1.0 / values["sync_rate"]:
        return (f"feedback_timeout ({values['feedback_timeout']:g} s) must exceed one SYNC "
                f"period ({1.0 / values['sync_rate']:g} s)")
    gains = list(values["servo_gains"])
    if gains not in ([], [0.0]) and len(gains) != 3:
        return "servo_gains must be [kp, kd, ki] or [0]"
    if len(values["joint_names"]) > 2:
        return "the Super-B has two actuators"
    return None


class DriveNode(Node):
    """ROS interface of :class:`DriveMaster`."""

    def __init__(self, bus_factory: Callable[[str, str, int], object] | None = None,
                 lock_actuator: Callable[[int, bool], None] | None = None,
                 pace: Callable[[], object] | None = None,
                 name: str = NODE_NAME, **kwargs: object) -> None:
        super().__init__(name, **kwargs)
        try:
            self.params = NodeParameters(self)
            p = self.params.declare_all(PARAMETERS)
            from superb_kinematics.params import load_params

            self._model = load_params(p["params_set"])
            # refuses bad start-up values before the bus is opened (the node does not start)
            self.params.on_change(self._apply_parameters, self._check_parameters)
        except BaseException:
            Node.destroy_node(self)
            raise
        node_ids = tuple(int(v) for v in p["node_ids"])
        self.period = 1.0 / float(p["sync_rate"])
        cfg = self._master_config(p)
        self.auto_confirm = bool(p["auto_confirm_lock"])
        interface, channel = p["interface"], p["channel"]
        bus = (bus_factory or make_bus)(interface, channel, int(p["bitrate"]))
        self._setpoints: deque[tuple[float, list[float], list[float]]] = deque(maxlen=20_000)
        self._setpoints_dropped = 0
        self.master = DriveMaster(cfg, bus, lock_actuator=lock_actuator,  # type: ignore[arg-type]
                                  on_event=lambda m: self.get_logger().warning(m), pace=pace)
        self.master.on_setpoints = self._on_setpoints
        self.master.start()
        self.get_logger().info(
            f"drives {list(node_ids)} on {interface}:{channel} configured, SYNC "
            f"{1 / self.period:.0f} Hz; ranges "
            + ", ".join(f"{n} [{lim.position_min:.3f}, {lim.position_max:.3f}] rad"
                        for n, lim in cfg.limits.items()))
        if interface == SIMULATED_BUS:
            self.get_logger().info("simulated bus: simulation-only parameters allowed ("
                                   + ", ".join(f"{n}={p[n]!r}" for n in SIMULATION_ONLY) + ")")
        js_depth = max(100, math.ceil(OUTAGE_HISTORY_S * float(p["joint_state_rate"])))
        self.pub_js = self.create_publisher(JointState, "joint_states", QoSProfile(depth=js_depth))
        self.pub_state = self.create_publisher(DriveState, "drive/state", 10)
        self.pub_sp = self.create_publisher(JointState, "drive/setpoints", QoSProfile(depth=2000))
        self.pub_diag = self.create_publisher(DiagnosticArray, "diagnostics", 10)
        cb = ReentrantCallbackGroup()
        self.create_service(DriveCommand, "drive/command", self._on_command, callback_group=cb)
        self.create_service(SetAxisLock, "drive/set_lock", self._on_lock, callback_group=cb)
        self._action = ActionServer(
            self, RunProfile, "drive/run_profile", execute_callback=self._execute,
            goal_callback=lambda _g: GoalResponse.ACCEPT,
            cancel_callback=lambda _g: CancelResponse.ACCEPT, callback_group=cb)
        self._last_lost = 0
        self._last_joint_sync = -1  # SYNC of the last joint_states message
        self._joint_decimation = max(1, round(float(p["sync_rate"])
                                              / float(p["joint_state_rate"])))
        self._schedule: list[tuple[float, Callable[[], None]]] = [
            (1.0 / float(p["joint_state_rate"]), self._publish_joint_states),
            (1.0 / float(p["state_rate"]), self._publish_state),
            (1.0, self._publish_diagnostics),
            (int(p["setpoint_batch"]) * self.period, self._publish_setpoints)]
        self._pub_stop = threading.Event()
        self._pub_thread = threading.Thread(target=self._publish_loop, name="drive-node-publish",
                                            daemon=True)
        self._pub_thread.start()

    # --- parameters ------------------------------------------------------------------------------
    def _limits(self, values: Mapping[str, Any]) -> dict[str, AxisLimits]:
        lims = model_axis_limits(self._model, velocity=float(values["velocity_limit"]) or None,
                                 acceleration=float(values["acceleration_limit"]),
                                 torque=float(values["torque_limit"]) or None,
                                 margin=float(values["range_margin"]))
        return dict(zip(tuple(values["joint_names"]), lims, strict=False))

    def _master_config(self, values: Mapping[str, Any]) -> MasterConfig:
        """The master's configuration from parameter values (raises ValueError when refused)."""
        limits = self._limits(values)
        gains = [float(v) for v in values["servo_gains"]]
        f = {name: float(values[name]) for name in (
            "sync_catch_up", "sync_catch_up_in_profile", "master_heartbeat_period",
            "drive_heartbeat_period", "drive_heartbeat_timeout", "drive_consumer_timeout",
            "rpdo_deadline", "feedback_timeout", "sdo_timeout", "state_timeout",
            "following_error_limit", "drive_following_error_window", "lock_tolerance",
            "start_tolerance", "quick_stop_deceleration", "cancel_deceleration")}
        return MasterConfig(
            joint_names=tuple(values["joint_names"]),
            node_ids=tuple(int(v) for v in values["node_ids"]), limits=limits,
            eds=values["eds_path"] or None, sync_period=1.0 / float(values["sync_rate"]),
            master_node_id=int(values["master_node_id"]),
            max_torque=float(values["torque_limit"]) or min(lim.torque
                                                           for lim in limits.values()),
            servo_gains=tuple(gains) if len(gains) == 3 else None,  # type: ignore[arg-type]
            **f)

    def _check_parameters(self, values: Mapping[str, Any], changed: Collection[str]
                          ) -> str | None:
        reason = check_parameters(values, changed)
        if reason is None:
            self._master_config(values)  # MasterConfig's own checks (ValueError: refused)
        return reason

    def _apply_parameters(self, values: Mapping[str, Any], changed: Collection[str]) -> None:
        """A run-time change takes effect: the master reads ``self.master.config`` at every use
        (each SYNC cycle: following error, lock, heartbeat and feedback checks, the catch-up
        bound in a profile; each profile start: the trajectory limits and start tolerance; each
        state change: state_timeout; a cancel: cancel_deceleration), so a new config object
        replaces the old one; the SDO clients take the new timeout directly."""
        cfg = self._master_config(values)
        self.master.config = cfg
        if "sdo_timeout" in changed:
            for node in self.master.nodes:
                node.sdo.RESPONSE_TIMEOUT = cfg.sdo_timeout
        self.auto_confirm = bool(values["auto_confirm_lock"])

    # --- publishing ------------------------------------------------------------------------------
    def _publish_loop(self) -> None:
        """Every publisher at its own period, on a fixed phase like a ROS timer (a late tick is
        not repeated: the next one is the next multiple of the period)."""
        start = time.monotonic()
        due = [start + period for period, _fn in self._schedule]
        while True:
            if self._pub_stop.wait(max(0.0, min(due) - time.monotonic())):
                return
            now = time.monotonic()
            for k, (period, fn) in enumerate(self._schedule):
                if now < due[k]:
                    continue
                due[k] += period * max(1, math.ceil((now - due[k]) / period))
                try:
                    fn()
                except Exception as exc:  # never die silently: log and go on
                    if self._pub_stop.is_set() or not self.context.ok():
                        return
                    self.get_logger().error(f"publishing failed: {exc!r}")

    def _on_setpoints(self, stamp: float, positions: list[float], torques: list[float]) -> None:
        if len(self._setpoints) == self._setpoints.maxlen:
            self._setpoints_dropped += 1  # reported in diagnostics, never silent
        self._setpoints.append((stamp, positions, torques))

    def _publish_joint_states(self) -> None:
        """The drives' feedback of every ``joint_decimation``-th SYNC (sync_rate /
        joint_state_rate), each stamped with its SYNC: a regular series even when the SYNC loop
        ran late cycles back to back, never a repeated or an older state. Samples no longer in
        the master's history (a stall of this thread over ~HIST cycles) are skipped."""
        newest = self.master.feedback_sample()
        if newest is None or newest.sync <= self._last_joint_sync:
            return
        k = self._joint_decimation
        start = self._last_joint_sync + k if self._last_joint_sync >= 0 else newest.sync
        start = max(start, newest.sync - HIST // 2)
        start = -(-start // k) * k  # on the grid of multiples of k
        for n in range(start, newest.sync + 1, k)[:MAX_JOINT_BURST]:
            sample = newest if n == newest.sync else self.master.feedback_sample(at=n)
            if sample is None:
                continue
            self._last_joint_sync = n
            msg = JointState()
            sec = int(sample.stamp)
            msg.header.stamp.sec = sec
            msg.header.stamp.nanosec = int((sample.stamp - sec) * 1e9)
            msg.name = list(self.master.config.joint_names)
            msg.position = sample.positions
            msg.velocity = sample.velocities
            msg.effort = sample.efforts
            self.pub_js.publish(msg)

    def _publish_setpoints(self) -> None:
        names = list(self.master.config.joint_names)
        sent = 0
        while self._setpoints and sent < self._setpoints.maxlen:
            stamp, pos, tq = self._setpoints.popleft()
            msg = JointState()
            sec = int(stamp)
            msg.header.stamp.sec, msg.header.stamp.nanosec = sec, int((stamp - sec) * 1e9)
            msg.name = names
            msg.position = pos
            msg.effort = tq
            self.pub_sp.publish(msg)
            sent += 1

    def _publish_state(self) -> None:
        snap = self.master.snapshot()
        msg = DriveState()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.armed = snap.armed
        msg.running_profile = snap.running_profile
        for a in snap.axes:
            s = DriveAxisState()
            s.joint_name = a.joint_name
            s.node_id = a.node_id
            s.statusword = int(a.statusword)
            s.state = a.state.value
            s.mode_of_operation = int(a.mode) if a.mode else 8
            s.enabled = a.enabled
            s.locked = a.locked
            s.lock_pending = a.lock_pending
            s.fault = a.fault
            s.fault_reason = a.nmt_fault
            s.last_emcy_code = int(a.last_emcy_code)
            s.position = float(a.position)
            s.velocity = float(a.velocity)
            s.effort = float(a.effort)
            s.position_setpoint = float(a.position_setpoint)
            s.following_error = float(a.following_error)
            s.heartbeat_ok = a.heartbeat_ok
            msg.axes.append(s)
        msg.malformed_frames = snap.malformed_frames
        msg.unexpected_frames = snap.unexpected_frames
        msg.lost_sync_cycles = snap.lost_sync_cycles
        msg.sync_period = snap.sync_period
        self.pub_state.publish(msg)

    def _publish_diagnostics(self) -> None:
        snap = self.master.snapshot()
        periods = self.master.sync_periods(last=1000)
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        bus = DiagnosticStatus(name=f"{self.get_name()}: CAN bus", hardware_id="drive_bus")
        lost_now = snap.lost_sync_cycles - self._last_lost
        self._last_lost = snap.lost_sync_cycles
        bus.level = DiagnosticStatus.OK if lost_now == 0 else DiagnosticStatus.WARN
        bus.message = "ok" if lost_now == 0 else f"{lost_now} SYNC cycles lost in the last second"
        p50, p99 = (np.percentile(periods, [50, 99]) if periods.size else (0.0, 0.0))
        late = self.master.sync_lateness(last=1000)
        late_p99, late_max = (np.percentile(late, 99), late.max()) if late.size else (0.0, 0.0)
        bus.values = [KeyValue(key=k, value=str(v)) for k, v in (
            ("malformed_frames", snap.malformed_frames),
            ("unexpected_frames", snap.unexpected_frames),
            ("rx_fifo_overruns", snap.rx_overruns),
            ("lost_sync_cycles", snap.lost_sync_cycles),
            ("sync_period_nominal_s", snap.sync_period),
            ("sync_period_p50_s", f"{p50:.6f}"), ("sync_period_p99_s", f"{p99:.6f}"),
            ("sync_late_p99_s", f"{late_p99:.6f}"), ("sync_late_max_s", f"{late_max:.6f}"),
            ("cycles", snap.cycles), ("setpoint_messages_dropped", self._setpoints_dropped),
            ("last_safety_stop", snap.safety_message))]
        arr.status.append(bus)
        for a in snap.axes:
            st = DiagnosticStatus(name=f"{self.get_name()}: {a.joint_name}",
                                  hardware_id=f"canopen node {a.node_id}")
            if a.fault or not a.heartbeat_ok:
                st.level = DiagnosticStatus.ERROR
            else:
                st.level = DiagnosticStatus.OK
            st.message = a.state.value + ("" if a.heartbeat_ok else " (no heartbeat)")
            st.values = [KeyValue(key=k, value=str(v)) for k, v in (
                ("statusword", f"0x{a.statusword:04X}"), ("last_emcy", f"0x{a.last_emcy_code:04X}"),
                ("locked", a.locked), ("following_error_rad", f"{a.following_error:.6f}"))]
            arr.status.append(st)
        self.pub_diag.publish(arr)

    # --- services and action ---------------------------------------------------------------------
    def _on_command(self, req: DriveCommand.Request, res: DriveCommand.Response
                    ) -> DriveCommand.Response:
        try:
            res.message = self.master.command(int(req.command), list(req.joint_names))
            res.success = True
        except DriveError as exc:
            res.success, res.message = False, str(exc)
        self.get_logger().info(f"drive/command {req.command}: {res.message}")
        return res

    def _on_lock(self, req: SetAxisLock.Request, res: SetAxisLock.Response
                 ) -> SetAxisLock.Response:
        try:
            res.message = self.master.set_lock(req.joint_name, bool(req.lock),
                                               bool(req.confirmed) or self.auto_confirm)
            res.success = True
        except DriveError as exc:
            res.success, res.message = False, str(exc)
        self.get_logger().info(f"drive/set_lock {req.joint_name} {req.lock}: {res.message}")
        return res

    def _execute(self, goal_handle) -> RunProfile.Result:
        traj_msg = goal_handle.request.trajectory
        result = RunProfile.Result()
        try:
            names = list(traj_msg.joint_names)
            pts = traj_msg.points
            times = [p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in pts]
            if any(len(p.positions) != len(names) for p in pts):
                raise TrajectoryRejected("every point needs one position per joint name")
            efforts = [list(p.effort) for p in pts]
            has_ff = any(efforts)
            if has_ff and any(len(e) != len(names) for e in efforts):
                raise TrajectoryRejected("effort must be empty or one value per joint in every "
                                         "point")
            traj = resample(names, times, np.array([list(p.positions) for p in pts]),
                            np.array(efforts) if has_ff else None, self.period)
            run = self.master.start_profile(traj)
        except (TrajectoryRejected, ValueError) as exc:
            self.get_logger().warning(f"profile refused: {exc}")
            goal_handle.abort()
            result.success, result.message = False, f"refused: {exc}"
            return result
        self.get_logger().info(f"profile started: {traj.samples} samples on {names}")
        feedback = RunProfile.Feedback()
        while not run.done.wait(0.05):
            if goal_handle.is_cancel_requested:
                self.master.cancel_profile(run)
            feedback.progress = float(run.progress)
            feedback.tracking_error = float(run.tracking_error)
            feedback.samples_sent = int(run.samples_sent)
            goal_handle.publish_feedback(feedback)
        result.success = run.success
        result.message = run.message
        result.max_tracking_error = float(run.max_tracking_error)
        result.samples_sent = int(run.samples_sent)
        if goal_handle.is_cancel_requested:
            goal_handle.canceled()
        elif run.success:
            goal_handle.succeed()
        else:
            goal_handle.abort()
        self.get_logger().info(f"profile finished: {run.message} (max tracking error "
                               f"{run.max_tracking_error:.2e} rad)")
        return result

    def stop(self) -> None:
        """Stop publishing and the master (SYNC, heartbeat; enabled drives quick-stopped); a
        running profile ends as aborted. Idempotent; the node stays valid until destroyed."""
        self._pub_stop.set()
        if self._pub_thread.is_alive() and self._pub_thread is not threading.current_thread():
            self._pub_thread.join(timeout=2.0)
        self.master.close()

    def destroy_node(self) -> None:
        self.stop()
        super().destroy_node()


def parse_args(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="drive_node", description="CiA 402 drive node of the Super-B (CANopen over "
        "python-can). Parameters (--ros-args -p name:=value): " + ", ".join(PARAMETERS))
    return parser.parse_args(argv)


def main(args: list[str] | None = None) -> int:
    argv = sys.argv if args is None else args
    parse_args(rclpy.utilities.remove_ros_args(argv)[1:])
    # 4 threads: a profile action blocks one while services and the timers go on
    with NodeRunner(argv, executor="multi", num_threads=4) as runner:
        try:
            node = runner.add(DriveNode())
        except (ParameterError, ParameterException) as exc:
            print(f"drive_node: refused to start: {exc}", file=sys.stderr)
            return 2
        runner.at_stop(node.stop)
        gc.freeze()  # start-up objects live on: keep full GC passes short (the SYNC loop)
        runner.spin()
    return 0


if __name__ == "__main__":
    sys.exit(main())


"""drive_node: the ROS 2 face of the CiA 402 drive master (superb_drivers.drive.master).

A lifecycle (managed) node (superb_drivers.managed; docs/drives.md, "Life cycle"):

- configure: open the bus, reset and configure the drives (SDO, PDO mapping) - a new
  :class:`DriveMaster` each time; fails with the reason (bus or drive absent), nothing left open;
- activate: NMT start, SYNC on, publishing on (the axes stay disabled);
- deactivate: a running profile aborted, the axes disabled, SYNC off, publishing off;
- cleanup / shutdown: the bus released.

While active it publishes ``joint_states`` (250 Hz), ``drive/state`` (20 Hz),
``drive/setpoints`` (every SYNC cycle while an axis is enabled, in batches) and ``diagnostics``
(1 Hz) from one thread (superb_drivers.drive_topics); it serves ``drive/command``,
``drive/set_lock`` and the ``drive/run_profile`` action in every state, refusing them with the
reason unless active. A drive that rebooted (its boot-up) or went silent (an E-stop) stops
everything; the node recovers by the transitions deactivate, cleanup, configure, activate, on
command or on its own when ``auto_recover`` is set; the axes come back disabled. All safety
logic lives in the master; this node converts messages and parameters.

``main``: the node brings itself up (configure, retried every ``configure_retry_period`` while
the drives do not answer, then activate) unless ``--managed``, where it waits for its manager
(``bringup``) to send the transitions. Runs against real hardware (``interface:=socketcan
channel:=can0``), against ``sim_drives`` in another process (``interface:=unix
channel:=/tmp/superb_can.sock``), or composed in ``sim_rig``.
"""

from __future__ import annotations

import argparse
import gc
import math
import sys
import threading
from collections.abc import Callable, Collection, Mapping
from typing import Any

import can
import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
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
from superb_drivers.drive.master import DriveError, DriveMaster, MasterConfig
from superb_drivers.drive_topics import DriveTopics
from superb_drivers.managed import ManagedDriver
from superb_msgs.action import RunProfile
from superb_msgs.msg import DriveState
from superb_msgs.srv import DriveCommand, SetAxisLock

NODE_NAME = "drive_node"


#: s of joint_states the publisher keeps for a subscriber that stopped acknowledging (a link
#: outage between the rig and the lab host): longer than the sequencer's drive watchdog
#: (drive_timeout, 1.5 s on a loaded machine), so an outage the run survives loses none of them
#: on the way to the recorder (100 were 0.4 s: a 0.5 s outage lost 52). drive/state keeps 10:
#: a full history makes Fast DDS repair a reader at once, a deeper one waits for the next
#: heartbeat, and the sequencer's watchdog needs it back soonest (docs/lab-network.md)
OUTAGE_HISTORY_S = 2.0
BUS_CONNECT_TIMEOUT_S = 1.0  # a configure attempt waits this long for a bridge (interface unix)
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
    "auto_recover": Param(False, "after a drive reboot or a lost heartbeat (E-stop), recover "
                          "on our own: deactivate, cleanup, configure (retried), activate; the "
                          "axes come back disabled (false on the real rig: the operator "
                          "recovers)"),
    "configure_retry_period": Param(2.0, "s between two configure attempts while the drives "
                                    "do not answer (the node's own bring-up and recovery)",
                                    (0.1, 60.0)),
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


class DriveNode(ManagedDriver):
    """ROS interface of :class:`DriveMaster`, a lifecycle node (module docstring)."""

    def __init__(self, bus_factory: Callable[[str, str, int], object] | None = None,
                 lock_actuator: Callable[[int, bool], None] | None = None,
                 pace: Callable[[], object] | None = None,
                 name: str = NODE_NAME, **kwargs: Any) -> None:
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
        self.period = 1.0 / float(p["sync_rate"])
        self.auto_confirm = bool(p["auto_confirm_lock"])
        self.auto_recover = bool(p["auto_recover"])
        self._bus_factory = bus_factory or (lambda i, c, b: make_bus(
            i, c, b, connect_timeout=BUS_CONNECT_TIMEOUT_S))
        self._lock_actuator = lock_actuator
        self._pace = pace
        self.master: DriveMaster | None = None  # one per configuration
        self._topics: DriveTopics | None = None  # one per activation
        self._recovering = threading.Event()  # auto-recovery requested for this master
        if p["interface"] == SIMULATED_BUS:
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

    # --- lifecycle transitions (superb_drivers.managed) ------------------------------------------
    def _values(self) -> dict[str, Any]:
        return {name: self.get_parameter(name).value for name in PARAMETERS}

    def configure_hardware(self) -> str | None:
        """Open the bus, reset and configure every drive (SDO, PDO mapping): a new master."""
        p = self._values()
        interface, channel = p["interface"], p["channel"]
        cfg = self._master_config(p)
        try:
            bus = self._bus_factory(interface, channel, int(p["bitrate"]))
        except (can.CanError, OSError, ValueError) as exc:
            return f"CAN bus {interface}:{channel} not available ({exc})"
        master = DriveMaster(cfg, bus, lock_actuator=self._lock_actuator,  # type: ignore[arg-type]
                             on_event=self._on_master_event, pace=self._pace)
        self.master = master
        try:
            master.configure()
        except (DriveError, can.CanError, OSError) as exc:
            return f"drives {list(cfg.node_ids)} on {interface}:{channel}: {exc}"
        self._recovering.clear()
        self.get_logger().info(
            f"drives {list(cfg.node_ids)} on {interface}:{channel} configured, SYNC "
            f"{1 / self.period:.0f} Hz; ranges "
            + ", ".join(f"{n} [{lim.position_min:.3f}, {lim.position_max:.3f}] rad"
                        for n, lim in cfg.limits.items()))
        return None

    def activate_hardware(self) -> str | None:
        """NMT start, SYNC on, publishing on (the axes stay disabled: ENABLE is the client's)."""
        master = self.master
        if master is None:
            return "not configured"
        try:
            master.activate()
        except DriveError as exc:
            return f"{exc} (configure again: deactivate, cleanup, configure)"
        self._topics = DriveTopics(self, master, self._values()).start()
        return None

    def deactivate_hardware(self) -> None:
        """Stop motion and disable, SYNC off, publishing off."""
        if self.master is not None:
            self.master.deactivate()
        if self._topics is not None:
            self._topics.stop()
            self._topics = None

    def release_hardware(self) -> None:
        """The bus released (the drives left quick-stopped if enabled, best effort)."""
        if self._topics is not None:
            self._topics.stop()
            self._topics = None
        if self.master is not None:
            self.master.close()
            self.master = None

    def _on_master_event(self, message: str) -> None:
        """A safety stop of the master (from its threads): logged; a rebooted drive or a lost
        heartbeat (an E-stop cut the drives' power) starts a recovery when auto_recover allows
        it, else says how to recover."""
        self.get_logger().warning(message)
        master = self.master
        if master is None or self.lifecycle_state != "active":
            return
        snap = master.snapshot()
        lost = [a for a in snap.axes if a.nmt_fault or not a.heartbeat_ok]
        if not lost or self._recovering.is_set():
            return
        if self.auto_recover:
            self._recovering.set()
            self.recover(float(self.get_parameter("configure_retry_period").value))
        else:
            self.get_logger().error(
                f"{', '.join(a.joint_name for a in lost)} must be configured again: deactivate, "
                "cleanup, configure, activate (ros2 run superb_experiments bringup recover "
                "drive_node), or set auto_recover")

    def stop(self) -> None:
        """Stop publishing and release the bus (SYNC, heartbeat; enabled drives quick-stopped);
        a running profile ends as aborted. Idempotent; the node stays valid until destroyed
        (process exit: the runner's stop callbacks)."""
        self.stop_bring_up()
        with self._transition_lock:
            self.release_hardware()

    def destroy_node(self) -> None:
        self.stop()
        super().destroy_node()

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
        master = self.master
        if master is not None:  # else the next configuration reads the new values
            master.config = cfg
            if "sdo_timeout" in changed:
                for node in master.nodes:
                    node.sdo.RESPONSE_TIMEOUT = cfg.sdo_timeout
        self.auto_confirm = bool(values["auto_confirm_lock"])
        self.auto_recover = bool(values["auto_recover"])

    # --- services and action ---------------------------------------------------------------------
    def _active_master(self) -> tuple[DriveMaster | None, str]:
        """The master while active, else None and why the request is refused."""
        refusal = self.refusal()
        master = self.master
        if refusal is None and master is not None:
            return master, ""
        return None, refusal or f"refused: {self.get_name()} has no configured drives"

    def _on_command(self, req: DriveCommand.Request, res: DriveCommand.Response
                    ) -> DriveCommand.Response:
        master, refusal = self._active_master()
        if master is None:
            res.success, res.message = False, refusal
            self.get_logger().warning(f"drive/command {req.command} {refusal}")
            return res
        try:
            res.message = master.command(int(req.command), list(req.joint_names))
            res.success = True
        except DriveError as exc:
            res.success, res.message = False, str(exc)
        self.get_logger().info(f"drive/command {req.command}: {res.message}")
        return res

    def _on_lock(self, req: SetAxisLock.Request, res: SetAxisLock.Response
                 ) -> SetAxisLock.Response:
        master, refusal = self._active_master()
        if master is None:
            res.success, res.message = False, refusal
            self.get_logger().warning(f"drive/set_lock {req.joint_name} {refusal}")
            return res
        try:
            res.message = master.set_lock(req.joint_name, bool(req.lock),
                                               bool(req.confirmed) or self.auto_confirm)
            res.success = True
        except DriveError as exc:
            res.success, res.message = False, str(exc)
        self.get_logger().info(f"drive/set_lock {req.joint_name} {req.lock}: {res.message}")
        return res

    def _execute(self, goal_handle) -> RunProfile.Result:
        traj_msg = goal_handle.request.trajectory
        result = RunProfile.Result()
        master, refusal = self._active_master()
        if master is None:
            self.get_logger().warning(f"profile {refusal}")
            goal_handle.abort()
            result.success, result.message = False, refusal
            return result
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
            run = master.start_profile(traj)
        except (TrajectoryRejected, ValueError) as exc:
            self.get_logger().warning(f"profile refused: {exc}")
            goal_handle.abort()
            result.success, result.message = False, f"refused: {exc}"
            return result
        self.get_logger().info(f"profile started: {traj.samples} samples on {names}")
        feedback = RunProfile.Feedback()
        while not run.done.wait(0.05):
            if goal_handle.is_cancel_requested:
                master.cancel_profile(run)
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


def parse_args(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="drive_node", description="CiA 402 drive node of the Super-B (CANopen over "
        "python-can), a lifecycle node. By default it brings itself up: configure (retried "
        "every configure_retry_period s while the drives do not answer), then activate. "
        "Parameters (--ros-args -p name:=value or --params-file config/drive_node.yaml): "
        + ", ".join(PARAMETERS))
    parser.add_argument("--managed", action="store_true",
                        help="stay unconfigured and wait for the lifecycle transitions "
                        "(change_state service; the bringup command sends them)")
    return parser.parse_args(argv)


def main(args: list[str] | None = None) -> int:
    argv = sys.argv if args is None else args
    ns = parse_args(rclpy.utilities.remove_ros_args(argv)[1:])
    # 4 threads: a profile action blocks one while services and the lifecycle services go on
    with NodeRunner(argv, executor="multi", num_threads=4) as runner:
        try:
            node = runner.add(DriveNode())
        except (ParameterError, ParameterException) as exc:
            print(f"drive_node: refused to start: {exc}", file=sys.stderr)
            return 2
        runner.at_stop(node.stop)
        gc.freeze()  # start-up objects live on: keep full GC passes short (the SYNC loop)
        if not ns.managed:
            node.bring_up(float(node.get_parameter("configure_retry_period").value))
        runner.spin()
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""drive_node: the ROS 2 face of the CiA 402 drive master (superb_drivers.drive.front).

A lifecycle (managed) node (superb_drivers.lifecycle.managed; docs/drives.md, "Life cycle"):

- configure: open the bus, reset and configure the drives (SDO, PDO mapping) - a new
  master each time (``DriveMaster`` in this process or ``CyclicMaster`` in its own, both met
  through ``DriveMasterFront``); fails with the reason (bus or drive absent), nothing left open;
- activate: NMT start, SYNC on, publishing on (the axes stay disabled);
- deactivate: a running profile aborted, the axes disabled, SYNC off, publishing off;
- cleanup / shutdown: the bus released.

While active it publishes ``joint_states`` (250 Hz), ``drive/state`` (20 Hz),
``drive/setpoints`` (every SYNC cycle while an axis is enabled, in batches) and ``diagnostics``
(1 Hz) from one thread (superb_drivers.drive_node.topics); it serves ``drive/command``,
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
import os
import sys
import threading
from collections.abc import Callable, Collection, Mapping
from typing import Any

import can
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState

from superb_common import NodeParameters, NodeRunner, ParameterError
from superb_drivers.drive.bus import is_simulated_bus, make_bus
from superb_drivers.drive.cyclic_messages import BusSpec
from superb_drivers.drive.front import DriveMasterFront
from superb_drivers.drive.limits import AxisLimits, model_axis_limits
from superb_drivers.drive.master import DriveError, DriveMaster, MasterConfig
from superb_drivers.drive.remote import MASTER_LOST, CyclicMaster
from superb_drivers.drive_node.parameters import (
    PARAMETERS,
    SIMULATED_BUS,
    SIMULATION_ONLY,
    check_parameters,
    hardware_caps,
    lock_stepped,
    parameter_table,
)
from superb_drivers.drive_node.requests import DriveRequests
from superb_drivers.drive_node.topics import DriveTopics
from superb_drivers.lifecycle.managed import ManagedDriver
from superb_msgs.action import RunProfile
from superb_msgs.msg import DriveState
from superb_msgs.srv import DriveCommand, SetAxisLock

NODE_NAME = "drive_node"


#: s of joint_states the publisher keeps for a subscriber that stopped acknowledging (a link
#: outage between the rig and the lab host): longer than the sequencer's drive watchdog
#: (``drive_timeout``), so an outage the run survives loses none of them; drive/state keeps 10
#: messages (why both depths: docs/lab-network.md, "When the link fails")
OUTAGE_HISTORY_S = 2.0
BUS_CONNECT_TIMEOUT_S = 1.0  # a configure attempt waits this long for a bridge (interface unix)


# (the parameter table lives in .parameters; re-exported here)
__all__ = ["PARAMETERS", "SIMULATED_BUS", "SIMULATION_ONLY", "DriveNode", "check_parameters",
           "main"]


class DriveNode(DriveRequests, ManagedDriver):
    """ROS interface of a drive master (``DriveMasterFront``), a lifecycle node (module
    docstring)."""

    def __init__(self, bus_factory: Callable[[str, str, int], object] | None = None,
                 lock_actuator: Callable[[int, bool], None] | None = None,
                 pace: Callable[[], object] | None = None,
                 name: str = NODE_NAME, defaults: Mapping[str, Any] | None = None,
                 **kwargs: Any) -> None:
        """``defaults``: parameter defaults of an embedding (sim_rig: the simulation's
        overrides, superb_drivers.sim.overrides), below a parameter file or ``-p`` for the
        node; ValueError for a name that is not a parameter."""
        super().__init__(name, **kwargs)
        try:
            self.params = NodeParameters(self)
            # the model first: its actuator hardware caps the ranges of the limits
            params_set = self.params.declare_all({"params_set": PARAMETERS["params_set"]})
            from superb_kinematics.params import load_params

            self._model = load_params(params_set["params_set"])
            self.caps = hardware_caps(self._model)
            table = parameter_table(self.caps)
            unknown = sorted(set(defaults or {}) - set(table))
            if unknown:
                raise ValueError(f"drive_node has no parameters {unknown}")
            p = {**params_set, **self.params.declare_all(
                {n: v for n, v in table.items() if n != "params_set"}, defaults)}
            # refuses bad start-up values before the bus is opened (the node does not start)
            self.params.on_change(self._apply_parameters, self._check_parameters)
        except BaseException:
            Node.destroy_node(self)
            raise
        self.period = 1.0 / float(p["sync_rate"])
        self.auto_confirm = bool(p["auto_confirm_lock"])
        self.auto_recover = bool(p["auto_recover"])
        #: the drives behind the bus are simulated (drive/state simulated_bus): only then is a
        #: lock confirmed without an operator
        self.simulated_bus = is_simulated_bus(str(p["interface"]))
        #: joint -> who confirmed its last lock fit or removal (drive/state lock_confirmed_by)
        self.lock_confirmed_by: dict[str, str] = {}
        self._custom_bus = bus_factory is not None
        self._bus_factory = bus_factory or (lambda i, c, b: make_bus(
            i, c, b, connect_timeout=BUS_CONNECT_TIMEOUT_S))
        self._lock_actuator = lock_actuator
        self._pace = pace
        self.master: DriveMasterFront | None = None  # one per configuration
        self._topics: DriveTopics | None = None  # one per activation
        self._recovering = threading.Event()  # auto-recovery requested for this master
        #: the locks the operator confirmed or was asked about ({joint: (locked, pending)}),
        #: kept across masters: a recovery's new master starts with them, not unlocked
        self._locks: dict[str, tuple[bool, bool]] = {}
        if self.simulated_bus:
            self.get_logger().info("simulated bus: simulation-only parameters allowed ("
                                   + ", ".join(f"{n}={p[n]!r}" for n in SIMULATION_ONLY)
                                   + "); the SYNC cycle "
                                   + ("lock-stepped" if lock_stepped(p) else "on the wall clock"))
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

    # --- lifecycle transitions (superb_drivers.lifecycle.managed) -----------------------------
    def _values(self) -> dict[str, Any]:
        return {name: self.get_parameter(name).value for name in PARAMETERS}

    def configure_hardware(self) -> str | None:
        """Open the bus, reset and configure every drive (SDO, PDO mapping): a new master."""
        p = self._values()
        interface, channel = p["interface"], p["channel"]
        refusal = check_parameters(p)  # (auto_confirm_lock on a real bus, ...)
        if refusal is not None:
            return refusal
        cfg = self._master_config(p)
        bus = None
        if self._in_process(p):
            try:
                bus = self._bus_factory(interface, channel, int(p["bitrate"]))
            except (can.CanError, OSError, ValueError) as exc:
                return f"CAN bus {interface}:{channel} not available ({exc})"
        master: DriveMasterFront
        if self._in_process(p):
            master = DriveMaster(cfg, bus, lock_actuator=self._lock_actuator,  # type: ignore[arg-type]
                                 on_event=self._on_master_event, pace=self._pace)
        else:
            master = CyclicMaster(cfg, BusSpec(interface, channel, int(p["bitrate"]),
                                               connect_timeout=BUS_CONNECT_TIMEOUT_S),
                                  priority=int(p["cycle_priority"]),
                                  on_event=self._on_master_event)
        self.master = master
        try:
            master.configure()
        except (can.CanInitializationError, can.CanOperationError) as exc:
            return f"CAN bus {interface}:{channel} not available ({exc})"
        except (RuntimeError, can.CanError, OSError) as exc:  # DriveError, the process' own
            return f"drives {list(cfg.node_ids)} on {interface}:{channel}: {exc}"
        where = "this process" if master.cycle_pid == os.getpid() else "the cyclic process"
        self.get_logger().info(f"SYNC cycle in {where} {master.cycle_pid}: "
                               f"{master.realtime or 'real-time set-up not reported yet'}")
        self._recovering.clear()
        held = {n: v for n, v in self._locks.items() if v[0] or v[1]}
        if held:
            try:
                self.get_logger().warning(f"locks kept from the previous master: "
                                          f"{master.restore_locks(held)}")
            except (RuntimeError, OSError) as exc:
                return f"the locks known before ({held}) could not be restored: {exc}"
        self.get_logger().info(
            f"drives {list(cfg.node_ids)} on {interface}:{channel} configured, SYNC "
            f"{1 / self.period:.0f} Hz; ranges "
            + ", ".join(f"{n} [{lim.position_min:.3f}, {lim.position_max:.3f}] rad"
                        for n, lim in cfg.limits.items()))
        return None

    def _in_process(self, values: Mapping[str, Any]) -> bool:
        """Whether the master runs in this process: asked for (``cyclic_process`` false), or
        needed (a bus inside this process: interface virtual, a bus factory or a pace of a
        composed simulation)."""
        return (not values["cyclic_process"] or values["interface"] == SIMULATED_BUS
                or self._custom_bus or self._pace is not None)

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

    def _remember_locks(self) -> None:
        """Keep what the master knows of the locks (for the next master)."""
        master = self.master
        if master is None:
            return
        try:
            snap = master.snapshot()
        except (RuntimeError, OSError):  # no state ever reported: nothing learnt
            return
        self._locks = {a.joint_name: (a.locked, a.lock_pending) for a in snap.axes}

    def release_hardware(self) -> None:
        """The bus released; an active master first runs its one stop (a planned ramp to rest,
        then disabled) while the topics still publish, so drive/setpoints records it. The locks
        it knew are kept for the next master."""
        self._remember_locks()
        if self.master is not None and self.master.active:
            try:
                self.master.deactivate()
            except (RuntimeError, OSError) as exc:  # DriveError, a process gone
                self.get_logger().error(f"stop at release: {exc}")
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
        master = self.master
        if message.startswith(MASTER_LOST):
            self.get_logger().error(
                f"{message}: drive/state reports every axis faulted; recover drive_node "
                "(ros2 run superb_experiments bringup recover drive_node)"
                + (" - recovering now (auto_recover)" if self.auto_recover else ""))
        else:
            self.get_logger().warning(message)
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
        f: dict[str, Any] = {name: float(values[name]) for name in (
            "sync_catch_up", "sync_catch_up_in_profile", "master_heartbeat_period",
            "drive_heartbeat_period", "drive_heartbeat_timeout", "drive_consumer_timeout",
            "rpdo_deadline", "feedback_timeout", "sdo_timeout", "state_timeout",
            "following_error_limit", "drive_following_error_window", "lock_tolerance",
            "start_tolerance", "quick_stop_deceleration", "cancel_deceleration",
            "real_time_factor", "lock_step_guard")}
        return MasterConfig(
            joint_names=tuple(values["joint_names"]),
            node_ids=tuple(int(v) for v in values["node_ids"]), limits=limits,
            eds=values["eds_path"] or None, sync_period=1.0 / float(values["sync_rate"]),
            master_node_id=int(values["master_node_id"]),
            max_torque=float(values["torque_limit"]) or min(lim.torque
                                                           for lim in limits.values()),
            servo_gains=tuple(gains) if len(gains) == 3 else None,  # type: ignore[arg-type]
            lock_step=lock_stepped(values), **f)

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
        self.auto_confirm = bool(values["auto_confirm_lock"])
        self.auto_recover = bool(values["auto_recover"])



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
    # 4 threads: a running profile action holds one; services and lifecycle services go on
    with NodeRunner(argv, executor="multi", num_threads=4) as runner:
        try:
            node = runner.add(DriveNode())
        except (ParameterError, ParameterException) as exc:
            print(f"drive_node: refused to start: {exc}", file=sys.stderr)
            return 2
        runner.at_stop(node.stop)
        gc.freeze()  # start-up objects live on: out of the full GC passes (docs/drives.md)
        if not ns.managed:
            node.bring_up(float(node.get_parameter("configure_retry_period").value))
        runner.spin()
    return 0


if __name__ == "__main__":
    sys.exit(main())

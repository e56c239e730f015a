"""The periodic topics of drive_node while it is active: ``joint_states``, ``drive/state``,
``drive/setpoints`` (in batches) and ``diagnostics``, published by one thread.

A thread, not executor timers, so that the publishing costs no executor time and does not
depend on the executor the node is composed into (docs/drives.md, "Executor costs"). One
:class:`DriveTopics` lives from an activation to the next deactivation, on that activation's
master; the publishers themselves belong to the node.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from sensor_msgs.msg import JointState

from superb_drivers.drive.front import DriveMasterFront
from superb_drivers.drive.history import HIST
from superb_msgs.msg import DriveAxisState, DriveState

MAX_JOINT_BURST = 64  # joint_states messages per publishing tick at most (after a stall)
SETPOINT_QUEUE = 20_000  # SYNC cycles of setpoints kept for the next burst at most


class DriveTopics:
    """The publishing thread of one activation (see module docstring)."""

    def __init__(self, node: Any, master: DriveMasterFront,
                 params: dict[str, Any]) -> None:
        """``node``: the DriveNode (publishers pub_js, pub_state, pub_sp, pub_diag; clock,
        logger, name; ``simulated_bus`` and ``lock_confirmed_by`` for drive/state); ``params``:
        its parameter values."""
        self.node = node
        self.master = master
        self.period = 1.0 / float(params["sync_rate"])
        self._setpoints: deque[tuple[float, list[float], list[float]]] = deque(
            maxlen=SETPOINT_QUEUE)
        self._setpoints_dropped = 0
        self._last_lost = master.lost_sync_cycles
        self._last_joint_sync = -1  # SYNC of the last joint_states message
        self._joint_decimation = max(1, round(float(params["sync_rate"])
                                              / float(params["joint_state_rate"])))
        self._schedule: list[tuple[float, Callable[[], None]]] = [
            (1.0 / float(params["joint_state_rate"]), self._publish_joint_states),
            (1.0 / float(params["state_rate"]), self._publish_state),
            (1.0, self._publish_diagnostics),
            (int(params["setpoint_batch"]) * self.period, self._publish_setpoints)]
        self._pub_stop = threading.Event()
        self._pub_thread = threading.Thread(target=self._publish_loop, name="drive-node-publish",
                                            daemon=True)
        master.on_setpoints = self._on_setpoints

    def start(self) -> DriveTopics:
        self._pub_thread.start()
        return self

    def stop(self) -> None:
        """End the thread: the setpoints still queued are published (the end of a stop is in
        drive/setpoints), then a last drive/state shows the final state. Idempotent."""
        self.master.on_setpoints = None
        if self._pub_stop.is_set():
            return
        self._pub_stop.set()
        if self._pub_thread.is_alive() and self._pub_thread is not threading.current_thread():
            self._pub_thread.join(timeout=2.0)
        if self.node.context.ok():
            self._publish_setpoints()
            self._publish_state()  # subscribers see the axes disabled, not the last active state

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
                    if self._pub_stop.is_set() or not self.node.context.ok():
                        return
                    self.node.get_logger().error(f"publishing failed: {exc!r}")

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
            self.node.pub_js.publish(msg)

    def _publish_setpoints(self) -> None:
        names = list(self.master.config.joint_names)
        sent = 0
        while self._setpoints and sent < SETPOINT_QUEUE:
            stamp, pos, tq = self._setpoints.popleft()
            msg = JointState()
            sec = int(stamp)
            msg.header.stamp.sec, msg.header.stamp.nanosec = sec, int((stamp - sec) * 1e9)
            msg.name = names
            msg.position = pos
            msg.effort = tq
            self.node.pub_sp.publish(msg)
            sent += 1

    def _publish_state(self) -> None:
        snap = self.master.snapshot()
        msg = DriveState()
        msg.header.stamp = self.node.get_clock().now().to_msg()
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
            s.lock_confirmed_by = self.node.lock_confirmed_by.get(a.joint_name, "")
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
        msg.simulated_bus = bool(self.node.simulated_bus)
        self.node.pub_state.publish(msg)

    def _publish_diagnostics(self) -> None:
        snap = self.master.snapshot()
        periods = self.master.sync_periods(last=1000)
        arr = DiagnosticArray()
        arr.header.stamp = self.node.get_clock().now().to_msg()
        bus = DiagnosticStatus(name=f"{self.node.get_name()}: CAN bus", hardware_id="drive_bus")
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
            st = DiagnosticStatus(name=f"{self.node.get_name()}: {a.joint_name}",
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
        self.node.pub_diag.publish(arr)

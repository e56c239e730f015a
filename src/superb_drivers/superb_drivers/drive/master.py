"""CANopen CiA 402 master for the Super-B drives (no ROS): the logic behind ``drive_node``.

Start-up (:meth:`DriveMaster.start`): NMT reset node and boot-up, device type check (CiA 402),
rated torque and encoder resolution read over SDO, configuration written over SDO (heartbeat
producer/consumer, communication cycle period, CSP mode, following error window, software
position limits, max torque, quick stop deceleration, abort connection option, optional servo
gains), PDO mapping written over SDO with the canopen PDO API, master heartbeat started, NMT
start. Then one setpoint thread runs the cycle at the SYNC period: feedback checks, RPDO
setpoints (target position + torque offset) for every enabled, unlocked axis, SYNC.

Safety, enforced here whatever the client asks:
- no motion unless armed by an explicit ENABLE; locked axes are never enabled nor sent setpoints;
- a trajectory is checked against the actuator ranges, velocity, acceleration and torque limits
  and must start at the current position (:mod:`.limits`), else refused with the reason;
- following error beyond ``following_error_limit``, a heartbeat lost, an EMCY, a locked axis
  moving beyond ``lock_tolerance``: the run is aborted and the enabled drives quick-stopped;
- the drives watch the master too (heartbeat consumer 0x1016, RPDO deadline): if this process
  dies they stop on their own;
- malformed or unexpected frames are counted (:mod:`.frames`), never raised.
"""

from __future__ import annotations

import contextlib
import itertools
import logging
import math
import queue
import struct
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace
from pathlib import Path

import can
import canopen
import numpy as np

from superb_drivers.drive import cia402 as c
from superb_drivers.drive.cia402 import State
from superb_drivers.drive.eds import default_eds_path
from superb_drivers.drive.frames import FrameMonitor
from superb_drivers.drive.limits import (
    AxisLimits,
    SampledTrajectory,
    TrajectoryRejected,
    check_trajectory,
)
from superb_drivers.drive.units import (
    INT32_MAX,
    INT32_MIN,
    nm_to_permille,
    permille_to_nm,
)

LOG = logging.getLogger(__name__)

HIST = 512  # cycles of setpoint history (feedback later than this is not checked)
FEEDBACK_STALE = 0.5  # s without feedback from an axis: left out of the coherent sample
# the PDO layouts mapped by _map_pdos, packed/unpacked directly in the 1 kHz paths (the generic
# canopen variable access per object costs more than the rest of the cycle)
RPDO1 = struct.Struct("<ih")  # target position 0x607A (i32), torque offset 0x60B2 (i16)
TPDO1 = struct.Struct("<Hih")  # statusword 0x6041 (u16), position 0x6064 (i32), torque 0x6077
TPDO2 = struct.Struct("<ii")  # velocity 0x606C (i32), following error 0x60F4 (i32)
COMMANDS = {1: "ENABLE", 2: "DISABLE", 3: "QUICK_STOP", 4: "FAULT_RESET"}


def _drain_sdo(node: canopen.RemoteNode) -> None:
    """Drop SDO responses that arrived late (after a timeout), so a retry reads its own."""
    time.sleep(0.05)
    with contextlib.suppress(queue.Empty):
        while True:
            node.sdo.responses.get_nowait()


def _tail(values: deque[float], last: int | None) -> np.ndarray:
    if last is None or last >= len(values):
        return np.array(values)
    return np.fromiter(itertools.islice(reversed(values), last), float, last)[::-1]


class DriveError(RuntimeError):
    """A drive did not do what was asked (SDO abort, timeout, refused transition)."""


@dataclass(frozen=True)
class MasterConfig:
    """Everything the master needs; the ROS node fills it from parameters."""

    joint_names: tuple[str, ...] = ("actuator_1", "actuator_2")
    node_ids: tuple[int, ...] = (1, 2)
    limits: dict[str, AxisLimits] = field(default_factory=dict)
    eds: str | None = None
    sync_period: float = 1e-3
    # simulation only (0 = off, the real-bus behaviour): a cycle up to this late (s) is not
    # skipped; the loop runs the missed cycles back to back and stamps every cycle (setpoints,
    # SYNC frame, feedback) with the time it was due, so a lock-stepped simulated plant stays on
    # the nominal schedule. See docs/drives.md, "Simulated time".
    sync_catch_up: float = 0.0
    # the same while a profile runs (simulation): a slip of the schedule mid-motion freezes the
    # lock-stepped plant while host time goes on, which the load cells see as a jolt; at rest a
    # slip is harmless, so the schedule may lag further only while moving
    sync_catch_up_in_profile: float = 0.0
    master_node_id: int = 127
    master_heartbeat_period: float = 0.02
    drive_heartbeat_period: float = 0.02
    drive_heartbeat_timeout: float = 0.2  # the master's consumer time for the drives
    drive_consumer_timeout: float = 0.2  # 0x1016: the drives' consumer time for the master
    rpdo_deadline: float = 0.05  # 0x1400 sub 5
    # s (and more than 3 SYNCs) without a TPDO from an enabled axis: stop; its heartbeat alone
    # does not show that it follows (a drive's PDOs can stop while its heartbeat goes on)
    feedback_timeout: float = 0.05
    following_error_limit: float = 0.05  # rad, master quick-stop threshold
    drive_following_error_window: float = 0.2  # rad, 0x6065 (drive faults beyond it)
    drive_following_error_timeout: float = 0.01  # s, 0x6066
    lock_tolerance: float = 0.002  # rad
    start_tolerance: float = 0.01  # rad
    quick_stop_deceleration: float = 100.0  # rad/s^2, 0x6085
    cancel_deceleration: float = 200.0  # rad/s^2, controlled stop of a cancelled profile
    max_torque: float = 131.0  # Nm, 0x6072
    servo_gains: tuple[float, float, float] | None = None  # (kp, kd, ki) to 0x2000-0x2002
    sdo_timeout: float = 0.5
    boot_timeout: float = 2.0
    state_timeout: float = 1.0
    feedforward_half_sample: bool = True  # send the mean of tau[k-1], tau[k] with setpoint k

    def __post_init__(self) -> None:
        if len(self.joint_names) != len(self.node_ids) or not self.node_ids:
            raise ValueError("joint_names and node_ids must have the same, non-zero length")
        if len(set(self.node_ids)) != len(self.node_ids):
            raise ValueError("node ids must be unique")
        for nid in (*self.node_ids, self.master_node_id):
            if not 1 <= nid <= 127:
                raise ValueError(f"node id {nid} outside 1..127")
        if self.master_node_id in self.node_ids:
            raise ValueError("master_node_id must differ from the drive node ids")
        if not 1e-4 <= self.sync_period <= 0.1:
            raise ValueError("sync_period must be in [0.1 ms, 100 ms]")
        if not (0.0 <= self.sync_catch_up <= 1.0 and 0.0 <= self.sync_catch_up_in_profile <= 2.0):
            raise ValueError("sync_catch_up must be in [0, 1] s, sync_catch_up_in_profile in "
                             "[0, 2] s")


@dataclass
class AxisStatus:
    """Live state of one axis as seen by the master."""

    joint_name: str
    node_id: int
    counts_per_rad: float = 1.0
    rated_torque: float = 1.0
    statusword: int = 0
    state: State = State.UNKNOWN
    mode: int = 0
    position: float = 0.0
    velocity: float = 0.0
    effort: float = 0.0
    drive_following_error: float = 0.0
    position_setpoint: float = 0.0
    torque_setpoint: float = 0.0
    following_error: float = 0.0
    last_emcy_code: int = 0
    heartbeat_ok: bool = False
    locked: bool = False
    lock_pending: bool = False
    lock_reference: float = 0.0
    feedback_count: int = 0  # TPDO1 frames received
    feedback_sync: int = 0  # number of the SYNC the last TPDO1 answers (0: none yet)
    feedback_time: float = 0.0  # monotonic time of the last TPDO1
    feedback_stamp: float = 0.0  # stamp of that SYNC, unix time (stamp of joint_states)
    heartbeat_time: float = 0.0

    @property
    def enabled(self) -> bool:
        return self.state == State.OPERATION_ENABLED

    @property
    def fault(self) -> bool:
        return c.is_fault(self.state)


@dataclass
class Snapshot:
    """A consistent copy of the master state (what the ROS node publishes)."""

    stamp: float
    armed: bool
    running_profile: bool
    axes: list[AxisStatus]
    malformed_frames: int
    unexpected_frames: int
    lost_sync_cycles: int
    sync_period: float
    cycles: int
    safety_message: str
    rx_overruns: int = 0  # frames lost by a full receive FIFO (simulated bus), since start


@dataclass(frozen=True)
class FeedbackSample:
    """What the drives reported at one SYNC (rad, rad/s, Nm per axis), stamped with it."""

    sync: int
    stamp: float  # unix time
    positions: list[float]
    velocities: list[float]
    efforts: list[float]


@dataclass
class ProfileRun:
    """A profile being executed; the ROS action polls it."""

    trajectory: SampledTrajectory
    axis_indices: tuple[int, ...]
    index: int = 0
    max_tracking_error: float = 0.0
    tracking_error: float = 0.0
    samples_sent: int = 0
    cancel_requested: bool = False
    stopping: bool = False
    done: threading.Event = field(default_factory=threading.Event)
    success: bool = False
    message: str = ""
    _stop_velocity: list[float] = field(default_factory=list)
    errors: list[float] = field(default_factory=list)

    @property
    def progress(self) -> float:
        return min(1.0, self.index / max(1, self.trajectory.samples))


class DriveMaster:
    """The CiA 402 master (see module docstring). Thread-safe public methods."""

    def __init__(self, config: MasterConfig, bus: can.BusABC,
                 lock_actuator: Callable[[int, bool], None] | None = None,
                 on_event: Callable[[str], None] | None = None,
                 pace: Callable[[], object] | None = None) -> None:
        """``pace()`` (simulation): called right after every SYNC, it lets simulated devices
        handle the cycle's frames in this thread (the caller passes the simulated drives' pump),
        so that they keep step with the master whatever the scheduling of other threads."""
        self.config = config
        self._pace = pace
        self.bus = bus
        self.network = canopen.Network(bus)
        self.network.NOTIFIER_CYCLE = 0.1  # quick shutdown
        self.monitor = FrameMonitor(config.node_ids)
        self.network.listeners.append(self.monitor)
        self.axes = [AxisStatus(n, i) for n, i in zip(config.joint_names, config.node_ids,
                                                       strict=True)]
        self.nodes: list[canopen.RemoteNode] = []
        self._lock_actuator = lock_actuator
        self._on_event = on_event or (lambda msg: LOG.warning("%s", msg))
        self._state_lock = threading.RLock()
        self._sdo_lock = threading.RLock()
        self._armed = False
        self._run: ProfileRun | None = None
        self._safety_message = ""
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._worker = threading.Thread(target=self._work, name="drive-master-worker",
                                        daemon=True)
        self._jobs: queue.Queue[Callable[[], None] | None] = queue.Queue()
        self._hb_task: canopen.network.PeriodicMessageTask | None = None
        self._lost_sync = 0
        self._cycles = 0
        self._periods: deque[float] = deque(maxlen=200_000)
        self._lateness: deque[float] = deque(maxlen=200_000)  # s past due, per cycle sent
        # unix time stamp of SYNC number m (1-based) at [m % HIST]: when it was sent, or (catch-up
        # mode) when it was due; the feedback of SYNC m is stamped with it
        self._sync_stamp = np.zeros(HIST)
        # setpoint sent with SYNC number m (1-based) at [m % HIST]; TPDO number n answers SYNC n
        # and reports the position reached at that SYNC, i.e. the setpoint of SYNC n - 1
        self._hist = np.zeros((HIST, len(self.axes)))
        self._hist_tag = np.full(HIST, -1, dtype=np.int64)
        # feedback of SYNC n (TPDO1 position/torque + TPDO2 velocity) per axis at [n % HIST]
        self._fb = np.zeros((HIST, len(self.axes), 3))
        self._fb_tag = np.full((HIST, len(self.axes)), -1, dtype=np.int64)
        self._checked = [0] * len(self.axes)
        self._hb_late_since: list[tuple[float, int] | None] = [None] * len(self.axes)
        self._fb_late_since: list[tuple[float, int] | None] = [None] * len(self.axes)
        # unix time SYNC m was actually sent (inf until then), to tell which SYNC a TPDO answers
        self._sync_sent = np.full(HIST, np.inf)
        self._last_sync_time = 0.0
        self._started = False
        self._closed = False
        self.record: list[tuple[float, ...]] | None = None  # optional per-cycle log (benchmarks)
        #: called every cycle while an axis is enabled: (unix time, setpoints rad, torques Nm)
        self.on_setpoints: Callable[[float, list[float], list[float]], None] | None = None

    # --- start-up --------------------------------------------------------------------------------
    def start(self) -> DriveMaster:
        """Connect, configure every drive over SDO, start heartbeat, NMT start, setpoint loop."""
        eds = self.config.eds
        if eds is None:
            eds = str(default_eds_path())
        if not Path(eds).is_file():
            raise DriveError(f"EDS file not found: {eds}")
        self.network.connect()
        for axis in self.axes:
            node = canopen.RemoteNode(axis.node_id, eds)
            node.sdo.RESPONSE_TIMEOUT = self.config.sdo_timeout
            self.network.add_node(node)
            self.nodes.append(node)
        self.network.subscribe(0x80, lambda *a: None)  # SYNC of another master: not an error
        for k, node in enumerate(self.nodes):
            self.network.subscribe(0x700 + node.id, self._make_heartbeat_cb(k))
            node.emcy.add_callback(self._make_emcy_cb(k))
        for axis, node in zip(self.axes, self.nodes, strict=True):
            self._reset_node(node)
            self._configure(axis, node)
        mid = self.config.master_node_id
        self._hb_task = self.network.send_periodic(0x700 + mid, bytes([5]),
                                                   self.config.master_heartbeat_period)
        for node in self.nodes:
            node.nmt.state = "OPERATIONAL"
        self._worker.start()
        self._thread = threading.Thread(target=self._loop, name="drive-master-sync", daemon=True)
        self._thread.start()
        self._started = True
        return self

    def _reset_node(self, node: canopen.RemoteNode) -> None:
        """NMT reset node (power-on defaults) and wait for its boot-up message."""
        booted = threading.Event()

        def on_bootup(can_id: int, data: bytearray, timestamp: float) -> None:
            if len(data) == 1 and data[0] == 0:
                booted.set()

        self.network.subscribe(0x700 + node.id, on_bootup)
        try:
            node.nmt.send_command(0x81)
            if not booted.wait(self.config.boot_timeout):
                LOG.warning("no boot-up from node %d; trying SDO anyway", node.id)
        finally:
            self.network.unsubscribe(0x700 + node.id, on_bootup)

    def _sdo_write(self, node: canopen.RemoteNode, index: int, sub: int | None,
                   value: int | float) -> None:
        with self._sdo_lock:
            try:
                var = node.sdo[index] if sub is None else node.sdo[index][sub]
                try:
                    var.raw = value
                except canopen.SdoCommunicationError:
                    _drain_sdo(node)
                    var.raw = value  # one retry: a lost frame is not yet a dead drive
            except canopen.SdoAbortedError as exc:
                raise DriveError(f"node {node.id}: SDO write 0x{index:04X}"
                                 f"{'' if sub is None else f':{sub}'} aborted: {exc}") from exc
            except canopen.SdoCommunicationError as exc:
                raise DriveError(f"node {node.id}: no SDO response ({exc})") from exc

    def _sdo_read(self, node: canopen.RemoteNode, index: int, sub: int | None = None
                  ) -> int | float:
        with self._sdo_lock:
            try:
                var = node.sdo[index] if sub is None else node.sdo[index][sub]
                try:
                    return var.raw
                except canopen.SdoCommunicationError:
                    _drain_sdo(node)
                    return var.raw  # one retry
            except canopen.SdoAbortedError as exc:
                raise DriveError(f"node {node.id}: SDO read 0x{index:04X} aborted: {exc}") \
                    from exc
            except canopen.SdoCommunicationError as exc:
                raise DriveError(f"node {node.id}: no SDO response ({exc})") from exc

    def _configure(self, axis: AxisStatus, node: canopen.RemoteNode) -> None:
        cfg = self.config
        dtype = int(self._sdo_read(node, c.DEVICE_TYPE))
        if dtype & 0xFFFF != 402:
            raise DriveError(f"node {node.id}: device type 0x{dtype:08X} is not CiA 402")
        axis.rated_torque = float(self._sdo_read(node, c.RATED_TORQUE)) / 1000.0
        inc = int(self._sdo_read(node, c.ENCODER_RESOLUTION, 1))
        rev = int(self._sdo_read(node, c.ENCODER_RESOLUTION, 2))
        axis.counts_per_rad = inc / rev / (2 * math.pi)
        cpr = axis.counts_per_rad
        w = self._sdo_write
        w(node, c.PRODUCER_HEARTBEAT, None, round(cfg.drive_heartbeat_period * 1000))
        w(node, c.CONSUMER_HEARTBEAT, 1,
          (cfg.master_node_id << 16) | round(cfg.drive_consumer_timeout * 1000))
        w(node, c.COMM_CYCLE_PERIOD, None, round(cfg.sync_period * 1e6))
        w(node, c.ABORT_CONNECTION_OPTION, None, 1)
        w(node, c.MODES_OF_OPERATION, None, c.MODE_CSP)
        w(node, c.FOLLOWING_ERROR_WINDOW, None, round(cfg.drive_following_error_window * cpr))
        w(node, c.FOLLOWING_ERROR_TIMEOUT, None, round(cfg.drive_following_error_timeout * 1000))
        w(node, c.MAX_TORQUE, None,
          min(65535, max(0, nm_to_permille(cfg.max_torque, axis.rated_torque))))
        w(node, c.QUICK_STOP_DECELERATION, None, round(cfg.quick_stop_deceleration * cpr))
        lim = cfg.limits.get(axis.joint_name)
        if lim is not None:
            w(node, c.SOFTWARE_POSITION_LIMIT, 1, max(INT32_MIN, round(lim.position_min * cpr)))
            w(node, c.SOFTWARE_POSITION_LIMIT, 2, min(INT32_MAX, round(lim.position_max * cpr)))
        if cfg.servo_gains is not None:
            for index, value in zip((c.SERVO_KP, c.SERVO_KD, c.SERVO_KI), cfg.servo_gains,
                                    strict=True):
                w(node, index, None, float(value))
        with self._sdo_lock:
            try:
                self._map_pdos(axis, node)
            except canopen.SdoAbortedError as exc:
                raise DriveError(f"node {node.id}: PDO mapping refused: {exc}") from exc
            except canopen.SdoCommunicationError as exc:
                raise DriveError(f"node {node.id}: no SDO response ({exc})") from exc
        axis.statusword = int(self._sdo_read(node, c.STATUSWORD))
        axis.state = c.decode_statusword(axis.statusword)
        axis.position = int(self._sdo_read(node, c.POSITION_ACTUAL)) / cpr
        axis.position_setpoint = axis.position
        axis.heartbeat_time = time.monotonic()
        axis.heartbeat_ok = True

    def _map_pdos(self, axis: AxisStatus, node: canopen.RemoteNode) -> None:
        nid = node.id
        node.rpdo.read(from_od=True)
        node.tpdo.read(from_od=True)
        r1 = node.rpdo[1]
        r1.clear()
        r1.add_variable(c.TARGET_POSITION)
        r1.add_variable(c.TORQUE_OFFSET)
        r1.cob_id, r1.trans_type, r1.enabled = 0x200 + nid, 1, True
        r1.event_timer = round(self.config.rpdo_deadline * 1000)
        r2 = node.rpdo[2]
        r2.clear()
        r2.cob_id, r2.enabled = 0x300 + nid, False
        t1 = node.tpdo[1]
        t1.clear()
        t1.add_variable(c.STATUSWORD)
        t1.add_variable(c.POSITION_ACTUAL)
        t1.add_variable(c.TORQUE_ACTUAL)
        t1.cob_id, t1.trans_type, t1.enabled = 0x180 + nid, 1, True
        t2 = node.tpdo[2]
        t2.clear()
        t2.add_variable(c.VELOCITY_ACTUAL)
        t2.add_variable(c.FOLLOWING_ERROR_ACTUAL)
        t2.cob_id, t2.trans_type, t2.enabled = 0x280 + nid, 1, True
        for m in (r1, r2, t1, t2):
            m.save()
        self.monitor.expect_pdo(t1.cob_id, 8)
        self.monitor.expect_pdo(t2.cob_id, 8)
        k = self.axes.index(axis)
        t1.add_callback(self._make_tpdo1_cb(k))
        t2.add_callback(self._make_tpdo2_cb(k))

    # --- bus callbacks (notifier thread) ---------------------------------------------------------
    def _make_tpdo1_cb(self, k: int) -> Callable[[canopen.pdo.PdoMap], None]:
        axis = self.axes[k]

        def cb(m: canopen.pdo.PdoMap) -> None:
            if len(m.data) != 8:
                return  # counted as malformed by the frame monitor
            sw, pos, tq = TPDO1.unpack(m.data)
            with self._state_lock:
                axis.statusword = sw
                axis.state = c.decode_statusword(sw)
                axis.position = pos / axis.counts_per_rad
                axis.effort = permille_to_nm(tq, axis.rated_torque)
                axis.feedback_count += 1
                axis.feedback_sync = self._sync_of(m.timestamp) or axis.feedback_sync + 1
                axis.feedback_time = time.monotonic()
                axis.feedback_stamp = self._feedback_stamp(axis.feedback_sync)
        return cb

    def _make_tpdo2_cb(self, k: int) -> Callable[[canopen.pdo.PdoMap], None]:
        axis = self.axes[k]

        def cb(m: canopen.pdo.PdoMap) -> None:
            if len(m.data) != 8:
                return
            vel, fe = TPDO2.unpack(m.data)
            with self._state_lock:
                axis.velocity = vel / axis.counts_per_rad
                axis.drive_following_error = fe / axis.counts_per_rad
                # a drive sends TPDO2 right after TPDO1 of the same SYNC: the pair is complete
                n = axis.feedback_sync
                self._fb[n % HIST, k] = (axis.position, axis.velocity, axis.effort)
                self._fb_tag[n % HIST, k] = n
        return cb

    def _make_heartbeat_cb(self, k: int) -> Callable[[int, bytearray, float], None]:
        axis = self.axes[k]

        def cb(can_id: int, data: bytearray, timestamp: float) -> None:
            if len(data) == 1:
                axis.heartbeat_time = time.monotonic()
        return cb

    def _make_emcy_cb(self, k: int) -> Callable[[canopen.emcy.EmcyError], None]:
        axis = self.axes[k]

        def cb(err: canopen.emcy.EmcyError) -> None:
            axis.last_emcy_code = err.code
            if err.code & 0xFF00:
                self._safety_stop(f"EMCY 0x{err.code:04X} ({c.emcy_name(err.code)}) from "
                                  f"{axis.joint_name}", quick_stop=True)
        return cb

    # --- setpoint loop ---------------------------------------------------------------------------
    def _loop(self) -> None:
        T = self.config.sync_period
        catch_up = self.config.sync_catch_up
        wall_offset = time.time() - time.monotonic()  # due times (monotonic) -> unix stamps
        next_t = time.monotonic() + T
        prev_sync = None
        while not self._stop.is_set():
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            now = time.monotonic()
            late = now - next_t
            run = self._run
            moving = run is not None and not run.done.is_set()
            bound = (max(catch_up, self.config.sync_catch_up_in_profile)
                     if moving and catch_up > 0 else catch_up)
            if late > max(T, bound):
                missed = int(late / T)
                self._lost_sync += missed
                next_t += missed * T
            due = next_t
            next_t += T
            self._lateness.append(max(0.0, now - due))
            stamp = due + wall_offset if catch_up > 0 else time.time()
            try:
                self._cycle(now, stamp)
                self._sync_sent[(self._cycles + 1) % HIST] = time.time()
                self._send_sync(stamp if catch_up > 0 else None)
                if self._pace is not None:
                    self._pace()
            except can.CanError as exc:
                LOG.error("CAN send failed: %s", exc)
                self._safety_stop(f"CAN send failed: {exc}", quick_stop=False)
            except Exception:
                LOG.exception("setpoint cycle failed")
            sent = time.monotonic()
            if prev_sync is not None:
                self._periods.append(sent - prev_sync)
            prev_sync = sent
            self._last_sync_time = sent
            self._cycles += 1

    def _send_sync(self, stamp: float | None) -> None:
        """Send the SYNC frame. With ``stamp`` (catch-up mode) the frame carries the time it was
        due as its timestamp: a simulated bus (``drive.bus.CheapCopyVirtualBus``) delivers it
        with that time, a real bus ignores it."""
        if stamp is None:
            self.network.sync.transmit()
            return
        msg = can.Message(arbitration_id=self.network.sync.cob_id, is_extended_id=False,
                          data=b"", timestamp=stamp)
        with self.network.send_lock:
            self.network.bus.send(msg)

    def _feedback_stamp(self, n: int) -> float:
        """Unix time stamp of SYNC number ``n``, at which the drive sampled its TPDOs (the
        reception time if that SYNC is not known)."""
        if n > 0 and self._hist_tag[n % HIST] == n:
            return float(self._sync_stamp[n % HIST])
        return time.time()

    def _sync_of(self, frame_time: float | None) -> int:
        """Number of the newest SYNC sent before a frame with this (unix) timestamp: the SYNC
        whose synchronous TPDOs it carries (a drive answers a SYNC within the cycle). 0 when the
        frame has no timestamp or is older than the recent SYNCs. Unlike counting TPDOs, a lost
        frame does not shift every later attribution. The timestamp must be on the host's
        clock (socketcan, the virtual buses); an interface that stamps frames on a clock of its
        own (more than 1 s off) gets 0, and the caller counts frames instead."""
        if not frame_time or abs(frame_time - time.time()) > 1.0:
            return 0
        m = self._cycles + 1  # possibly being sent right now
        for _ in range(64):
            if m <= 0:
                break
            if self._hist_tag[m % HIST] == m and self._sync_sent[m % HIST] <= frame_time:
                return m
            m -= 1
        return 0

    def _still_late(self, since: list[tuple[float, int] | None], k: int, late: bool,
                    now: float) -> bool:
        """Whether axis ``k`` is late (``late``) and still was 20 ms and 3 cycles after it was
        first seen late (``since[k]`` keeps when): a frame queued while this process was
        descheduled gets the chance to be processed before anything is declared lost."""
        if not late:
            since[k] = None
            return False
        seen = since[k]
        if seen is None:
            seen = since[k] = (now, self._cycles)
        return now - seen[0] >= 0.02 and self._cycles - seen[1] >= 3

    def _cycle(self, now: float, stamp: float) -> None:
        """One SYNC cycle: check feedback, compute and send setpoints (before the SYNC).
        ``now``: monotonic time (timeouts); ``stamp``: unix time stamp of this cycle."""
        cfg = self.config
        run = self._run
        with self._state_lock:
            for k, axis in enumerate(self.axes):
                fresh = axis.feedback_count > self._checked[k]
                self._checked[k] = axis.feedback_count
                n = axis.feedback_sync
                ok = now - axis.heartbeat_time <= cfg.drive_heartbeat_timeout
                if self._still_late(self._hb_late_since, k, not ok, now) and axis.heartbeat_ok:
                    axis.heartbeat_ok = False
                    self._safety_stop(f"heartbeat of {axis.joint_name} (node {axis.node_id}) "
                                      "lost", quick_stop=True)
                elif ok:
                    axis.heartbeat_ok = True
                # no TPDO for feedback_timeout (after a stall of this thread, late cycles run
                # back to back before the frames they produced have been read)
                silent = now - axis.feedback_time
                if self._still_late(self._fb_late_since, k, axis.enabled and self._armed
                                    and axis.feedback_count > 0
                                    and silent > cfg.feedback_timeout, now):
                    self._fb_late_since[k] = None
                    self._safety_stop(f"no feedback (TPDO) from {axis.joint_name} for "
                                      f"{silent:.3f} s", quick_stop=True)
                if axis.locked and abs(axis.position - axis.lock_reference) > cfg.lock_tolerance:
                    self._safety_stop(
                        f"locked axis {axis.joint_name} moved "
                        f"{axis.position - axis.lock_reference:+.4f} rad (tolerance "
                        f"{cfg.lock_tolerance} rad)", quick_stop=True)
                    axis.lock_reference = axis.position  # report once
                if axis.enabled and fresh and self._hist_tag[(n - 1) % HIST] == n - 1:
                    # the position at SYNC n is the target sent with SYNC n-1 (CSP interpolation)
                    axis.following_error = self._hist[(n - 1) % HIST, k] - axis.position
                    if abs(axis.following_error) > cfg.following_error_limit and self._armed:
                        self._safety_stop(
                            f"following error {axis.following_error:+.4f} rad on "
                            f"{axis.joint_name} beyond {cfg.following_error_limit} rad",
                            quick_stop=True)
                elif not axis.enabled:
                    axis.following_error = 0.0
            if run is not None and not run.done.is_set():
                self._advance_run(run)
            for axis, node in zip(self.axes, self.nodes, strict=True):
                if axis.locked or axis.lock_pending:
                    continue
                if not axis.enabled:
                    # track the actual position so that ENABLE is bumpless
                    axis.position_setpoint = axis.position
                    axis.torque_setpoint = 0.0
                self.network.send_message(node.rpdo[1].cob_id, RPDO1.pack(
                    max(INT32_MIN, min(INT32_MAX, round(
                        axis.position_setpoint * axis.counts_per_rad))),
                    nm_to_permille(axis.torque_setpoint, axis.rated_torque)))
            m = self._cycles + 1  # the SYNC about to be sent
            self._hist[m % HIST] = [a.position_setpoint for a in self.axes]
            self._sync_stamp[m % HIST] = stamp
            self._sync_sent[m % HIST] = np.inf  # not sent yet: no TPDO answers it
            self._hist_tag[m % HIST] = m
            if self.on_setpoints is not None and any(a.enabled for a in self.axes):
                self.on_setpoints(stamp, [a.position_setpoint for a in self.axes],
                                  [a.torque_setpoint for a in self.axes])
            if self.record is not None:
                self.record.append((now, *(a.position_setpoint for a in self.axes),
                                    *(a.position for a in self.axes),
                                    *(a.torque_setpoint for a in self.axes)))

    def _advance_run(self, run: ProfileRun) -> None:
        traj = run.trajectory
        T = traj.period
        if not self._armed:  # a quick stop or safety stop disarmed the drives: no more setpoints
            self._finish_run(run, False, "aborted: drives disarmed"
                             + (f" ({self._safety_message})" if self._safety_message else ""))
            return
        # tracking error of the samples already reached
        errs = [abs(self.axes[k].following_error) for k in run.axis_indices]
        run.tracking_error = max(errs) if errs else 0.0
        if run.index >= 2:
            run.max_tracking_error = max(run.max_tracking_error, run.tracking_error)
            run.errors.append(run.tracking_error)
        if run.cancel_requested and not run.stopping:
            run.stopping = True
            run._stop_velocity = []
            for j in range(len(run.axis_indices)):
                i = max(1, min(run.index, traj.samples - 1))
                run._stop_velocity.append(
                    float(traj.positions[i, j] - traj.positions[i - 1, j]) / T)
        if run.stopping:
            a = self.config.cancel_deceleration * T
            moving = False
            for j, k in enumerate(run.axis_indices):
                v = run._stop_velocity[j]
                v = math.copysign(max(abs(v) - a, 0.0), v)
                run._stop_velocity[j] = v
                self.axes[k].position_setpoint += v * T
                self.axes[k].torque_setpoint = 0.0
                moving = moving or v != 0.0
            if not moving:
                self._finish_run(run, False, "cancelled: controlled stop done")
            return
        if run.index >= traj.samples:
            # wait for the last setpoints to be reached (2 cycles of CSP latency)
            if run.index >= traj.samples + 2:
                self._finish_run(run, True, "profile completed")
            run.index += 1
            for k in run.axis_indices:
                self.axes[k].torque_setpoint = 0.0
            return
        i = run.index
        for j, k in enumerate(run.axis_indices):
            axis = self.axes[k]
            axis.position_setpoint = float(traj.positions[i, j])
            if self.config.feedforward_half_sample and i > 0:
                axis.torque_setpoint = 0.5 * float(traj.torques[i - 1, j] + traj.torques[i, j])
            else:
                axis.torque_setpoint = float(traj.torques[i, j])
        run.index += 1
        run.samples_sent += 1

    def _finish_run(self, run: ProfileRun, success: bool, message: str) -> None:
        run.success = success
        run.message = message
        for k in run.axis_indices:
            self.axes[k].torque_setpoint = 0.0
        self._run = None
        run.done.set()

    def _safety_stop(self, reason: str, quick_stop: bool) -> None:
        """Abort any run, disarm, and quick-stop the enabled drives (from any thread)."""
        with self._state_lock:
            run = self._run
            if run is not None and not run.done.is_set():
                self._finish_run(run, False, f"aborted: {reason}")
            first = not self._safety_message or self._armed
            self._armed = False
            self._safety_message = reason
            targets = [k for k, a in enumerate(self.axes) if a.enabled]
        if first:
            self._on_event(reason)
        if quick_stop and targets:
            self._jobs.put(lambda: self._quick_stop(targets))

    def _quick_stop(self, targets: list[int]) -> None:
        for k in targets:
            try:
                self._sdo_write(self.nodes[k], c.CONTROLWORD, None, c.CMD_QUICK_STOP)
            except DriveError as exc:
                LOG.error("quick stop of %s failed: %s", self.axes[k].joint_name, exc)

    def _work(self) -> None:
        while True:
            job = self._jobs.get()
            if job is None:
                return
            try:
                job()
            except Exception:
                LOG.exception("drive job failed")

    # --- state machine commands ------------------------------------------------------------------
    def _indices(self, names: list[str] | tuple[str, ...]) -> list[int]:
        if not names:
            return list(range(len(self.axes)))
        out = []
        for n in names:
            if n not in self.config.joint_names:
                raise DriveError(f"unknown joint {n!r} (axes: {list(self.config.joint_names)})")
            out.append(self.config.joint_names.index(n))
        return out

    def _drive_to(self, k: int, goal: State) -> None:
        """Walk the CiA 402 state machine of axis k to ``goal`` with SDO controlword writes."""
        node, axis = self.nodes[k], self.axes[k]
        deadline = time.monotonic() + self.config.state_timeout
        prev_cw = None
        while True:
            sw = int(self._sdo_read(node, c.STATUSWORD))
            state = c.decode_statusword(sw)
            with self._state_lock:
                axis.statusword, axis.state = sw, state
            if state == goal:
                return
            cw = c.controlword_towards(state, goal)
            if time.monotonic() > deadline:
                raise DriveError(f"{axis.joint_name}: stuck in {state.value} on the way to "
                                 f"{goal.value}")
            if cw is None:
                time.sleep(0.005)
                continue
            if cw == c.CMD_FAULT_RESET and prev_cw == c.CMD_FAULT_RESET:
                self._sdo_write(node, c.CONTROLWORD, None, 0)  # rising edge again
            self._sdo_write(node, c.CONTROLWORD, None, cw)
            prev_cw = cw

    def command(self, command: int, names: list[str] | tuple[str, ...] = ()) -> str:
        """Run a DriveCommand (1 ENABLE, 2 DISABLE, 3 QUICK_STOP, 4 FAULT_RESET); returns a message,
        raises DriveError when refused or failed."""
        if command not in COMMANDS:
            raise DriveError(f"unknown command {command}")
        idx = self._indices(names)
        name = COMMANDS[command]
        if command == 1:
            return self._enable(idx, explicit=bool(names))
        if command in (2, 3):
            with self._state_lock:
                run = self._run
                if run is not None and not run.done.is_set():
                    self._finish_run(run, False, f"aborted: {name} requested")
            errors = []
            for k in idx:
                axis = self.axes[k]
                try:
                    if command == 3:
                        if axis.enabled:
                            self._sdo_write(self.nodes[k], c.CONTROLWORD, None, c.CMD_QUICK_STOP)
                    elif not axis.fault:
                        self._drive_to(k, State.SWITCH_ON_DISABLED)
                except DriveError as exc:
                    errors.append(str(exc))
            with self._state_lock:
                if not any(a.enabled for a in self.axes if not a.fault) or command == 3:
                    self._armed = False
            if errors:
                raise DriveError("; ".join(errors))
            return f"{name} done on {[self.axes[k].joint_name for k in idx]}"
        # FAULT_RESET
        for k in idx:
            if self.axes[k].fault or self.axes[k].state == State.QUICK_STOP_ACTIVE:
                self._drive_to(k, State.SWITCH_ON_DISABLED)
        with self._state_lock:
            self._safety_message = ""
        return f"FAULT_RESET done on {[self.axes[k].joint_name for k in idx]}"

    def _enable(self, idx: list[int], explicit: bool) -> str:
        targets = []
        for k in idx:
            axis = self.axes[k]
            if axis.locked or axis.lock_pending:
                if explicit:
                    raise DriveError(f"{axis.joint_name} is locked: unlock it before ENABLE")
                continue
            if axis.fault:
                raise DriveError(f"{axis.joint_name} is in {axis.state.value}: FAULT_RESET "
                                 "first")
            if not axis.heartbeat_ok:
                raise DriveError(f"{axis.joint_name}: no heartbeat from node {axis.node_id}")
            targets.append(k)
        if not targets:
            raise DriveError("no unlocked axis to enable")
        for k in targets:
            self._sdo_write(self.nodes[k], c.MODES_OF_OPERATION, None, c.MODE_CSP)
            with self._state_lock:
                self.axes[k].position_setpoint = self.axes[k].position
                self.axes[k].torque_setpoint = 0.0
            self._drive_to(k, State.OPERATION_ENABLED)
        with self._state_lock:
            self._armed = True
            self._safety_message = ""
        return f"enabled {[self.axes[k].joint_name for k in targets]}"

    # --- lock ------------------------------------------------------------------------------------
    def set_lock(self, name: str, lock: bool, confirmed: bool) -> str:
        """Lock (disable, then locked once confirmed) or unlock an axis."""
        (k,) = self._indices([name])
        axis = self.axes[k]
        with self._state_lock:
            if self._run is not None and not self._run.done.is_set():
                raise DriveError("cannot change a lock while a profile runs")
        if lock:
            if axis.enabled or axis.state == State.QUICK_STOP_ACTIVE:
                self._drive_to(k, State.SWITCH_ON_DISABLED)
            with self._state_lock:
                axis.lock_pending = True
            if self._lock_actuator is not None:
                self._lock_actuator(k, True)
            if not confirmed:
                return (f"{name} disabled; waiting for the mechanical lock to be confirmed "
                        "(call again with confirmed=true)")
            with self._state_lock:
                axis.locked, axis.lock_pending = True, False
                axis.lock_reference = axis.position
            return f"{name} locked at {axis.position:.4f} rad"
        if not confirmed:
            raise DriveError(f"unlocking {name} needs confirmed=true (the lock is removed)")
        if self._lock_actuator is not None:
            self._lock_actuator(k, False)
        with self._state_lock:
            axis.locked = axis.lock_pending = False
        return f"{name} unlocked (disabled; ENABLE to use it)"

    # --- profiles --------------------------------------------------------------------------------
    def start_profile(self, traj: SampledTrajectory) -> ProfileRun:
        """Check ``traj`` and start it; raises TrajectoryRejected (nothing moved) when refused."""
        if abs(traj.period - self.config.sync_period) > 1e-12:
            raise TrajectoryRejected(f"trajectory period {traj.period} s differs from the SYNC "
                                     f"period {self.config.sync_period} s")
        with self._state_lock:
            if self._run is not None and not self._run.done.is_set():
                raise TrajectoryRejected("another profile is running")
            if not self._armed:
                raise TrajectoryRejected("drives not armed: send ENABLE first"
                                         + (f" (last stop: {self._safety_message})"
                                            if self._safety_message else ""))
            idx = []
            for name in traj.joint_names:
                if name not in self.config.joint_names:
                    raise TrajectoryRejected(f"unknown joint {name!r}")
                k = self.config.joint_names.index(name)
                axis = self.axes[k]
                if axis.locked or axis.lock_pending:
                    raise TrajectoryRejected(f"{name} is locked: it never receives setpoints")
                if not axis.enabled:
                    raise TrajectoryRejected(f"{name} is not enabled ({axis.state.value})")
                if not axis.heartbeat_ok:
                    raise TrajectoryRejected(f"{name}: heartbeat lost")
                idx.append(k)
            current = {self.axes[k].joint_name: self.axes[k].position_setpoint for k in idx}
            check_trajectory(traj, self.config.limits, current, self.config.start_tolerance)
            run = ProfileRun(traj, tuple(idx))
            self._run = run
            return run

    def cancel_profile(self, run: ProfileRun) -> None:
        """Controlled stop: decelerate the setpoints to rest, then finish the run."""
        run.cancel_requested = True

    # --- inspection ------------------------------------------------------------------------------
    def snapshot(self) -> Snapshot:
        with self._state_lock:
            mal, unexp = self.monitor.counts()
            return Snapshot(time.time(), self._armed,
                            self._run is not None and not self._run.done.is_set(),
                            [replace(a) for a in self.axes], mal, unexp, self._lost_sync,
                            self.config.sync_period, self._cycles, self._safety_message,
                            int(getattr(self.bus, "rx_overruns", 0)))

    def feedback_sample(self, at: int | None = None) -> FeedbackSample | None:
        """Feedback of one SYNC: position, velocity and torque every answering axis reported at
        that SYNC, with its stamp. ``at``: that SYNC's number, None for the newest complete one;
        None if it is not (or no longer) complete in the history.

        An axis that has not answered for ``FEEDBACK_STALE`` s (a dead drive) keeps its last
        values; the others are one coherent sample."""
        now = time.monotonic()
        with self._state_lock:
            live = [k for k, a in enumerate(self.axes)
                    if a.feedback_count > 0 and now - a.feedback_time < FEEDBACK_STALE]
            if not live:
                return None
            newest = min(self.axes[k].feedback_sync for k in live)
            if at is not None:
                candidates: Iterable[int] = (at,) if newest - HIST < at <= newest else ()
            else:
                candidates = range(newest, max(0, newest - 8), -1)
            for n in candidates:
                tags = self._fb_tag[n % HIST]
                if all(tags[k] == n for k in live):
                    values = self._fb[n % HIST].copy()
                    for k, a in enumerate(self.axes):
                        if k not in live:
                            values[k] = (a.position, a.velocity, a.effort)
                    return FeedbackSample(n, self._feedback_stamp(n), values[:, 0].tolist(),
                                          values[:, 1].tolist(), values[:, 2].tolist())
        return None

    def sync_periods(self, last: int | None = None) -> np.ndarray:
        """Measured intervals between consecutive SYNC frames sent (s); the ``last`` ones."""
        return _tail(self._periods, last)

    def sync_lateness(self, last: int | None = None) -> np.ndarray:
        """How late each SYNC cycle ran (s past its due time; in catch-up mode a cycle run back
        to back after a stall is as late as the stall); the ``last`` ones."""
        return _tail(self._lateness, last)

    @property
    def lost_sync_cycles(self) -> int:
        return self._lost_sync

    def wait_cycles(self, n: int, timeout: float = 5.0) -> bool:
        """Block until ``n`` more SYNC cycles have been sent (for tests and scripts)."""
        target = self._cycles + n
        deadline = time.monotonic() + timeout
        while self._cycles < target:
            if time.monotonic() > deadline:
                return False
            time.sleep(self.config.sync_period)
        return True

    def close(self) -> None:
        """Stop the loop and the heartbeat, leave the drives quick-stopped (best effort); a
        running profile ends as aborted. Idempotent."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        with self._state_lock:
            run = self._run
            if run is not None and not run.done.is_set():
                self._finish_run(run, False, "aborted: drive master closed")
        if self._started:
            for k, axis in enumerate(self.axes):
                if axis.enabled:
                    with contextlib.suppress(DriveError):
                        self._sdo_write(self.nodes[k], c.CONTROLWORD, None, c.CMD_QUICK_STOP)
        self._jobs.put(None)
        if self._hb_task is not None:
            self._hb_task.stop()
        with contextlib.suppress(Exception):
            self.network.disconnect()

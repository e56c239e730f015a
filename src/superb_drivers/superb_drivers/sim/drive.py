"""Simulated CiA 402 servo drives: real CANopen devices on a python-can bus, acting on the plant.

Each :class:`SimulatedDrive` is a ``canopen.LocalNode`` built from the installed EDS
(``config/etel_cia402.eds``). The device speaks the protocol itself, as a real drive would:

- NMT: boot-up message, pre-operational -> operational, reset node / communication; heartbeat
  producer (0x1017) and consumer (0x1016; monitoring starts at the first heartbeat received);
- SDO server (canopen) with aborts for unknown objects, read-only objects, wrong sizes, and
  unmappable PDO mapping entries (0x06040041/42);
- PDOs as configured over SDO in 0x1400/0x1600 (RPDO) and 0x1800/0x1A00 (TPDO): RPDOs are
  decoded into the object dictionary, synchronous TPDOs (transmission type 1..240) are sampled
  and sent at SYNC; RPDO deadline monitoring with the RPDO event timer (0x1400 sub 5);
- CiA 402 state machine (:mod:`superb_drivers.drive.cia402`) driven by the controlword (SDO or
  RPDO), quick stop (0x605A option 2 or 6, ramp 0x6085), fault reaction, fault reset; EMCY on
  faults (heartbeat loss 0x8130, RPDO deadline 0x8250, following error 0x8611 with 0x6065/0x6066);
  loss of the master (0x6007 abort connection option: 1 fault, 2 disable voltage, 3 quick stop);
- cyclic synchronous position mode (0x6060 = 8): the target position 0x607A is interpolated
  linearly over the SYNC period, a PID position loop (gains 0x2000-0x2002, SI) plus the torque
  offset 0x60B2 runs at the plant sub-step (10 kHz), torque limited by 0x6072.

:class:`SimulatedDriveSet` hosts the drives of one bus on one ``canopen.Network`` and owns the
stepping of the shared :class:`~superb_drivers.sim.plant.Plant`: at every SYNC it steps the plant
by one communication cycle period (0x1006), in lock-step with the master. When SYNC stops
(master gone), a watchdog thread keeps the plant running in wall-clock time so that the drives'
reactions (quick stop, fault reaction) actually happen.
"""

from __future__ import annotations

import logging
import math
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import can
import canopen
from canopen import objectdictionary
from canopen.sdo import SdoAbortedError

from superb_drivers.drive import cia402 as c
from superb_drivers.drive.cia402 import State
from superb_drivers.drive.eds import default_eds_path
from superb_drivers.drive.units import COUNTS_PER_RAD
from superb_drivers.sim.plant import Plant

LOG = logging.getLogger(__name__)

HARDWARE_TORQUE_LIMIT_NM = 131.0  # ETEL RTMBi140-100 peak torque
SDO_ABORT_NOT_MAPPABLE = 0x06040041
SDO_ABORT_PDO_LENGTH = 0x06040042
SDO_ABORT_VALUE_RANGE = 0x06090030
EMCY_PDO_LENGTH = 0x8210


@dataclass
class _Pdo:
    cob_id: int
    valid: bool
    trans_type: int
    event_timer_ms: int
    entries: list[tuple[int, int, int]]  # (index, subindex, bits)

    @property
    def size(self) -> int:
        return sum(bits for _i, _s, bits in self.entries) // 8


@dataclass
class _Ramp:
    t0: float
    v0: float
    p_ref: float
    decel: float
    then: State


@dataclass
class DriveStats:
    """Counters of one simulated drive (for tests)."""

    syncs: int = 0
    rpdos: int = 0
    bad_rpdos: int = 0
    tpdos: int = 0
    emcys: list[int] = field(default_factory=list)


class SimulatedDrive:
    """One simulated CiA 402 drive on ``axis`` (0 or 1) of the plant (see module docstring)."""

    def __init__(self, node_id: int, axis: int, plant: Plant, eds: str | Path | None = None,
                 rated_torque_nm: float | None = None) -> None:
        self.axis = axis
        self.plant = plant
        self.node = canopen.LocalNode(node_id, str(eds or default_eds_path()))
        self.id = node_id
        self.lock = threading.RLock()
        self.state = State.NOT_READY_TO_SWITCH_ON
        self.stats = DriveStats()
        self._cw_prev = 0
        self._rpdos: list[_Pdo] = []
        self._tpdos: list[_Pdo] = []
        self._pdo_dirty = True
        self._subscribed: list[int] = []
        self._sync_counter = 0
        # servo state
        self._target_prev = 0.0
        self._target = 0.0
        self._target_vel = 0.0
        self._cycle_t0 = 0.0
        self._cycle_T = 1e-3
        self._tau_offset = 0.0
        self._integral = 0.0
        self._vel_est = 0.0
        self._pos_prev: float | None = None
        self._tau_cmd = 0.0
        self._limit_active = False
        self._fe_since: float | None = None
        self._fe_flag = False
        self._ramp: _Ramp | None = None
        self._last_rpdo_wall: float | None = None
        self._hb_last: float | None = None
        self._hb_lost = False
        self._suspect_hb = False
        self._suspect_rpdo = False
        self._error_code = 0
        self._cfg: dict[str, float] = {}
        self._cfg_gen = 0  # bumped by every invalidation (a build racing with one is dropped)
        if rated_torque_nm is not None:
            self.node.data_store.setdefault(c.RATED_TORQUE, {})[0] = struct.pack(
                "<I", int(rated_torque_nm * 1000))
        self.node.add_read_callback(self._on_read)
        self.node.add_write_callback(self._on_write)

    # --- OD access -------------------------------------------------------------------------------
    def get(self, index: int, subindex: int = 0) -> int | float:
        obj = self.node._find_object(index, subindex)
        return obj.decode_raw(self.node.get_data(index, subindex))

    def _store(self, index: int, subindex: int, value: int | float) -> None:
        obj = self.node._find_object(index, subindex)
        self.node.data_store.setdefault(index, {})[subindex] = obj.encode_raw(value)

    def _on_read(self, index: int, subindex: int, od: objectdictionary.ODVariable):
        """Live objects, computed from the device state."""
        if index == c.STATUSWORD:
            return self.statusword()
        if index == c.POSITION_ACTUAL:
            return self.plant.encoder_counts(self.axis)
        if index == c.VELOCITY_ACTUAL:
            return round(self._vel_est * COUNTS_PER_RAD)
        if index == c.TORQUE_ACTUAL:
            rated = self._cfg.get("rated", 40.0)
            return max(-32768, min(32767, round(self._tau_cmd / rated * 1000.0)))
        if index == c.MODES_DISPLAY:
            return int(self.get(c.MODES_OF_OPERATION))
        if index == c.FOLLOWING_ERROR_ACTUAL:
            return round((self._target - self.plant.position(self.axis)) * COUNTS_PER_RAD)
        if index == c.POSITION_DEMAND:
            return round(self._target * COUNTS_PER_RAD)
        if index == c.ERROR_CODE:
            return self._error_code
        if index == c.ERROR_REGISTER:
            return 0x01 if self._error_code else 0
        return None

    def _on_write(self, index: int, subindex: int, od: objectdictionary.ODVariable,
                  data: bytes) -> None:
        """Validate writes (abort = raise SdoAbortedError) and react to commands."""
        if RPDO_COMM <= index < 0x1C00:
            self._validate_pdo_write(index, subindex, data)
            self._pdo_dirty = True
        if index == c.CONTROLWORD:
            (cw,) = struct.unpack("<H", data)
            with self.lock:
                self._apply_controlword(cw)
        elif index == c.MODES_OF_OPERATION:
            (mode,) = struct.unpack("<b", data)
            if mode not in (c.MODE_NONE, c.MODE_CSP):
                raise SdoAbortedError(SDO_ABORT_VALUE_RANGE)
        elif index == c.CONSUMER_HEARTBEAT:
            self._hb_last = None
            self._hb_lost = False
        if index not in (c.TARGET_POSITION, c.TORQUE_OFFSET, c.CONTROLWORD):
            # configuration may have changed: re-read at the next cycle (a new dict, never
            # cleared in place: the servo loop of another thread may hold the old one)
            self._invalidate_config()

    def _invalidate_config(self) -> None:
        self._cfg_gen += 1
        self._cfg = {}

    def _validate_pdo_write(self, index: int, subindex: int, data: bytes) -> None:
        is_map = index in (0x1600, 0x1601, 0x1A00, 0x1A01)
        if not is_map or subindex > 8:
            return
        (value,) = struct.unpack("<B" if subindex == 0 else "<I", data)
        if subindex == 0:
            total = 0
            for k in range(1, value + 1):
                entry = int(self.get(index, k))
                total += entry & 0xFF
            if total > 64:
                raise SdoAbortedError(SDO_ABORT_PDO_LENGTH)
            return
        if value == 0:
            return
        obj_index, obj_sub, bits = value >> 16, (value >> 8) & 0xFF, value & 0xFF
        try:
            obj = self.node._find_object(obj_index, obj_sub)
        except SdoAbortedError:
            raise SdoAbortedError(SDO_ABORT_NOT_MAPPABLE) from None
        if not obj.pdo_mappable or len(obj) != bits:
            raise SdoAbortedError(SDO_ABORT_NOT_MAPPABLE)
        rpdo = index < 0x1800
        if (rpdo and not obj.writable) or (not rpdo and not obj.readable):
            raise SdoAbortedError(SDO_ABORT_NOT_MAPPABLE)

    # --- CiA 402 ---------------------------------------------------------------------------------
    def statusword(self) -> int:
        return c.statusword_for(
            self.state, remote=True, internal_limit=self._limit_active,
            following_error=self._fe_flag,
            drive_follows=self.state == State.OPERATION_ENABLED,
            voltage=True)

    def _apply_controlword(self, cw: int) -> None:
        old = self.state
        new = c.device_transition(old, cw, self._cw_prev, int(self.get(c.QUICK_STOP_OPTION)))
        self._cw_prev = cw
        if new == old:
            return
        if new == State.QUICK_STOP_ACTIVE:
            self._start_ramp(State.QUICK_STOP_ACTIVE)
            return
        if new == State.OPERATION_ENABLED:
            self._enter_operation()
        if old == State.FAULT:
            self._error_code = 0
            self._fe_flag = False
            self.node.emcy.reset()
        self.state = new
        LOG.info("drive %d: %s -> %s", self.id, old.value, new.value)

    def _enter_operation(self) -> None:
        pos = self.plant.position(self.axis)
        self._target_prev = self._target = pos
        self._target_vel = 0.0
        self._integral = 0.0
        self._tau_offset = 0.0
        self._fe_since = None
        self._last_rpdo_wall = None
        self._ramp = None
        # a bumpless start: the target object follows the actual position until a setpoint comes
        self._store(c.TARGET_POSITION, 0, self.plant.encoder_counts(self.axis))
        self._store(c.TORQUE_OFFSET, 0, 0)

    def _start_ramp(self, state: State, then: State | None = None) -> None:
        """Enter QUICK_STOP_ACTIVE or FAULT_REACTION_ACTIVE: ramp the velocity down."""
        if state == State.QUICK_STOP_ACTIVE:
            option = int(self.get(c.QUICK_STOP_OPTION))
            then = State.QUICK_STOP_ACTIVE if option in (5, 6, 7, 8) else State.SWITCH_ON_DISABLED
        powered = self.state in (State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE,
                                 State.FAULT_REACTION_ACTIVE)
        self.state = state
        if not powered:
            self.state = then or State.FAULT
            self._ramp = None
            return
        decel = max(float(self.get(c.QUICK_STOP_DECELERATION)) / COUNTS_PER_RAD, 1e-3)
        self._ramp = _Ramp(self.plant.t, self._vel_est, self.plant.position(self.axis), decel,
                           then or State.FAULT)
        LOG.info("drive %d: %s (ramp %.1f rad/s^2)", self.id, state.value, decel)

    def fault(self, code: int) -> None:
        """Enter the fault reaction (ramp down, then FAULT) and send an EMCY."""
        with self.lock:
            if c.is_fault(self.state):
                return
            self._error_code = code
            self.stats.emcys.append(code)
            try:
                self.node.emcy.send(code, 0x01)
            except Exception as exc:
                LOG.warning("drive %d: EMCY not sent: %s", self.id, exc)
            LOG.warning("drive %d: fault %s", self.id, c.emcy_name(code))
            self._start_ramp(State.FAULT_REACTION_ACTIVE, State.FAULT)

    def _comm_lost(self, code: int) -> None:
        """The master is gone (heartbeat) or stopped sending setpoints: 0x6007 reaction."""
        option = int(self.get(c.ABORT_CONNECTION_OPTION))
        with self.lock:
            if option == 2:
                self.state = State.SWITCH_ON_DISABLED if self.state not in (
                    State.FAULT, State.FAULT_REACTION_ACTIVE) else self.state
                self._ramp = None
            elif option == 3 and self.state == State.OPERATION_ENABLED:
                self.node.emcy.send(code, 0x10)
                self.stats.emcys.append(code)
                self._start_ramp(State.QUICK_STOP_ACTIVE)
                return
            elif option == 0:
                return
        if option == 1:
            self.fault(code)

    # --- configuration cache ---------------------------------------------------------------------
    def _config(self) -> dict[str, float]:
        cfg = self._cfg
        if not cfg:
            gen = self._cfg_gen
            rated = float(self.get(c.RATED_TORQUE)) / 1000.0
            hb = int(self.get(c.CONSUMER_HEARTBEAT, 1))
            cfg = dict(
                rated=rated,
                kp=float(self.get(c.SERVO_KP)), kd=float(self.get(c.SERVO_KD)),
                ki=float(self.get(c.SERVO_KI)),
                tau_max=min(HARDWARE_TORQUE_LIMIT_NM, float(self.get(c.MAX_TORQUE)) * rated / 1e3),
                fe_window=float(self.get(c.FOLLOWING_ERROR_WINDOW)) / COUNTS_PER_RAD,
                fe_timeout=float(self.get(c.FOLLOWING_ERROR_TIMEOUT)) / 1000.0,
                pmin=float(self.get(c.SOFTWARE_POSITION_LIMIT, 1)) / COUNTS_PER_RAD,
                pmax=float(self.get(c.SOFTWARE_POSITION_LIMIT, 2)) / COUNTS_PER_RAD,
                mode=float(self.get(c.MODES_OF_OPERATION)),
                cycle=float(self.get(c.COMM_CYCLE_PERIOD)) * 1e-6,
                hb_consumer=float(hb),  # 0x1016 sub 1: producer id << 16 | time ms
            )
            if gen == self._cfg_gen:
                self._cfg = cfg
        return cfg

    # --- PDO -------------------------------------------------------------------------------------
    def _parse_pdos(self) -> None:
        def parse(comm: int, mapping: int) -> _Pdo:
            cob = int(self.get(comm, 1))
            tt = int(self.get(comm, 2))
            try:
                timer = int(self.get(comm, 5))
            except SdoAbortedError:
                timer = 0
            n = int(self.get(mapping, 0))
            entries = []
            for k in range(1, n + 1):
                e = int(self.get(mapping, k))
                if e:
                    entries.append((e >> 16, (e >> 8) & 0xFF, e & 0xFF))
            return _Pdo(cob & 0x7FF, not cob & 0x80000000, tt, timer, entries)

        self._rpdos = [parse(0x1400 + k, 0x1600 + k) for k in range(2)]
        self._tpdos = [parse(0x1800 + k, 0x1A00 + k) for k in range(2)]
        net = self.node.network
        for cob in self._subscribed:
            net.unsubscribe(cob, self._on_rpdo)
        self._subscribed = []
        for p in self._rpdos:
            if p.valid and p.entries:
                net.subscribe(p.cob_id, self._on_rpdo)
                self._subscribed.append(p.cob_id)
        self._pdo_dirty = False

    def _on_rpdo(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if self.node.nmt.state != "OPERATIONAL":
            return
        pdo = next((p for p in self._rpdos if p.cob_id == can_id and p.valid), None)
        if pdo is None:
            return
        if len(data) != pdo.size:
            # CiA 301: PDO not processed due to length error
            self.stats.bad_rpdos += 1
            self.node.emcy.send(EMCY_PDO_LENGTH, 0x10)
            return
        offset = 0
        with self.lock:
            for index, sub, bits in pdo.entries:
                n = bits // 8
                try:
                    self.node.set_data(index, sub, bytes(data[offset:offset + n]))
                except SdoAbortedError as exc:
                    LOG.warning("drive %d: RPDO object 0x%04X refused: %s", self.id, index, exc)
                offset += n
            self.stats.rpdos += 1
            self._last_rpdo_wall = time.monotonic()

    def tpdo_frames(self) -> list[tuple[int, bytes]]:
        """Sample the synchronous TPDOs due at this SYNC."""
        frames = []
        for p in self._tpdos:
            if not (p.valid and p.entries) or p.trans_type > 240:
                continue
            every = max(1, p.trans_type)
            if self._sync_counter % every:
                continue
            payload = b"".join(self.node.get_data(i, s) for i, s, _b in p.entries)
            frames.append((p.cob_id, payload))
        return frames

    # --- cyclic behaviour (called by SimulatedDriveSet) ------------------------------------------
    def begin_cycle(self, period: float, new_setpoint: bool) -> None:
        """At SYNC (new_setpoint) or a free-running cycle: latch the target for this cycle."""
        if self._pdo_dirty:
            self._parse_pdos()
        cfg = self._config()
        if new_setpoint:
            self._sync_counter += 1
            self.stats.syncs += 1
        self._cycle_t0 = self.plant.t
        self._cycle_T = period
        self._target_prev = self._target
        if self.state == State.OPERATION_ENABLED and cfg["mode"] == c.MODE_CSP and new_setpoint:
            target = float(self.get(c.TARGET_POSITION)) / COUNTS_PER_RAD
            clamped = min(max(target, cfg["pmin"]), cfg["pmax"])
            self._limit_active = clamped != target
            self._target = clamped
            self._tau_offset = float(self.get(c.TORQUE_OFFSET)) * cfg["rated"] / 1000.0
        elif self.state != State.OPERATION_ENABLED:
            self._target = self._target_prev = self.plant.position(self.axis)
            self._tau_offset = 0.0
        self._target_vel = (self._target - self._target_prev) / period

    def torque(self, t: float, dt: float) -> float:
        """Servo loop, one plant sub-step: returns the motor torque (Nm)."""
        cfg = self._cfg or self._config()
        pos = self.plant.encoder_counts(self.axis) / COUNTS_PER_RAD
        pos_prev = self._pos_prev
        if pos_prev is None:
            pos_prev = pos
        raw_vel = (pos - pos_prev) / dt
        self._pos_prev = pos
        alpha = min(1.0, dt * 2 * math.pi * 1000.0)  # 1 kHz velocity filter
        vel = self._vel_est = self._vel_est + alpha * (raw_vel - self._vel_est)
        state = self.state
        tau = 0.0
        if state == State.OPERATION_ENABLED:
            s = (t - self._cycle_t0) / self._cycle_T
            s = 0.0 if s < 0.0 else (1.0 if s > 1.0 else s)
            tp = self._target_prev
            err = tp + (self._target - tp) * s - pos
            integral = self._integral + err * dt
            ki = cfg["ki"]
            if ki > 0:
                lim = cfg["tau_max"] / ki
                integral = min(max(integral, -lim), lim)
            self._integral = integral
            tau = (cfg["kp"] * err + cfg["kd"] * (self._target_vel - vel)
                   + ki * integral + self._tau_offset)
            aerr = abs(err)
            if aerr <= cfg["fe_window"] and self._fe_since is None and not self._fe_flag:
                pass  # within the window, nothing to reset (the common case)
            else:
                self._check_following_error(aerr, t, cfg)
        elif state in _RAMPING and self._ramp:
            r = self._ramp
            v_ref = math.copysign(max(abs(r.v0) - r.decel * (t - r.t0), 0.0), r.v0)
            r.p_ref += v_ref * dt
            tau = cfg["kp"] * (r.p_ref - pos) + cfg["kd"] * (v_ref - vel)
            if (v_ref == 0.0 and abs(vel) < 0.02) or t - r.t0 > 2.0 + abs(r.v0) / r.decel:
                self._ramp_done(r)
        lim = cfg["tau_max"]
        if tau > lim or tau < -lim:
            tau = math.copysign(lim, tau)
            self._limit_active = True
        self._tau_cmd = tau if state in _POWERED else 0.0
        return self._tau_cmd

    def _ramp_done(self, ramp: _Ramp) -> None:
        with self.lock:
            if ramp.then == State.QUICK_STOP_ACTIVE:
                # option 5-8: stay in QUICK_STOP_ACTIVE, holding the final position
                ramp.v0 = 0.0
                return
            self._ramp = None
            self.state = ramp.then
            LOG.info("drive %d: ramp done -> %s", self.id, ramp.then.value)

    def _check_following_error(self, err: float, t: float, cfg: dict[str, float]) -> None:
        if err <= cfg["fe_window"]:
            self._fe_since = None
            self._fe_flag = False
            return
        if self._fe_since is None:
            self._fe_since = t
        if t - self._fe_since >= cfg["fe_timeout"]:
            self._fe_flag = True
            self.fault(c.EMCY_FOLLOWING_ERROR)

    def check_deadlines(self, now: float) -> None:
        """Heartbeat consumer and RPDO deadline monitoring (wall clock, from the watchdog).

        An expiry must be seen on two consecutive watchdog ticks: frames that are queued but not
        yet processed (this process was descheduled) get one tick to arrive.
        """
        hb = int(self._config()["hb_consumer"])
        hb_time = (hb & 0xFFFF) / 1000.0
        hb_late = (hb_time > 0 and self._hb_last is not None and not self._hb_lost
                   and now - self._hb_last > hb_time)
        if hb_late and self._suspect_hb:
            self._hb_lost = True
            LOG.warning("drive %d: heartbeat of node %d lost", self.id, (hb >> 16) & 0x7F)
            self._comm_lost(c.EMCY_HEARTBEAT)
        self._suspect_hb = hb_late
        rpdo_late = False
        if self.state == State.OPERATION_ENABLED and self._rpdos and self._last_rpdo_wall:
            timer = self._rpdos[0].event_timer_ms / 1000.0
            rpdo_late = timer > 0 and now - self._last_rpdo_wall > timer
            if rpdo_late and self._suspect_rpdo:
                self._last_rpdo_wall = None
                rpdo_late = False
                self._comm_lost(c.EMCY_RPDO_TIMEOUT)
        self._suspect_rpdo = rpdo_late

    def heartbeat_producer_id(self) -> int | None:
        hb = int(self._config()["hb_consumer"])
        return (hb >> 16) & 0x7F if hb & 0xFFFF else None

    def on_heartbeat(self, now: float) -> None:
        self._hb_last = now
        self._hb_lost = False

    def boot(self) -> None:
        """Power-on: boot-up message, PRE-OPERATIONAL, CiA 402 -> SWITCH_ON_DISABLED."""
        self.node.nmt.send_command(0)  # INITIALISING: sends the boot-up message
        self.node.nmt.state = "PRE-OPERATIONAL"
        self.state = State.SWITCH_ON_DISABLED


RPDO_COMM = c.RPDO_COMM
_RAMPING = (State.QUICK_STOP_ACTIVE, State.FAULT_REACTION_ACTIVE)
_POWERED = (State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE, State.FAULT_REACTION_ACTIVE)


class SimulatedDriveSet:
    """The simulated drives of one CAN bus, stepping the shared plant at SYNC (module docstring).

    ``bus`` is any python-can bus (normally ``can.Bus(interface="virtual", channel=...)``).
    ``free_run``: keep the plant running in wall-clock time while no SYNC arrives.

    Frames are handled by a python-can notifier thread, or with ``pumped=True`` by
    :meth:`pump`, which the drive master calls right after each SYNC (``DriveMaster(pace=)``,
    as sim_rig does) and the watchdog every ``WATCHDOG_PERIOD``. Pumped, the drives handle a
    cycle's RPDOs and SYNC in the master's thread in one go, in bus order, instead of a thread of
    their own waking for every frame: in one Python process every wake-up waits for the GIL, and
    those waits (p99 4-8 ms per SYNC on the loaded 2-core machine) made the simulated drives fall
    behind the master.
    """

    WATCHDOG_PERIOD = 0.002
    # no SYNC for this long = the master is gone: the plant runs on in wall-clock time. Not
    # shorter: the Python SYNC producer stalls for 20-220 ms on a loaded machine, and
    # free-running through a stall held the targets mid-motion (a velocity dip, a jerk of 3 G);
    # longer than the master's catch-up bound in a profile (sim_rig, 0.5 s), which then runs the
    # stalled cycles itself
    FREE_RUN_AFTER = 0.6

    def __init__(self, plant: Plant, bus: can.BusABC, node_ids: tuple[int, ...] = (1, 2),
                 eds: str | Path | None = None, free_run: bool = True,
                 pumped: bool = False) -> None:
        self.plant = plant
        self.pumped = pumped
        self._pump_lock = threading.Lock()
        self.network = canopen.Network(bus)
        self.network.NOTIFIER_CYCLE = 0.1  # quick shutdown
        self._listener = canopen.network.MessageListener(self.network)  # pumped mode
        self.drives: list[SimulatedDrive] = []
        self.free_run = free_run
        self._lock = threading.RLock()
        self._last_sync_wall: float | None = None
        self._last_step_wall = time.monotonic()
        self._stop = threading.Event()
        self._hooks: list[Callable[[], None]] = []
        self._syncs_done = 0  # SYNC frames handled
        for axis, nid in enumerate(node_ids):
            drive = SimulatedDrive(nid, axis, plant, eds)
            self.network.add_node(drive.node)
            self.drives.append(drive)
        self.network.subscribe(0x80, self._on_sync)
        self.network.subscribe(0, self._on_nmt)
        for cob in range(0x701, 0x780):
            self.network.subscribe(cob, self._on_heartbeat)
        self._watchdog = threading.Thread(target=self._watch, name="sim-drive-watchdog",
                                          daemon=True)

    def start(self) -> SimulatedDriveSet:
        """Connect to the bus, boot the drives, start the watchdog."""
        if not self.pumped:
            self.network.connect()  # a notifier thread feeds the network
        for d in self.drives:
            d.boot()
        self._last_step_wall = time.monotonic()
        self._watchdog.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._watchdog.is_alive():
            self._watchdog.join(timeout=2.0)
        for d in self.drives:
            d.node.nmt.stop_heartbeat()
        self.network.disconnect()

    def add_cycle_hook(self, fn: Callable[[], None]) -> None:
        """Call ``fn()`` after every plant cycle (SYNC-driven or free-running)."""
        self._hooks.append(fn)

    # --- bus callbacks ---------------------------------------------------------------------------
    def _on_nmt(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if len(data) != 2:
            return
        cmd, target = data[0], data[1]
        for d in self.drives:
            if target not in (0, d.id):
                continue
            if cmd in (129, 130):  # reset node / reset communication
                with d.lock:
                    d.node.nmt.stop_heartbeat()
                    if cmd == 129:
                        d.node.data_store.clear()
                        d._invalidate_config()
                        d._ramp = None
                        d._error_code = 0
                    d._pdo_dirty = True
                    d._hb_last = None
                    d.boot()
            elif cmd == 1:
                with d.lock:
                    d._parse_pdos()  # RPDOs are received from the first frame on
            elif cmd == 2 and d.state == State.OPERATION_ENABLED:
                d._comm_lost(c.EMCY_GENERIC)  # stopped by NMT while powered

    def _on_heartbeat(self, can_id: int, data: bytearray, timestamp: float) -> None:
        now = time.monotonic()
        producer = can_id - 0x700
        for d in self.drives:
            if d.heartbeat_producer_id() == producer and len(data) == 1:
                d.on_heartbeat(now)

    @property
    def syncs_done(self) -> int:
        """SYNC frames handled so far (the plant stepped, the TPDOs sent)."""
        return self._syncs_done

    MAX_PUMP_FRAMES = 4096  # per call: bounded work (a second of the bus at 1 kHz SYNC)

    def pump(self) -> int:
        """Pumped mode: handle every frame waiting on the bus, in order; the number handled.
        Callable from any thread (one at a time). Each frame goes through canopen's own
        ``MessageListener``, as the notifier would pass it (error and remote frames skipped, a
        callback that raises logged without stopping the rest)."""
        bus = self.network.bus
        if not self.pumped or bus is None:
            return 0
        n = 0
        with self._pump_lock:
            while n < self.MAX_PUMP_FRAMES:
                msg = bus.recv(0.0)
                if msg is None:
                    break
                n += 1
                self._listener.on_message_received(msg)
        return n

    def _on_sync(self, can_id: int, data: bytearray, timestamp: float) -> None:
        try:
            self._handle_sync(timestamp)
        finally:
            self._syncs_done += 1

    def _handle_sync(self, timestamp: float) -> None:
        now = time.monotonic()
        active = [d for d in self.drives if d.node.nmt.state == "OPERATIONAL"]
        if not active:
            return
        period = next((d._config()["cycle"] for d in active if d._config()["cycle"] > 0), 1e-3)
        # the SYNC's send time (the frame's wall-clock stamp, as monotonic time): the cycle
        # physically starts then, even when this thread handles the frame late
        sent = now
        if timestamp > 0:
            sent = min(now, timestamp - (time.time() - now))
        with self._lock:
            self._last_sync_wall = now
            self._run_cycle(period, new_setpoint=True, send_tpdos=True, host_time=sent)
            self._last_step_wall = now

    def _run_cycle(self, period: float, new_setpoint: bool, send_tpdos: bool,
                   host_time: float | None = None) -> None:
        drives = self.drives
        frames: list[tuple[int, bytes]] = []
        for d in drives:
            with d.lock:
                if send_tpdos and d.node.nmt.state == "OPERATIONAL":
                    # synchronous TPDOs sample the state at the SYNC
                    d.begin_cycle(period, new_setpoint)
                    frames.extend(d.tpdo_frames())
                else:
                    d.begin_cycle(period, new_setpoint)
        for cob, payload in frames:
            try:
                self.network.send_message(cob, payload)
                for d in drives:
                    if cob in (p.cob_id for p in d._tpdos):
                        d.stats.tpdos += 1
            except Exception as exc:
                LOG.warning("TPDO 0x%X not sent: %s", cob, exc)
        by_axis = {d.axis: d for d in drives}
        dt = self.plant.substep
        d0, d1 = by_axis.get(0), by_axis.get(1)

        def torques(t: float) -> tuple[float, float]:
            return (d0.torque(t, dt) if d0 else 0.0, d1.torque(t, dt) if d1 else 0.0)

        self.plant.step(torques, period, host_time)
        for fn in self._hooks:
            fn()

    def _watch(self) -> None:
        while not self._stop.wait(self.WATCHDOG_PERIOD):
            self.pump()  # pumped mode: frames while the master is not cycling (SDO, NMT)
            now = time.monotonic()
            for d in self.drives:
                try:
                    d.check_deadlines(now)
                except Exception as exc:
                    LOG.error("drive %d deadline check: %s", d.id, exc)
            if not self.free_run:
                continue
            with self._lock:
                last_sync = self._last_sync_wall
                if last_sync is not None and now - last_sync < self.FREE_RUN_AFTER:
                    continue
                behind = min(now - self._last_step_wall, 0.05)
                steps = int(behind / 1e-3)
                for k in range(steps):
                    self._run_cycle(1e-3, new_setpoint=False, send_tpdos=False,
                                    host_time=self._last_step_wall + k * 1e-3)
                self._last_step_wall += steps * 1e-3
                if now - self._last_step_wall > 0.05:
                    self._last_step_wall = now

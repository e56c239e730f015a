"""The protocol side of a simulated CiA 402 drive: a real CANopen device on the bus.

:class:`SimulatedDrive` is a ``canopen.LocalNode`` built from the installed EDS
(``config/etel_cia402.eds``) that speaks the protocol itself, as a real drive would: object
dictionary with live objects and validated writes (its configuration: :mod:`.drive_config`);
SDO server with aborts for unknown or read-only objects and wrong sizes; PDOs as configured
over SDO (:mod:`.drive_pdo`); the CiA 402 state machine (:mod:`superb_drivers.drive.cia402`)
driven by the controlword (SDO or RPDO), quick stop (0x605A option 2 or 6, ramp 0x6085), fault
reaction, fault reset; EMCY on faults (heartbeat loss 0x8130, RPDO deadline 0x8250, following
error 0x8611 with 0x6065/0x6066); loss of the master (:mod:`.drive_watch`: heartbeat consumer
0x1016, RPDO event timer 0x1400 sub 5; reaction 0x6007: 1 fault, 2 disable voltage, 3 quick
stop); NMT: boot-up, pre-operational -> operational, reset node / communication, heartbeat
producer 0x1017. The servo physics is :mod:`.servo`; the bus of several drives stepping the
plant is :mod:`.drive` (``SimulatedDriveSet``).
"""

from __future__ import annotations

import logging
import struct
import threading
from pathlib import Path

import canopen
from canopen import objectdictionary
from canopen.sdo import SdoAbortedError

from superb_drivers.drive import cia402 as c
from superb_drivers.drive.cia402 import State
from superb_drivers.drive.eds import default_eds_path
from superb_drivers.drive.units import COUNTS_PER_RAD
from superb_drivers.sim.drive_config import read_config
from superb_drivers.sim.drive_live import cyclic_layouts, live_objects
from superb_drivers.sim.drive_pdo import PDO_OBJECTS_END, DevicePdos
from superb_drivers.sim.drive_stats import DriveStats
from superb_drivers.sim.drive_watch import CommWatch
from superb_drivers.sim.plant import Plant
from superb_drivers.sim.servo import CspServo, ServoMode

LOG = logging.getLogger(__name__)

SDO_ABORT_VALUE_RANGE = 0x06090030
NMT_START, NMT_STOP, NMT_RESET_NODE, NMT_RESET_COMMUNICATION = 1, 2, 129, 130
_RAMPING = (State.QUICK_STOP_ACTIVE, State.FAULT_REACTION_ACTIVE)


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
        self.servo = CspServo()
        self._live = live_objects(self)
        self._layouts = cyclic_layouts(self.node, (c.TARGET_POSITION, c.TORQUE_OFFSET))
        self.pdos = DevicePdos(self.node, self.get, self.stats, self.lock, self._live,
                               {c.CONTROLWORD: self._apply_controlword,
                                c.TARGET_POSITION: None, c.TORQUE_OFFSET: None})
        self._cw_prev = 0
        self._ramp_then = State.FAULT  # the state the running stop ramp ends in
        self._fe_since: float | None = None
        self._fe_flag = False
        self.watch = CommWatch()
        self._error_code = 0
        self._cfg: dict[str, float] = {}
        self._cfg_gen = 0  # bumped by every invalidation (a build racing with one is dropped)
        self.tpdos_muted = False  # fault injection: no TPDOs (a silently failed PDO set-up)
        self.powered = True  # False between power_off and power_on: silent on the bus
        if rated_torque_nm is not None:
            self.node.data_store.setdefault(c.RATED_TORQUE, {})[0] = struct.pack(
                "<I", int(rated_torque_nm * 1000))
        self.node.add_read_callback(self._on_read)
        self.node.add_write_callback(self._on_write)

    # --- OD access -------------------------------------------------------------------------------
    def get(self, index: int, subindex: int = 0) -> int | float:
        obj = self.node._find_object(index, subindex)
        return obj.decode_raw(self.node.get_data(index, subindex))

    def _stored(self, index: int) -> float:
        """A cyclic object's stored value (subindex 0, written by RPDO or SDO), unpacked from
        the data store with its type's struct, not through the dictionary; else its default."""
        try:
            return float(self._layouts[index].unpack(self.node.data_store[index][0])[0])
        except (KeyError, struct.error):
            return float(self.get(index))

    def _store(self, index: int, subindex: int, value: int | float) -> None:
        obj = self.node._find_object(index, subindex)
        self.node.data_store.setdefault(index, {})[subindex] = obj.encode_raw(value)

    def _on_read(self, index: int, subindex: int, od: objectdictionary.ODVariable
                 ) -> int | None:
        """Live objects, computed from the device state."""
        live = self._live.get(index)
        return None if live is None else live()

    def _on_write(self, index: int, subindex: int, od: objectdictionary.ODVariable,
                  data: bytes) -> None:
        """Validate writes (abort = raise SdoAbortedError) and react to commands."""
        if c.RPDO_COMM <= index < PDO_OBJECTS_END:
            self.pdos.validate_write(index, subindex, data)
            self.pdos.dirty = True
        if index == c.CONTROLWORD:
            (cw,) = struct.unpack("<H", data)
            with self.lock:
                self._apply_controlword(cw)
        elif index == c.MODES_OF_OPERATION:
            (mode,) = struct.unpack("<b", data)
            if mode not in (c.MODE_NONE, c.MODE_CSP):
                raise SdoAbortedError(SDO_ABORT_VALUE_RANGE)
        elif index == c.CONSUMER_HEARTBEAT:
            self.watch.reset_heartbeat()
        if index not in (c.TARGET_POSITION, c.TORQUE_OFFSET, c.CONTROLWORD):
            # configuration may have changed: re-read at the next cycle (a new dict, never
            # cleared in place: the servo loop of another thread may hold the old one)
            self._invalidate_config()

    def _invalidate_config(self) -> None:
        self._cfg_gen += 1
        self._cfg = {}

    # --- CiA 402 ---------------------------------------------------------------------------------
    def statusword(self) -> int:
        return c.statusword_for(
            self.state, remote=True, internal_limit=self.servo.limit_active,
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
        self.servo.hold(self.plant.position(self.axis))
        self._fe_since = None
        self.pdos.last_rpdo = None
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
            self.servo.ramp = None
            return
        decel = max(float(self.get(c.QUICK_STOP_DECELERATION)) / COUNTS_PER_RAD, 1e-3)
        self.servo.start_ramp(self.plant.t, self.plant.position(self.axis), decel)
        self._ramp_then = then or State.FAULT
        LOG.info("drive %d: %s (ramp %.1f rad/s^2)", self.id, state.value, decel)

    def _ramp_done(self) -> None:
        with self.lock:
            ramp = self.servo.ramp
            if ramp is None:
                return
            if self._ramp_then == State.QUICK_STOP_ACTIVE:
                # option 5-8: stay in QUICK_STOP_ACTIVE, holding the final position
                ramp.v0 = 0.0
                return
            self.servo.ramp = None
            self.state = self._ramp_then
            LOG.info("drive %d: ramp done -> %s", self.id, self._ramp_then.value)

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
                self.servo.ramp = None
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
            cfg = read_config(self.get)
            if gen == self._cfg_gen:
                self._cfg = cfg
        return cfg

    def cycle_period(self) -> float:
        """Communication cycle period 0x1006 (s; 0 when not set)."""
        return self._config()["cycle"]

    # --- cyclic behaviour (called by SimulatedDriveSet) ------------------------------------------
    def tpdo_frames(self) -> list[tuple[int, bytes]]:
        """Sample the synchronous TPDOs due at the SYNC being handled, before
        :meth:`begin_cycle` counts it (none while ``tpdos_muted``): packed from the live values
        in one call per PDO (:mod:`.drive_pdo`), so the SYNC is answered at once, as a drive's
        hardware does (sampling them ahead of the SYNC, to spare the object dictionary's 0.1 ms a
        drive, cost more than the packing once that had gone)."""
        frames = self.pdos.tpdo_frames(self.pdos.sync_counter + 1)
        return [] if self.tpdos_muted else frames

    def begin_cycle(self, period: float, new_setpoint: bool) -> None:
        """At SYNC (new_setpoint) or a free-running cycle: latch the target for this cycle."""
        if self.pdos.dirty and self.powered:  # (powered off: no network to subscribe on)
            self.pdos.parse()
        cfg = self._config()
        if new_setpoint:
            self.pdos.sync_counter += 1
            self.stats.syncs += 1
        target, offset = None, 0.0
        if self.state == State.OPERATION_ENABLED and cfg["mode"] == c.MODE_CSP and new_setpoint:
            target = self._stored(c.TARGET_POSITION) / COUNTS_PER_RAD
            offset = self._stored(c.TORQUE_OFFSET) * cfg["rated"] / 1000.0
        elif self.state != State.OPERATION_ENABLED:
            self.servo.follow(self.plant.position(self.axis))
        self.servo.begin_cycle(self.plant.t, period, target, offset, cfg["pmin"], cfg["pmax"])

    def torque(self, t: float, dt: float) -> float:
        """Servo loop, one plant sub-step: returns the motor torque (Nm)."""
        if not self.powered:
            return 0.0
        cfg = self._cfg or self._config()
        state = self.state
        servo = self.servo
        if state == State.OPERATION_ENABLED:
            mode = ServoMode.TRACKING
        elif state in _RAMPING and servo.ramp is not None:
            mode = ServoMode.RAMPING
        else:
            mode = ServoMode.OFF
        tau = servo.torque(t, dt, self.plant.encoder_counts(self.axis) / COUNTS_PER_RAD, mode,
                           cfg)
        if mode is ServoMode.TRACKING:
            aerr = abs(servo.error)
            if not (aerr <= cfg["fe_window"] and self._fe_since is None and not self._fe_flag):
                self._check_following_error(aerr, t, cfg)
        elif mode is ServoMode.RAMPING and servo.ramp_at_rest:
            self._ramp_done()
        return tau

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

    # --- NMT, heartbeat consumer, RPDO deadline --------------------------------------------------
    def check_deadlines(self, now: float) -> None:
        """Heartbeat consumer and RPDO deadline monitoring (:mod:`.drive_watch`), at ``now``."""
        if not self.powered:
            return
        hb = int(self._config()["hb_consumer"])
        if self.watch.heartbeat_lost(now, hb):  # (the drives' clock: the drive set's)
            LOG.warning("drive %d: heartbeat of node %d lost, the last %.3f s before", self.id,
                        (hb >> 16) & 0x7F, now - (self.watch.hb_last or now))
            self._comm_lost(c.EMCY_HEARTBEAT)
        pdos = self.pdos
        watched = self.state == State.OPERATION_ENABLED and pdos.rpdos and pdos.last_rpdo
        timer = pdos.rpdos[0].event_timer_ms / 1000.0 if watched else 0.0
        if self.watch.rpdo_lost(now, pdos.last_rpdo if watched else None, timer):
            pdos.last_rpdo = None
            self._comm_lost(c.EMCY_RPDO_TIMEOUT)

    def heartbeat_producer_id(self) -> int | None:
        hb = int(self._config()["hb_consumer"])
        return (hb >> 16) & 0x7F if hb & 0xFFFF else None

    def on_heartbeat(self, now: float) -> None:
        self.watch.on_heartbeat(now)

    def on_nmt_command(self, command: int) -> None:
        """An NMT command addressed to this drive (or to all)."""
        if command in (NMT_RESET_NODE, NMT_RESET_COMMUNICATION):
            with self.lock:
                self.node.nmt.stop_heartbeat()
                if command == NMT_RESET_NODE:  # power-on defaults
                    self.node.data_store.clear()
                    self._invalidate_config()
                    self.servo.ramp = None
                    self._error_code = 0
                self.pdos.dirty = True
                self.watch.hb_last = None
                self.boot()
        elif command == NMT_START:
            with self.lock:
                self.pdos.parse()  # RPDOs are received from the first frame on
        elif command == NMT_STOP and self.state == State.OPERATION_ENABLED:
            self._comm_lost(c.EMCY_GENERIC)  # stopped by NMT while powered

    def reboot(self) -> None:
        """The drive resets on its own (a power glitch, its watchdog), as after an NMT reset
        node: boot-up message, power-on defaults (its configuration is lost), PRE-OPERATIONAL."""
        self.node.nmt.send_command(NMT_RESET_NODE)  # canopen's slave: state 0, boot-up sent
        self.on_nmt_command(NMT_RESET_NODE)

    def power_off(self) -> None:
        """The drive loses its power (an E-stop's contactor, its supply switched off): no
        heartbeat, no SDO or NMT answers, no TPDOs, no torque, until :meth:`power_on`."""
        with self.lock:
            self.powered = False
            self.node.nmt.stop_heartbeat()
            net = self.node.network
            net.unsubscribe(self.node.sdo.rx_cobid, self.node.sdo.on_request)  # SDO unanswered
            self.servo.ramp = None
            self.state = State.NOT_READY_TO_SWITCH_ON

    def power_on(self) -> None:
        """Power back: the power-on configuration (the object dictionary's defaults: PDO
        mapping, heartbeats, limits all lost), boot-up message, PRE-OPERATIONAL."""
        with self.lock:
            self.node.data_store.clear()
            self._invalidate_config()
            self._error_code = 0
            self._fe_since, self._fe_flag = None, False
            self.pdos.dirty = True
            self.watch.reset_heartbeat()
            self.node.network.subscribe(self.node.sdo.rx_cobid, self.node.sdo.on_request)
            self.powered = True
            self.node.nmt.send_command(NMT_RESET_NODE)  # INITIALISING: one boot-up message
            self.node.nmt.state = "PRE-OPERATIONAL"
            self.state = State.SWITCH_ON_DISABLED

    def boot(self) -> None:
        """Power-on: boot-up message, PRE-OPERATIONAL, CiA 402 -> SWITCH_ON_DISABLED."""
        self.node.nmt.send_command(0)  # INITIALISING: sends the boot-up message
        self.node.nmt.state = "PRE-OPERATIONAL"
        self.state = State.SWITCH_ON_DISABLED

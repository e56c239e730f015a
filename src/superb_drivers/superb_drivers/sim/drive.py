"""Simulated CiA 402 servo drives: real CANopen devices on a python-can bus, acting on the plant.

:class:`SimulatedDriveSet` hosts the drives of one bus on one ``canopen.Network`` and owns the
stepping of the shared :class:`~superb_drivers.sim.plant.Plant`: at every SYNC it steps the plant
by one communication cycle period (0x1006), in lock-step with the master. When SYNC stops
(master gone), a watchdog thread keeps the plant running in wall-clock time so that the drives'
reactions (quick stop, fault reaction) actually happen.

Each drive is a :class:`~superb_drivers.sim.drive_protocol.SimulatedDrive`, split by concern:

- :mod:`.drive_protocol`: the CANopen device (object dictionary, SDO, NMT and heartbeat, EMCY,
  the CiA 402 state machine, supervision of the master);
- :mod:`.drive_pdo`: its PDOs (configuration over SDO, RPDO reception, TPDOs at SYNC);
- :mod:`.servo`: the servo physics (cyclic synchronous position: the target position 0x607A
  interpolated linearly over the SYNC period, a PID position loop (gains 0x2000-0x2002, SI) plus
  the torque offset 0x60B2 at the plant sub-step (10 kHz), torque limited by 0x6072, stop ramps).
"""

from __future__ import annotations

import functools
import logging
import threading
import time
from collections.abc import Callable
from pathlib import Path

import can
import canopen

from superb_drivers.drive.bus_timing import DEFAULT_BITRATE, frame_bits, frame_time
from superb_drivers.drive.eds import default_eds_path
from superb_drivers.sim.drive_config import HARDWARE_TORQUE_LIMIT_NM
from superb_drivers.sim.drive_protocol import SimulatedDrive
from superb_drivers.sim.drive_stats import DriveStats
from superb_drivers.sim.plant import Plant
from superb_drivers.sim.substeps import step_drives

__all__ = ["HARDWARE_TORQUE_LIMIT_NM", "DriveStats", "SimulatedDrive", "SimulatedDriveSet",
           "default_eds_path"]

LOG = logging.getLogger(__name__)


@functools.lru_cache(maxsize=1024)
def _frame_time(cob: int, payload: bytes, bitrate: float) -> float:
    """Seconds a frame takes on the wire (cached: at rest the drives send the same frames)."""
    return frame_time(frame_bits(cob, payload), bitrate)


class SimulatedDriveSet:
    """The simulated drives of one CAN bus, stepping the shared plant at SYNC (module docstring).

    ``bus`` is any python-can bus (normally ``can.Bus(interface="virtual", channel=...)``).
    ``free_run``: keep the plant running in wall-clock time while no SYNC arrives.

    Frames are handled by a python-can notifier thread, or with ``pumped=True`` by
    :meth:`pump`, which the drive master calls right after each SYNC (``DriveMaster(pace=)``,
    as sim_rig does) and the watchdog every ``WATCHDOG_PERIOD``. Pumped, the drives handle a
    cycle's RPDOs and SYNC in the master's thread in one go, in bus order, instead of a thread of
    their own waking for every frame (in one Python process every wake-up waits for the GIL:
    docs/drives.md, "Simulated time").
    """

    WATCHDOG_PERIOD = 0.002
    TPDO_LATENCY = 5e-5  # s from a SYNC to the drives' TPDOs (a drive's hardware)
    # s without SYNC = the master is gone: the plant runs on in wall-clock time. Longer than
    # the master's catch-up bound in a profile (sim_rig, 0.5 s), which runs the cycles of a
    # stall itself (free-running through one would hold the targets mid-motion)
    FREE_RUN_AFTER = 0.6

    def __init__(self, plant: Plant, bus: can.BusABC, node_ids: tuple[int, ...] = (1, 2),
                 eds: str | Path | None = None, free_run: bool = True,
                 pumped: bool = False, stamp_tpdos: bool = False,
                 bitrate: float = DEFAULT_BITRATE, clock: str = "sync") -> None:
        """``clock``: what the drives' watch over the master runs on (:meth:`now`): "sync" for a
        master lock-stepped with them, "wall" (a real drive's own clock) for a master on the
        wall clock that is itself under test (the commissioning check).

        ``stamp_tpdos``: send each TPDO stamped with the time it would have been received
        from a drive's hardware (a bus that carries the sender's stamp: ``drive.peer_bus``),
        not when this process got round to it: the end of the SYNC frame, ``TPDO_LATENCY``,
        then the TPDOs of all drives one after another in arbitration order, each stamped
        with the end of its frame at ``bitrate`` bit/s (``drive.bus_timing``)."""
        if clock not in ("sync", "wall"):
            raise ValueError(f"clock must be 'sync' or 'wall', not {clock!r}")
        self.wall_clock = clock == "wall"
        self.plant = plant
        self.stamp_tpdos = stamp_tpdos
        self.bitrate = bitrate
        self._sync_time = _frame_time(0x80, b"", bitrate)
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
        self._time = 0.0  # s, the drives' clock (:meth:`now`)
        self._tick_wall = time.monotonic()  # wall time the drives' clock was last advanced
        self._sync_time_base = 0.0  # SYNC stamp - plant time, for _follow_sync_time
        for axis, nid in enumerate(node_ids):
            drive = SimulatedDrive(nid, axis, plant, eds)
            drive.pdos.clock = self.now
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

    def power_cycle(self, k: int, off_time: float = 0.5) -> None:
        """Drive ``k`` (0-based) loses its power for ``off_time`` s, then boots with its
        power-on configuration (see :meth:`SimulatedDrive.power_off`); returns at once."""
        drive = self.drives[k]
        drive.power_off()
        LOG.warning("simulated drive %d powered off for %.2f s", drive.id, off_time)
        timer = threading.Timer(off_time, drive.power_on)
        timer.daemon = True
        timer.start()

    def now(self) -> float:
        """The drives' clock (s), which their watch over the master (heartbeat consumer, RPDO
        deadline) reads. ``clock="sync"``: one communication period per SYNC, so a master that
        is late (its host starved, or lock-stepped with a slower simulation) is not taken for a
        lost one; after ``FREE_RUN_AFTER`` s without SYNC (the master gone) the wall clock, so
        the drives then see their master lost as a real drive would. ``"wall"``: the wall
        clock throughout."""
        return self._time

    def add_cycle_hook(self, fn: Callable[[], None]) -> None:
        """Call ``fn()`` after every plant cycle (SYNC-driven or free-running)."""
        self._hooks.append(fn)

    # --- bus callbacks ---------------------------------------------------------------------------
    def _on_nmt(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if len(data) != 2:
            return
        cmd, target = data[0], data[1]
        for d in self.drives:
            if target in (0, d.id) and d.powered:
                d.on_nmt_command(cmd)

    def _on_heartbeat(self, can_id: int, data: bytearray, timestamp: float) -> None:
        now = self._time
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
        active = [d for d in self.drives if d.powered and d.node.nmt.state == "OPERATIONAL"]
        if not active:
            return
        period = next((d.cycle_period() for d in active if d.cycle_period() > 0), 1e-3)
        # the SYNC's send time (the frame's wall-clock stamp, as monotonic time): the cycle
        # physically starts then, even when this thread handles the frame late
        sent = now
        if timestamp > 0:
            sent = min(now, timestamp - (time.time() - now))
        with self._lock:
            self._last_sync_wall = now
            step = self._follow_sync_time(timestamp, period, sent)
            self._run_cycle(period, new_setpoint=True, send_tpdos=True, host_time=sent,
                            tpdo_stamp=timestamp + self.TPDO_LATENCY
                            if self.stamp_tpdos and timestamp > 0 else 0.0, step=step)
            self._last_step_wall = now
            # one communication period per SYNC: not the plant's hold after a late or slipped
            # SYNC stamp, which follows the master's host time (a master lock-stepped with a
            # slower simulation would be taken for a lost one)
            if not self.wall_clock:
                self._time += period
                self._tick_wall = now

    MAX_HOLD_STEP = 0.05  # s: a larger disagreement is a stall (the watchdog's business)

    def _follow_sync_time(self, timestamp: float, period: float, host_time: float) -> float:
        """Keep plant time on the SYNCs' time; returns how long to step after this SYNC.

        Each SYNC steps the plant by one communication period. A SYNC that comes later (the
        master's host was busy) means the drives held their targets meanwhile, as a drive does
        once its interpolation has ended: that hold is simulated now, before the state at this
        SYNC is sampled. A SYNC that comes early (the one after a late one, on the master's
        schedule) finds the plant ahead: the next step is shorter by as much. Without this,
        plant time fell behind the stamps of late SYNCs for good, and the recorded motion was
        slower by its stamps than by its own velocities."""
        if timestamp <= 0:
            return period
        behind = (timestamp - self._sync_time_base) - self.plant.t
        if self._sync_time_base == 0.0 or abs(behind) > self.MAX_HOLD_STEP:
            self._sync_time_base = timestamp - self.plant.t  # first SYNC, or after a stall
            return period
        if behind >= self.plant.substep:
            self._step_plant(behind, host_time - behind)
            return period
        return max(self.plant.substep, period + min(0.0, behind))

    def _step_plant(self, duration: float, host_time: float | None) -> None:
        """The plant by ``duration`` s with the drives' servo loops (one fused loop:
        :mod:`.substeps`)."""
        by_axis = {d.axis: d for d in self.drives}
        step_drives(self.plant, (by_axis.get(0), by_axis.get(1)), duration, host_time)

    def _run_cycle(self, period: float, new_setpoint: bool, send_tpdos: bool,
                   host_time: float | None = None, tpdo_stamp: float = 0.0,
                   step: float | None = None) -> None:
        """One cycle of ``period`` (the drives' interpolation); the plant is stepped by
        ``step`` (default ``period``)."""
        drives = self.drives
        frames: list[tuple[int, bytes]] = []
        for d in drives:
            with d.lock:
                if send_tpdos and d.powered and d.node.nmt.state == "OPERATIONAL":
                    # synchronous TPDOs sample the state at the SYNC (the position reached,
                    # the following error from the target of the cycle that ends), first
                    frames.extend(d.tpdo_frames())
        if tpdo_stamp:
            # on the wire the TPDOs go out by arbitration (lowest COB-ID first), one after the
            # other: each is stamped with the end of its frame at the bus' bit rate
            frames.sort(key=lambda f: f[0])
            tpdo_stamp += self._sync_time
        for cob, payload in frames:
            try:
                if tpdo_stamp:
                    tpdo_stamp += _frame_time(cob, payload, self.bitrate)
                    self._send_stamped(cob, payload, tpdo_stamp)
                else:
                    self.network.send_message(cob, payload)
                for d in drives:
                    if d.pdos.sends(cob):
                        d.stats.tpdos += 1
            except Exception as exc:
                LOG.warning("TPDO 0x%X not sent: %s", cob, exc)
        for d in drives:
            with d.lock:
                d.begin_cycle(period, new_setpoint)
        self._step_plant(period if step is None else step, host_time)
        for fn in self._hooks:
            fn()

    def _send_stamped(self, cob: int, payload: bytes, stamp: float) -> None:
        bus = self.network.bus
        if bus is None:
            raise can.CanOperationError("the network is not connected")
        with self.network.send_lock:
            bus.send(can.Message(arbitration_id=cob, data=payload, is_extended_id=False,
                                 timestamp=stamp))

    def _watch(self) -> None:
        while not self._stop.wait(self.WATCHDOG_PERIOD):
            self.pump()  # pumped mode: frames while the master is not cycling (SDO, NMT)
            now = time.monotonic()
            with self._lock:
                last_sync = self._last_sync_wall
                if (self.wall_clock or last_sync is None
                        or now - last_sync >= self.FREE_RUN_AFTER):
                    self._time += now - self._tick_wall  # (sync clock: the master is gone)
                self._tick_wall = now
            for d in self.drives:
                try:
                    d.check_deadlines(self._time)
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

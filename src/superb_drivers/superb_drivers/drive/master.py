"""CANopen CiA 402 master for the Super-B drives (no ROS): the logic behind ``drive_node``.

:class:`DriveMaster` is the master in the caller's process and meets the drive master's front
(:class:`.front.DriveMasterFront`); like a canopen node it is composed of one part per service,
each in its own module:

- :mod:`.configure`: start-up of each drive (NMT reset and boot-up, SDO configuration, PDO
  mapping), over :mod:`.sdo` (serialised SDO access);
- :mod:`.cycle`: the SYNC thread (schedule and catch-up, RPDO setpoints, SYNC), with the recent
  SYNCs in :mod:`.history`;
- :mod:`.feedback`: TPDOs attributed to their SYNC, coherent feedback samples;
- :mod:`.supervision`: heartbeats, EMCYs, feedback timeout, following error, lock slips, the
  safety stop;
- :mod:`.stops`: the one stop every way motion ends goes through (run by the SYNC cycle);
- :mod:`.commands`: the CiA 402 state machine commands (ENABLE, DISABLE, ...);
- :mod:`.locks`: the mechanical locks of the axes;
- :mod:`.profile`: profile runs;
- :mod:`.state`: the state they share (axes, arming, the running profile).

Life cycle (drive_node's lifecycle transitions call these): :meth:`DriveMaster.configure`
(every drive reset and configured, :mod:`.configure`; master heartbeat started, sent by the
master's own threads),
:meth:`DriveMaster.activate` (NMT start; one setpoint thread runs the cycle at the SYNC period:
feedback checks, RPDO setpoints (target position + torque offset) for every enabled, unlocked
axis, SYNC), :meth:`DriveMaster.deactivate` (the one stop: motion on a planned ramp to rest,
axes disabled; then SYNC off, drives PRE-OPERATIONAL), :meth:`DriveMaster.close` (the same stop
when active, then the bus released). A master is configured once: a
drive that rebooted lost its configuration, and recovery makes a new master.

Safety, enforced here whatever the client asks:
- no motion unless armed by an explicit ENABLE; locked axes are never enabled nor sent setpoints;
- a trajectory is checked against the actuator ranges, velocity, acceleration and torque limits
  and must start at the current position (:mod:`.limits`), else refused with the reason;
- following error beyond ``following_error_limit``, a heartbeat lost, an EMCY, a locked axis
  moving beyond ``lock_tolerance``: the run is aborted through the one stop (:mod:`.stops`);
- the drives watch the master too (heartbeat consumer 0x1016, RPDO deadline): if this process
  dies they stop on their own;
- malformed or unexpected frames are counted (:mod:`.frames`), never raised.
"""

from __future__ import annotations

import contextlib
import logging
import os
import threading
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import can
import canopen
import numpy as np

from superb_drivers.drive import cia402 as c
from superb_drivers.drive.bus_load import meter_bus
from superb_drivers.drive.bus_timing import CycleLoad
from superb_drivers.drive.commands import StateCommands
from superb_drivers.drive.config import MasterConfig
from superb_drivers.drive.configure import DriveConfigurator, node_id
from superb_drivers.drive.cycle import Heartbeat, SyncLoop
from superb_drivers.drive.eds import default_eds_path
from superb_drivers.drive.feedback import FeedbackReceiver
from superb_drivers.drive.frames import FrameMonitor
from superb_drivers.drive.front import DriveMasterFront, ProfileHandle
from superb_drivers.drive.history import HIST, SyncHistory
from superb_drivers.drive.limits import SampledTrajectory
from superb_drivers.drive.locks import AxisLocks
from superb_drivers.drive.profile import ProfileRun, ProfileRunner
from superb_drivers.drive.sdo import SdoAccess
from superb_drivers.drive.state import (
    AxisStatus,
    DriveError,
    FeedbackSample,
    MasterState,
    Snapshot,
)
from superb_drivers.drive.stops import StopCause, StopController
from superb_drivers.drive.supervision import Supervisor

# the front's API: DriveMaster and the types of its arguments and results
__all__ = ["HIST", "AxisStatus", "DriveError", "DriveMaster", "FeedbackSample", "MasterConfig",
           "ProfileRun", "Snapshot"]

LOG = logging.getLogger(__name__)
STOP_COMMANDS = frozenset({2, 3})  # DISABLE, QUICK_STOP: the one stop, never queued


class DriveMaster:
    """The CiA 402 master (see module docstring), in the caller's process; meets
    :class:`.front.DriveMasterFront`. Thread-safe public methods."""

    def __init__(self, config: MasterConfig, bus: can.BusABC,
                 lock_actuator: Callable[[int, bool], None] | None = None,
                 on_event: Callable[[str], None] | None = None,
                 pace: Callable[[], object] | None = None) -> None:
        """``pace()`` (simulation): called right after every SYNC, it lets simulated devices
        handle the cycle's frames in this thread (the caller passes the simulated drives' pump),
        so that they keep step with the master whatever the scheduling of other threads."""
        self.config = config
        self.bus = bus
        self.network = canopen.Network(bus)
        self.network.NOTIFIER_CYCLE = 0.1  # quick shutdown
        self.monitor = FrameMonitor(config.node_ids)
        # (canopen types its listeners as its own; its notifier takes any python-can Listener)
        self.network.listeners.append(self.monitor)  # type: ignore[arg-type]
        self.state = MasterState(config)
        self.nodes: list[canopen.RemoteNode] = []  # filled by start(), shared with the services
        self.sdo = SdoAccess()
        self.history = SyncHistory(len(self.state.axes))
        self.configurator = DriveConfigurator(config, self.network, self.sdo, self.monitor,
                                               self.state.clock)
        self.feedback = FeedbackReceiver(self.state, self.history)
        event = on_event or (lambda msg: LOG.warning("%s", msg))
        self.stops = StopController(config, self.state, event)
        self.supervisor = Supervisor(config, self.state, self.history, self.sdo, self.nodes,
                                     event, self.stops)
        self.heartbeat = Heartbeat(config, self.network, self.state.clock)
        self.loop = SyncLoop(config, self.network, self.state, self.history, self.supervisor,
                             ProfileRunner(config, self.state, self.supervisor.stale,
                                           lambda reason: self.stops.begin(StopCause.CANCEL,
                                                                           reason)),
                             self.nodes, pace, self.stops, self.heartbeat)
        self.profiles = self.loop.profiles
        self.commands = StateCommands(config, self.state, self.sdo, self.nodes,
                                      self.supervisor.wait_fresh, self.stops,
                                      lambda: self.loop.running)
        self.locks = AxisLocks(self.state, self.commands, lock_actuator)
        self._serial = threading.Lock()  # requests that change the drives, one at a time
        self._configured = False
        self._started = False
        self._closed = False

    @property
    def config(self) -> MasterConfig:
        return self._config

    @config.setter
    def config(self, config: MasterConfig) -> None:
        """A new configuration (run-time parameter changes, drive_node): every part holding the
        configuration gets it, and reads it from its next use (cycle, profile, state change)."""
        self._config = config
        for part in ("configurator", "supervisor", "commands", "profiles", "loop", "stops",
                     "heartbeat"):
            if hasattr(self, part):
                getattr(self, part).config = config
        for node in getattr(self, "nodes", ()):  # the SDO clients: from their next request
            node.sdo.RESPONSE_TIMEOUT = config.sdo_timeout

    @property
    def axes(self) -> list[AxisStatus]:
        """The live axes (read them under ``state.lock``, or take a :meth:`snapshot`)."""
        return self.state.axes

    @property
    def on_setpoints(self) -> Callable[[float, list[float], list[float]], None] | None:
        """Called every cycle while an axis is enabled: (unix time, setpoints rad, torques Nm)."""
        return self.loop.on_setpoints

    @on_setpoints.setter
    def on_setpoints(self, fn: Callable[[float, list[float], list[float]], None] | None) -> None:
        self.loop.on_setpoints = fn

    @property
    def record(self) -> list[tuple[float, ...]] | None:
        """Optional per-cycle log (benchmarks): (time, setpoints, positions, torques)."""
        return self.loop.record

    @record.setter
    def record(self, log: list[tuple[float, ...]] | None) -> None:
        self.loop.record = log

    # --- start-up: configure, activate, deactivate ----------------------------------------------
    def configure(self) -> DriveMaster:
        """Connect, reset and configure every drive over SDO (PDO mapping), start this master's
        heartbeat. The drives stay PRE-OPERATIONAL, no SYNC. Raises DriveError naming the drive
        that did not answer (the caller closes this master: a new one is made for a retry)."""
        if self._configured:
            return self
        eds = self.config.eds
        if eds is None:
            eds = str(default_eds_path())
        if not Path(eds).is_file():
            raise DriveError(f"EDS file not found: {eds}")
        self.network.connect()
        for axis in self.state.axes:
            node = canopen.RemoteNode(axis.node_id, eds)
            node.sdo.RESPONSE_TIMEOUT = self.config.sdo_timeout
            self.network.add_node(node)
            self.nodes.append(node)
        self.network.subscribe(0x80, lambda *a: None)  # SYNC of another master: not an error
        for k, node in enumerate(self.nodes):
            self.network.subscribe(0x700 + node_id(node), self.supervisor.heartbeat_callback(k))
            node.emcy.add_callback(self.supervisor.emcy_callback(k))
        for k, (axis, node) in enumerate(zip(self.state.axes, self.nodes, strict=True)):
            self.configurator.reset(node)
            tpdo1, tpdo2 = self.configurator.configure(axis, node)
            tpdo1.add_callback(self.feedback.tpdo1_callback(k))
            tpdo2.add_callback(self.feedback.tpdo2_callback(k))
        self.heartbeat.start_idle()  # the SYNC loop sends it while it runs
        self.supervisor.watch_nmt()  # from now on a boot-up means the drive lost all this
        self._configured = True
        return self

    def activate(self) -> DriveMaster:
        """NMT start, supervision and the SYNC loop on. Raises DriveError (nothing started) when
        a drive rebooted or stopped since :meth:`configure`: it must be configured again."""
        if not self._configured:
            raise DriveError("not configured")
        if self._started:
            return self
        with self.state.lock:
            faults = [a.nmt_fault for a in self.state.axes if a.nmt_fault]
        if faults:
            raise DriveError(faults[0])
        for node in self.nodes:
            node.nmt.state = "OPERATIONAL"
        self.supervisor.start()
        self.loop.start()
        self._started = True
        return self

    def deactivate(self) -> None:
        """Stop motion and disable through the one stop (:mod:`.stops`, cause "deactivate": a
        planned ramp to rest, then disabled; a running profile ends as aborted), then the SYNC
        loop stops and the drives go PRE-OPERATIONAL. The configuration stays: :meth:`activate`
        starts again."""
        if not self._started:
            return
        state = self.state
        try:
            self.commands.stop(StopCause.DEACTIVATE, "drive_node deactivated")
        except DriveError as exc:
            LOG.error("stop at deactivation: %s", exc)
        with state.lock:
            enabled = [a.joint_name for a in state.axes
                       if (a.enabled or a.state == c.State.QUICK_STOP_ACTIVE) and not a.fault]
        if enabled:  # the stop did not disable them (no statusword confirmed it): by SDO
            try:
                self.commands.command(2, enabled)  # DISABLE
            except DriveError as exc:
                LOG.error("disable at deactivation failed: %s", exc)
        with state.lock:
            state.armed = False
        self.supervisor.stop_watching_operational()
        self.loop.stop()
        for node in self.nodes:
            with contextlib.suppress(Exception):
                node.nmt.state = "PRE-OPERATIONAL"
        self._started = False

    def start(self) -> DriveMaster:
        """:meth:`configure` then :meth:`activate` (scripts, benchmarks, tests)."""
        return self.configure().activate()

    @property
    def configured(self) -> bool:
        return self._configured

    @property
    def active(self) -> bool:
        return self._started

    # --- commands, locks, profiles ---------------------------------------------------------------
    def command(self, command: int, names: list[str] | tuple[str, ...] = ()) -> str:
        """Run a DriveCommand (1 ENABLE, 2 DISABLE, 3 QUICK_STOP, 4 FAULT_RESET); returns a message,
        raises DriveError when refused or failed. Requests run one at a time in the order they
        come, except the stops (DISABLE, QUICK_STOP), which never wait: an ENABLE in flight
        gives way to them (:mod:`.commands`)."""
        if command in STOP_COMMANDS:
            return self.commands.command(command, names)
        with self._serial:
            return self.commands.command(command, names)

    def set_lock(self, name: str, lock: bool, confirmed: bool) -> str:
        """Lock (disable, then locked once confirmed) or unlock an axis (one request at a
        time, as :meth:`command`)."""
        with self._serial:
            return self.locks.set_lock(name, lock, confirmed)

    def restore_locks(self, locks: dict[str, tuple[bool, bool]]) -> str:
        """The locks a previous master knew ({joint: (locked, pending)}), taken over by this one
        (drive_node after a recovery): those axes are held as before; nothing is actuated."""
        return "; ".join(self.locks.restore(name, locked, pending)
                         for name, (locked, pending) in locks.items())

    def start_profile(self, traj: SampledTrajectory) -> ProfileRun:
        """Check ``traj`` and start it; raises TrajectoryRejected (nothing moved) when refused."""
        return self.profiles.start(traj)

    def cancel_profile(self, run: ProfileHandle) -> None:
        """Controlled stop: decelerate the setpoints to rest, then finish the run. Raises
        DriveError when ``run`` is not a run of this master."""
        if not isinstance(run, ProfileRun):  # a handle of another master
            raise DriveError(f"not a profile run of this master: {run!r}")
        self.profiles.cancel(run)

    # --- inspection ------------------------------------------------------------------------------
    def snapshot(self) -> Snapshot:
        state = self.state
        with state.lock:
            mal, unexp = self.monitor.counts()
            return Snapshot(time.time(), state.armed, state.active_run() is not None,
                            [replace(a) for a in state.axes], mal, unexp, self.loop.lost_sync,
                            self.config.sync_period, self.loop.cycles, state.safety_message,
                            int(getattr(self.bus, "rx_overruns", 0))
                            + int(getattr(self.bus, "overruns", 0)))

    def feedback_sample(self, at: int | None = None) -> FeedbackSample | None:
        """Feedback of one SYNC (``at``: its number, None for the newest complete one); see
        :meth:`.feedback.FeedbackReceiver.sample`."""
        return self.feedback.sample(at)

    def sync_periods(self, last: int | None = None) -> np.ndarray:
        """Measured intervals between consecutive SYNC frames sent (s); the ``last`` ones."""
        return self.loop.sync_periods(last)

    def sync_lateness(self, last: int | None = None) -> np.ndarray:
        """How late each SYNC cycle ran (s past its due time; in catch-up mode a cycle run back
        to back after a stall is as late as the stall); the ``last`` ones."""
        return self.loop.sync_lateness(last)

    @property
    def lost_sync_cycles(self) -> int:
        return self.loop.lost_sync

    def bus_load(self, period: float | None = None, since: float = 0.0) -> CycleLoad:
        """The modelled bus load per SYNC cycle of the frames this master's bus meter kept
        (:func:`.bus_load.meter_bus`: a bus that meters itself at the link counts every frame;
        another is metered from this call on)."""
        return meter_bus(self.bus).cycle_load(period, since)

    @property
    def cycle_pid(self) -> int:
        """The caller's process: the SYNC cycle is a thread of it."""
        return os.getpid()

    @property
    def realtime(self) -> str:
        """The SYNC thread keeps the caller's scheduling: this master sets up none of its own."""
        return "in the caller's process (its scheduling, none set up by the master)"

    def wait_cycles(self, n: int, timeout: float = 5.0) -> bool:
        """Block until ``n`` more SYNC cycles have been sent (for tests and scripts)."""
        return self.loop.wait_cycles(n, timeout)

    def close(self) -> None:
        """Release the bus: when active, first the one stop (:meth:`deactivate`: a planned ramp
        to rest, then disabled); then the loop and the heartbeat end. A running profile ends as
        aborted. Idempotent; the master is not used again (configure a new one)."""
        if self._closed:
            return
        if self._started:
            self.deactivate()
        self._closed = True
        self.loop.stop()
        state = self.state
        with state.lock:
            run = state.active_run()
            if run is not None:
                state.finish_run(run, False, "aborted: drive master closed")
        if self._configured:  # only when the stop could not disable them (best effort)
            for k, axis in enumerate(state.axes):
                if axis.enabled:
                    with contextlib.suppress(DriveError):
                        self.sdo.write(self.nodes[k], c.CONTROLWORD, None, c.CMD_QUICK_STOP)
        self.heartbeat.close()
        with contextlib.suppress(Exception):
            self.network.disconnect()


if TYPE_CHECKING:  # mypy checks that DriveMaster meets the front (drive/front.py)
    def _meets_front(master: DriveMaster) -> DriveMasterFront:
        return master

"""Supervision of the axes: heartbeats, EMCYs, feedback timeouts, following error, lock slips,
and the safety stop they trigger (see docs/drives.md, "Safety and limits").

A safety stop disarms and begins the master's one stop (:mod:`.stops`), which the SYNC cycle
runs: a planned ramp to rest, or the drive's own quick stop (controlword in RPDO2 with the next
SYNC) for the faults that need the drive's reaction (following error, lost feedback, a lost
heartbeat); a running profile ends when the stop does. The first reason of a stop is kept (the
later ones it causes, e.g. a rebooted drive's lost heartbeat, are only logged) until the next
ENABLE.

Feedback is supervised from the start: while armed, every axis (locked ones too: their slip is
watched) must send both TPDOs, and a silence counts from the master's start-up if no TPDO ever
came. ENABLE waits for fresh TPDOs from every axis (:meth:`Supervisor.wait_fresh`), a profile
starts only when none is stale (:meth:`Supervisor.stale`). TPDO2 comes only every
``configure.TPDO2_EVERY``-th SYNC (10 ms at 1 kHz), so ``feedback_timeout`` must be longer than
that (drive_node's parameter check).

Heartbeats are decoded (CiA 301 NMT states): a boot-up (0x00) after start-up means the drive
rebooted and lost its configuration (PDO mapping, limits, heartbeats); a "stopped" (0x04) or
pre-operational (0x7F) state after operational means its PDOs stopped. Either faults the axis
(:attr:`.state.AxisStatus.nmt_fault`, for the life of this master: recovery configures a new
one) and stops everything. Boot-ups are decoded from the end of the configuration on, so a drive
that reboots while drive_node is inactive is seen too (activation then refuses).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

import canopen

from superb_drivers.drive import cia402 as c
from superb_drivers.drive.config import MasterConfig
from superb_drivers.drive.configure import TPDO2_EVERY
from superb_drivers.drive.history import SyncHistory
from superb_drivers.drive.sdo import SdoAccess
from superb_drivers.drive.state import AxisStatus, DriveError, MasterState
from superb_drivers.drive.stops import StopCause, StopController

LOG = logging.getLogger(__name__)

# a lateness seen must persist this long (s) and this many cycles before it counts
LATE_CONFIRM_TIME = 0.02
LATE_CONFIRM_CYCLES = 3

NMT_BOOT_UP, NMT_STOPPED, NMT_OPERATIONAL, NMT_PRE_OPERATIONAL = 0x00, 0x04, 0x05, 0x7F
NMT_NAMES = {NMT_BOOT_UP: "boot-up", NMT_STOPPED: "STOPPED", NMT_OPERATIONAL: "OPERATIONAL",
             NMT_PRE_OPERATIONAL: "PRE-OPERATIONAL"}


def last_feedback(axis: AxisStatus) -> float:
    """Monotonic time since which axis' feedback is silent: its last TPDO1, or its last TPDO2
    once that is overdue (more than TPDO2_EVERY + 1 TPDO1 since it: a TPDO2 comes with every
    TPDO2_EVERY-th SYNC, so the late cycles run back to back after a stall, with their TPDO1s,
    are not taken for a lost TPDO2)."""
    if axis.feedback_count - axis.velocity_after > TPDO2_EVERY + 1:
        return min(axis.feedback_time, axis.velocity_time)
    return axis.feedback_time


class Supervisor:
    """Watches every axis (callbacks from the bus thread, :meth:`check` every SYNC cycle)."""

    def __init__(self, config: MasterConfig, state: MasterState, history: SyncHistory,
                 sdo: SdoAccess, nodes: list[canopen.RemoteNode],
                 on_event: Callable[[str], None], stops: StopController) -> None:
        """``nodes``: the master's list of drive nodes (filled at start-up); ``stops``: the
        master's one stop."""
        self.config = config
        self.state = state
        self.history = history
        self.sdo = sdo
        self.nodes = nodes
        self.on_event = on_event
        self.stops = stops
        n = len(state.axes)
        self._checked = [0] * n  # feedback_count of each axis at the previous check
        self._hb_late_since: list[tuple[float, int] | None] = [None] * n
        self._fb_late_since: list[tuple[float, int] | None] = [None] * n
        self._since: float | None = None  # master clock: supervision started
        self._watch_nmt = False  # heartbeats decoded (after configuration)
        self._operational = False  # the drives are meant to be OPERATIONAL (active)

    def watch_nmt(self) -> None:
        """Every drive is configured: a boot-up from now on means it rebooted."""
        self._watch_nmt = True

    def start(self) -> None:
        """Start supervising (after every drive is configured and started; again after a
        deactivation)."""
        self._since = self.state.clock.now()
        self._operational = True

    def stop_watching_operational(self) -> None:
        """Deactivation: the master itself sends the drives PRE-OPERATIONAL next."""
        self._operational = False

    # --- bus callbacks (notifier thread) ---------------------------------------------------------
    def heartbeat_callback(self, k: int) -> Callable[[int, bytearray, float], None]:
        axis = self.state.axes[k]
        clock = self.state.clock

        def cb(can_id: int, data: bytearray, timestamp: float) -> None:
            if len(data) != 1:
                return  # counted as malformed by the frame monitor
            nmt = data[0] & 0x7F
            axis.heartbeat_time = clock.now()
            previous, axis.nmt_state = axis.nmt_state, nmt
            if not self._watch_nmt:
                return  # configuration: the master resets and starts the drives itself
            where = f"{axis.joint_name} (node {axis.node_id})"
            if nmt == NMT_BOOT_UP:
                self._nmt_fault(axis, f"drive rebooted: {where} sent a boot-up and lost its "
                                      "configuration (recover drive_node: deactivate, cleanup, "
                                      "configure, activate)")
            elif (nmt in (NMT_STOPPED, NMT_PRE_OPERATIONAL) and previous == NMT_OPERATIONAL
                  and self._operational):
                self._nmt_fault(axis, f"{where} left OPERATIONAL: its heartbeat says "
                                      f"{NMT_NAMES[nmt]} (its PDOs stopped)")
        return cb

    def _nmt_fault(self, axis: AxisStatus, reason: str) -> None:
        with self.state.lock:
            if not axis.nmt_fault:
                axis.nmt_fault = reason
            later = bool(self.state.safety_message) and not self.state.armed
        if later:  # (a boot-up after the lost heartbeat of a power cut): worth a warning too
            LOG.warning("%s", reason)
        self.safety_stop(reason, StopCause.SAFETY)

    # --- fresh feedback (any thread) -------------------------------------------------------------
    def stale(self, k: int, now: float | None = None) -> str | None:
        """Why the feedback of axis k cannot be trusted now (None: fresh): no TPDO1 or TPDO2
        yet, none for longer than the supervision allows, or an NMT fault."""
        axis = self.state.axes[k]
        if axis.nmt_fault:
            return axis.nmt_fault
        if axis.feedback_count == 0 or axis.velocity_count == 0:
            return f"no feedback (TPDO) from {axis.joint_name} (node {axis.node_id}) yet"
        now = self.state.clock.now() if now is None else now
        silent = now - last_feedback(axis)
        if silent > self.config.feedback_timeout + LATE_CONFIRM_TIME:
            return f"no feedback (TPDO) from {axis.joint_name} for {silent:.3f} s"
        return None

    def wait_fresh(self, timeout: float) -> None:
        """Wait until every axis has sent both TPDOs since this call (up to ``timeout`` s);
        DriveError naming the silent axes otherwise."""
        state = self.state
        with state.lock:
            start = [(a.feedback_count, a.velocity_count) for a in state.axes]
        deadline = time.monotonic() + timeout
        while True:
            with state.lock:
                faults = [a.nmt_fault for a in state.axes if a.nmt_fault]
                silent = [a for a, (n1, n2) in zip(state.axes, start, strict=True)
                          if a.feedback_count <= n1 or a.velocity_count <= n2]
            if faults:
                raise DriveError(faults[0])
            if not silent:
                return
            if time.monotonic() > deadline:
                raise DriveError("no feedback (TPDO) from "
                                 + ", ".join(f"{a.joint_name} (node {a.node_id})" for a in silent)
                                 + f" for {timeout:g} s: not enabled")
            time.sleep(self.config.sync_period)

    def emcy_callback(self, k: int) -> Callable[[canopen.emcy.EmcyError], None]:
        axis = self.state.axes[k]

        def cb(err: canopen.emcy.EmcyError) -> None:
            axis.last_emcy_code = err.code
            if err.code & 0xFF00:
                self.safety_stop(f"EMCY 0x{err.code:04X} ({c.emcy_name(err.code)}) from "
                                 f"{axis.joint_name}", StopCause.SAFETY)
        return cb

    # --- every SYNC cycle (SYNC thread, state lock held) -----------------------------------------
    def _still_late(self, since: list[tuple[float, int] | None], k: int, late: bool,
                    now: float, cycles: int) -> bool:
        """Whether axis ``k`` is late (``late``) and still was 20 ms and 3 cycles after it was
        first seen late (``since[k]`` keeps when): a frame queued while this process was
        descheduled gets the chance to be processed before anything is declared lost."""
        if not late:
            since[k] = None
            return False
        seen = since[k]
        if seen is None:
            seen = since[k] = (now, cycles)
        return now - seen[0] >= LATE_CONFIRM_TIME and cycles - seen[1] >= LATE_CONFIRM_CYCLES

    def check(self, now: float, cycles: int) -> None:
        """Check every axis before the setpoints of the next SYNC are sent. ``now``: the
        master's clock; ``cycles``: SYNC cycles sent so far."""
        cfg = self.config
        state = self.state
        for k, axis in enumerate(state.axes):
            fresh = axis.feedback_count > self._checked[k]
            self._checked[k] = axis.feedback_count
            n = axis.feedback_sync
            ok = now - axis.heartbeat_time <= cfg.drive_heartbeat_timeout
            if (self._still_late(self._hb_late_since, k, not ok, now, cycles)
                    and axis.heartbeat_ok):
                axis.heartbeat_ok = False
                self.safety_stop(f"heartbeat of {axis.joint_name} (node {axis.node_id}) "
                                 "lost", StopCause.DRIVE_REACTION)
            elif ok:
                axis.heartbeat_ok = True
            # no TPDO1 or TPDO2 for feedback_timeout while armed, from any axis (a locked one's
            # slip is read from TPDO1), counted from start-up when none ever came (after a
            # stall of this thread, late cycles run back to back before the frames they
            # produced have been read)
            since = self._since if self._since is not None else now
            silent = now - max(since, last_feedback(axis))
            if self._still_late(self._fb_late_since, k, state.armed
                                and silent > cfg.feedback_timeout, now, cycles):
                self._fb_late_since[k] = None
                self.safety_stop(f"no feedback (TPDO) from {axis.joint_name} for "
                                 f"{silent:.3f} s", StopCause.DRIVE_REACTION)
            if axis.locked and abs(axis.position - axis.lock_reference) > cfg.lock_tolerance:
                self.safety_stop(
                    f"locked axis {axis.joint_name} moved "
                    f"{axis.position - axis.lock_reference:+.4f} rad (tolerance "
                    f"{cfg.lock_tolerance} rad)", StopCause.SAFETY)
                axis.lock_reference = axis.position  # report once
            # the position at SYNC n is the target sent with SYNC n-1 (CSP interpolation)
            target = self.history.setpoint(n - 1, k) if axis.enabled and fresh else None
            if target is not None:
                axis.following_error = target - axis.position
                if abs(axis.following_error) > cfg.following_error_limit and state.armed:
                    self.safety_stop(
                        f"following error {axis.following_error:+.4f} rad on "
                        f"{axis.joint_name} beyond {cfg.following_error_limit} rad",
                        StopCause.DRIVE_REACTION)
            elif not axis.enabled:
                axis.following_error = 0.0

    # --- safety stop (any thread) ----------------------------------------------------------------
    def safety_stop(self, reason: str, cause: StopCause = StopCause.SAFETY) -> None:
        """Disarm and begin the one stop for ``cause`` (from any thread); a running profile ends
        with the stop (at once when no axis is enabled)."""
        state = self.state
        with state.lock:
            first = not state.safety_message or state.armed
            state.armed = False
            if first:
                state.safety_message = reason
            stop = self.stops.begin(cause, reason)
            run = state.active_run()
            if stop is None and run is not None:
                state.finish_run(run, False, f"aborted: {reason}")
        if first:
            self.on_event(reason)
        else:
            LOG.info("after the safety stop: %s", reason)

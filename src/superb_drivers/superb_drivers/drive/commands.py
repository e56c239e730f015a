"""DriveCommand (ENABLE, DISABLE, QUICK_STOP, FAULT_RESET): the CiA 402 state machine of each
drive walked with controlword writes over SDO (state changes are rare; the setpoints go by PDO).

ENABLE arms the master for profiles; locked axes are never enabled. It completes only with fresh
feedback (both TPDOs) from every axis, and refuses an axis outside its actuator range (the hold
at its position would be a setpoint out of range) or with an NMT fault (a rebooted drive).

QUICK_STOP and DISABLE are the master's one stop (:mod:`.stops`), run by the SYNC cycle: every
enabled axis on a planned ramp to rest (the quick-stop ramp for QUICK_STOP, the cancel ramp for
DISABLE), held until at rest, then disabled; they return when it is done. A stop begun while an
ENABLE is in progress makes that ENABLE fail instead of undoing the stop.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import canopen

from superb_drivers.drive import cia402 as c
from superb_drivers.drive.cia402 import State
from superb_drivers.drive.config import MasterConfig
from superb_drivers.drive.sdo import SdoAccess
from superb_drivers.drive.state import DriveError, MasterState
from superb_drivers.drive.stops import StopCause, StopController

COMMANDS = {1: "ENABLE", 2: "DISABLE", 3: "QUICK_STOP", 4: "FAULT_RESET"}


class StateCommands:
    """The drive commands of the master (ROS service threads; SDO serialised by ``sdo``)."""

    def __init__(self, config: MasterConfig, state: MasterState, sdo: SdoAccess,
                 nodes: list[canopen.RemoteNode],
                 wait_fresh: Callable[[float], None] | None = None,
                 stops: StopController | None = None,
                 cycling: Callable[[], bool] | None = None) -> None:
        """``nodes``: the master's list of drive nodes (filled at start-up);
        ``wait_fresh(timeout)``: returns once every axis sent fresh feedback, DriveError
        otherwise (the supervisor's); ``stops``: the master's one stop, run by the SYNC cycle
        while ``cycling()`` (without them, or with the cycle off, a stop is SDO writes)."""
        self.config = config
        self.state = state
        self.sdo = sdo
        self.nodes = nodes
        self.wait_fresh = wait_fresh or (lambda _timeout: None)
        self.stops = stops
        self.cycling = cycling or (lambda: False)

    def indices(self, names: list[str] | tuple[str, ...]) -> list[int]:
        """Axis indices of the joints ``names`` (every axis if empty); DriveError if unknown."""
        if not names:
            return list(range(len(self.state.axes)))
        out = []
        for n in names:
            if n not in self.config.joint_names:
                raise DriveError(f"unknown joint {n!r} (axes: {list(self.config.joint_names)})")
            out.append(self.config.joint_names.index(n))
        return out

    def drive_to(self, k: int, goal: State) -> None:
        """Walk the CiA 402 state machine of axis k to ``goal`` with SDO controlword writes."""
        node, axis = self.nodes[k], self.state.axes[k]
        deadline = time.monotonic() + self.config.state_timeout
        prev_cw = None
        while True:
            sw = int(self.sdo.read(node, c.STATUSWORD))
            state = c.decode_statusword(sw)
            with self.state.lock:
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
                self.sdo.write(node, c.CONTROLWORD, None, 0)  # rising edge again
            self.sdo.write(node, c.CONTROLWORD, None, cw)
            prev_cw = cw

    def command(self, command: int, names: list[str] | tuple[str, ...] = ()) -> str:
        """Run a DriveCommand (1 ENABLE, 2 DISABLE, 3 QUICK_STOP, 4 FAULT_RESET); returns a message,
        raises DriveError when refused or failed."""
        if command not in COMMANDS:
            raise DriveError(f"unknown command {command}")
        idx = self.indices(names)
        name = COMMANDS[command]
        if command == 1:
            return self._enable(idx, explicit=bool(names))
        state, axes = self.state, self.state.axes
        if command in (2, 3):
            how = self.stop(StopCause.OPERATOR if command == 3 else StopCause.DISABLE,
                            f"{name} requested")
            errors = []
            for k in idx:
                axis = axes[k]
                try:
                    # (the stop disabled them; by SDO where no statusword confirmed it)
                    moving = axis.enabled or axis.state == State.QUICK_STOP_ACTIVE
                    if (command == 2 and not axis.fault) or (command == 3 and moving):
                        self.drive_to(k, State.SWITCH_ON_DISABLED)
                except DriveError as exc:
                    errors.append(str(exc))
            with state.lock:
                if not any(a.enabled for a in axes if not a.fault) or command == 3:
                    state.armed = False
            if errors:
                raise DriveError("; ".join(errors))
            return f"{name} done on {[axes[k].joint_name for k in idx]}" + (
                f" ({how})" if how else "")
        # FAULT_RESET
        for k in idx:
            if axes[k].fault or axes[k].state == State.QUICK_STOP_ACTIVE:
                self.drive_to(k, State.SWITCH_ON_DISABLED)
        with state.lock:
            state.safety_message = ""
        return f"FAULT_RESET done on {[axes[k].joint_name for k in idx]}"

    def stop(self, cause: StopCause, reason: str) -> str:
        """The one stop for ``cause``, run by the cycle, waited for; returns how it stopped ("":
        nothing was moving or enabled). Any running profile ends with it."""
        stops = self.stops
        if stops is None or not self.cycling():
            with self.state.lock:
                run = self.state.active_run()
                if run is not None:
                    self.state.finish_run(run, False, f"aborted: {reason}")
            return ""
        stop = stops.begin(cause, reason)
        if stop is None:
            return ""
        if not stops.wait(stop, stops.longest()):
            raise DriveError(f"{reason}: the stop did not end in {stops.longest():.1f} s "
                             f"({stop.how})")
        return f"{stop.how}; {stop.outcome}"

    def _enable(self, idx: list[int], explicit: bool) -> str:
        axes = self.state.axes
        targets = []
        for k in idx:
            axis = axes[k]
            if axis.locked or axis.lock_pending:
                if explicit:
                    raise DriveError(f"{axis.joint_name} is locked: unlock it before ENABLE")
                continue
            if axis.nmt_fault:
                raise DriveError(f"{axis.joint_name}: {axis.nmt_fault}")
            if axis.fault:
                raise DriveError(f"{axis.joint_name} is in {axis.state.value}: FAULT_RESET "
                                 "first")
            if not axis.heartbeat_ok:
                raise DriveError(f"{axis.joint_name}: no heartbeat from node {axis.node_id}")
            targets.append(k)
        if not targets:
            raise DriveError("no unlocked axis to enable")
        with self.state.lock:
            if self.state.stop is not None:
                raise DriveError("the drives are stopping: ENABLE after the stop ends")
            generation = self.state.stop_generation
        self.wait_fresh(self.config.state_timeout)
        for k in targets:
            axis = axes[k]
            lim = self.config.limits.get(axis.joint_name)
            if lim is not None and not lim.position_min <= axis.position <= lim.position_max:
                raise DriveError(f"{axis.joint_name} at {axis.position:.4f} rad is outside its "
                                 f"actuator range [{lim.position_min:.4f}, "
                                 f"{lim.position_max:.4f}] rad: move it in by hand first")
        for k in targets:
            self.sdo.write(self.nodes[k], c.MODES_OF_OPERATION, None, c.MODE_CSP)
            with self.state.lock:
                axes[k].position_setpoint = axes[k].position
                axes[k].torque_setpoint = 0.0
            self._abandon_if_stopped(generation)
            self.drive_to(k, State.OPERATION_ENABLED)
        with self.state.lock:
            if self.state.stop_generation != generation:
                self._abandon_if_stopped(generation)
            self.state.armed = True
            self.state.safety_message = ""
        return f"enabled {[axes[k].joint_name for k in targets]}"

    def _abandon_if_stopped(self, generation: int) -> None:
        """An ENABLE in progress gives way to a stop begun meanwhile: the axes it enabled are
        disabled again (at rest: they were just enabled) and DriveError says why."""
        with self.state.lock:
            if self.state.stop_generation == generation:
                return
            reason = self.state.safety_message or "a stop"
        for k, axis in enumerate(self.state.axes):
            if axis.enabled:
                self.drive_to(k, State.SWITCH_ON_DISABLED)
        raise DriveError(f"ENABLE abandoned: {reason} was requested meanwhile")

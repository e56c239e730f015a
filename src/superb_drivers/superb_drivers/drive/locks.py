"""Mechanical locks of the axes (thesis protocol: the idle actuator is locked).

Locking disables the axis; it counts as locked once the operator (or the simulation) confirms
that the lock is in. A locked axis is never enabled nor sent setpoints, and supervision stops
everything if it moves beyond ``lock_tolerance``.
"""

from __future__ import annotations

from collections.abc import Callable

from superb_drivers.drive.cia402 import State
from superb_drivers.drive.commands import StateCommands
from superb_drivers.drive.state import DriveError, MasterState


class AxisLocks:
    """``lock_actuator(k, locked)``: the hardware (or simulated) lock of axis k, if any."""

    def __init__(self, state: MasterState, commands: StateCommands,
                 lock_actuator: Callable[[int, bool], None] | None) -> None:
        self.state = state
        self.commands = commands
        self.lock_actuator = lock_actuator

    def set_lock(self, name: str, lock: bool, confirmed: bool) -> str:
        """Lock (disable, then locked once confirmed) or unlock an axis."""
        (k,) = self.commands.indices([name])
        state = self.state
        axis = state.axes[k]
        with state.lock:
            if state.active_run() is not None:
                raise DriveError("cannot change a lock while a profile runs")
        if lock:
            if axis.enabled or axis.state == State.QUICK_STOP_ACTIVE:
                self.commands.drive_to(k, State.SWITCH_ON_DISABLED)
            with state.lock:
                axis.lock_pending = True
            if self.lock_actuator is not None:
                self.lock_actuator(k, True)
            if not confirmed:
                return (f"{name} disabled; waiting for the mechanical lock to be confirmed "
                        "(call again with confirmed=true)")
            with state.lock:
                axis.locked, axis.lock_pending = True, False
                axis.lock_reference = axis.position
            return f"{name} locked at {axis.position:.4f} rad"
        if not confirmed:
            raise DriveError(f"unlocking {name} needs confirmed=true (the lock is removed)")
        if self.lock_actuator is not None:
            self.lock_actuator(k, False)
        with state.lock:
            axis.locked = axis.lock_pending = False
        return f"{name} unlocked (disabled; ENABLE to use it)"

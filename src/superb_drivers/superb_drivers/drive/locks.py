"""Mechanical locks of the axes (thesis protocol: the idle actuator is locked).

The operator fits and removes a lock by hand; the master only believes what the operator
confirms. A request without confirmation means "the operator was asked":

- lock, unconfirmed: the axis is disabled and held (never enabled nor sent setpoints) while the
  lock is being fitted; it counts as locked once a confirmed lock request comes;
- unlock, unconfirmed: the axis stays locked (and disabled) while the lock is being removed; it
  counts as unlocked once a confirmed unlock request comes.

:class:`AxisLock` holds these rules without a bus (the sequencer's unit fake uses it too, so that
it refuses and accepts what the master does); :class:`AxisLocks` applies them to the drives: it
disables the axis, moves the (simulated) lock actuator when a change is confirmed and records
the position the lock holds. Supervision stops everything if a locked axis moves beyond
``lock_tolerance``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from superb_drivers.drive.cia402 import State
from superb_drivers.drive.state import DriveError, MasterState

if TYPE_CHECKING:
    from superb_drivers.drive.commands import StateCommands


@dataclass
class LockChange:
    """What one accepted request does: ``actuate`` the lock to ``locked`` (None: leave it),
    the reply ``message``, and whether the axis must be disabled first."""

    message: str
    disable: bool = False
    actuate: bool | None = None


@dataclass
class AxisLock:
    """The lock of one axis as the master knows it (no bus, no ROS).

    ``locked``: confirmed fitted. ``pending``: "fit" or "remove" while the operator is asked to
    fit or remove it ("" when nothing is asked). The axis is *held* (disabled, no setpoints)
    while locked or a change is pending."""

    joint_name: str
    locked: bool = False
    pending: str = ""

    @property
    def held(self) -> bool:
        return self.locked or bool(self.pending)

    def request(self, lock: bool, confirmed: bool) -> LockChange:
        """Apply a ``drive/set_lock`` request; raises DriveError when it is refused."""
        name = self.joint_name
        if lock:
            if confirmed:
                already = self.locked and not self.pending
                self.locked, self.pending = True, ""
                if already:
                    return LockChange(f"{name} already locked")
                return LockChange(f"{name} locked", disable=True, actuate=True)
            if self.locked and not self.pending:
                return LockChange(f"{name} already locked")
            self.pending = "fit"
            return LockChange(f"{name} disabled; waiting for the operator to fit the lock "
                              "(confirm with confirmed=true)", disable=True)
        if confirmed:
            was_held = self.held
            self.locked, self.pending = False, ""
            if not was_held:
                return LockChange(f"{name} already unlocked")
            return LockChange(f"{name} unlocked (disabled; ENABLE to use it)", actuate=False)
        if not self.held:
            return LockChange(f"{name} already unlocked")
        # the lock may be in (confirmed, or asked for and perhaps fitted): held until confirmed
        self.pending = "remove"
        return LockChange(f"{name} stays locked and disabled; waiting for the operator to remove "
                          "the lock (confirm with confirmed=true)")


class AxisLocks:
    """The locks of the master's axes. ``lock_actuator(k, locked)``: the hardware (or simulated)
    lock of axis k, if any, moved when a change is confirmed (the operator fits the lock, then
    confirms)."""

    def __init__(self, state: MasterState, commands: StateCommands,
                 lock_actuator: Callable[[int, bool], None] | None) -> None:
        self.state = state
        self.commands = commands
        self.lock_actuator = lock_actuator
        self.rules = [AxisLock(a.joint_name) for a in state.axes]

    def set_lock(self, name: str, lock: bool, confirmed: bool) -> str:
        """Lock or unlock an axis (see the module docstring); DriveError when refused."""
        (k,) = self.commands.indices([name])
        state = self.state
        axis = state.axes[k]
        with state.lock:
            if state.active_run() is not None:
                raise DriveError("cannot change a lock while a profile runs")
            rule = self.rules[k]
            trial = AxisLock(rule.joint_name, rule.locked, rule.pending)
            change = trial.request(lock, confirmed)
        if change.disable and (axis.enabled or axis.state == State.QUICK_STOP_ACTIVE):
            self.commands.drive_to(k, State.SWITCH_ON_DISABLED)
        with state.lock:
            if change.actuate is True:
                # the reference before the flag: the SYNC thread checks a locked axis against it
                # (set after, a cycle in between saw the axis "move" from the old reference)
                axis.lock_reference = axis.position
            rule.locked, rule.pending = trial.locked, trial.pending
            axis.locked, axis.lock_pending = rule.locked, bool(rule.pending)
            reference = axis.lock_reference
        if change.actuate is not None and self.lock_actuator is not None:
            self.lock_actuator(k, change.actuate)
        if change.actuate is True:
            return f"{change.message} at {reference:.4f} rad"
        return change.message

    def restore(self, name: str, locked: bool, pending: bool) -> str:
        """Take over what a previous master of this drive_node knew of axis ``name``'s lock (a
        recovery makes a new master; the lock is still fitted): ``locked`` confirmed fitted,
        ``pending`` a change the operator was asked for and has not confirmed. Nothing is
        actuated; the axis is held from now on. Returns what was restored."""
        (k,) = self.commands.indices([name])
        state = self.state
        axis = state.axes[k]
        with state.lock:
            rule = self.rules[k]
            rule.locked = locked
            rule.pending = ("remove" if locked else "fit") if pending else ""
            axis.locked, axis.lock_pending = rule.locked, bool(rule.pending)
            axis.lock_reference = axis.position
        what = "locked" if locked else "unlocked"
        return f"{name} {what}" + (f", {rule.pending} pending" if pending else "")

"""The drive master's front: the contract every drive master meets (no ROS).

:class:`DriveMasterFront` is what drive_node, its topics and the benchmarks call; two classes
meet it: :class:`.master.DriveMaster` (the master in the caller's process) and
:class:`.remote.CyclicMaster` (the same master in its own cyclic process, reached over a
socket). A caller declares the protocol, never a union of the two, so a member either has is a
member of the protocol. :class:`ProfileHandle` is what :meth:`DriveMasterFront.start_profile`
returns and :meth:`DriveMasterFront.cancel_profile` takes back.

This module imports only the shared types of the package (state, limits, config, bus timing),
so it depends on neither master.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Protocol, Self

import numpy as np

from superb_drivers.drive.bus_timing import CycleLoad
from superb_drivers.drive.config import MasterConfig
from superb_drivers.drive.limits import SampledTrajectory
from superb_drivers.drive.state import AxisStatus, FeedbackSample, Snapshot

__all__ = ["DriveMasterFront", "ProfileHandle", "SetpointsCallback"]

#: called every cycle while an axis is enabled: (unix time s, setpoints rad, torques Nm)
SetpointsCallback = Callable[[float, list[float], list[float]], None]


class ProfileHandle(Protocol):
    """A started profile run, updated by its master until :attr:`done` is set."""

    @property
    def done(self) -> threading.Event:
        """Set once the run ended (finished, cancelled or aborted); then :attr:`success` and
        :attr:`message` are final."""

    @property
    def progress(self) -> float:
        """Fraction of the samples sent, 0 to 1."""

    @property
    def tracking_error(self) -> float:
        """Newest tracking error (rad, largest over the run's axes)."""

    @property
    def max_tracking_error(self) -> float:
        """Largest tracking error so far (rad)."""

    @property
    def errors(self) -> list[float]:
        """The tracking error of every cycle after the first settle cycles (rad); complete once
        :attr:`done` is set."""

    @property
    def samples_sent(self) -> int:
        """Trajectory samples sent as setpoints so far."""

    @property
    def success(self) -> bool:
        """True when the run ended with every sample sent and no stop."""

    @property
    def message(self) -> str:
        """Why the run ended ('' while it runs)."""


class DriveMasterFront(Protocol):
    """The drive master as its callers use it. Thread-safe. Every request that the master
    refuses or cannot carry out raises ``DriveError`` (a ``RuntimeError``) with the reason;
    a refused trajectory raises ``TrajectoryRejected``."""

    # --- life cycle ------------------------------------------------------------------------------
    def configure(self) -> Self:
        """Reset and configure every drive (SDO, PDO mapping), the master's heartbeat on; the
        drives stay PRE-OPERATIONAL. Once per master; raises DriveError naming the drive that
        failed (the caller closes this master and makes a new one)."""

    def activate(self) -> Self:
        """NMT start, supervision and the SYNC cycle on. Raises DriveError (nothing started)
        when not configured or a drive rebooted since :meth:`configure`."""

    def deactivate(self) -> None:
        """The one stop (motion ramped to rest, axes disabled, a running profile aborted), then
        SYNC off and the drives PRE-OPERATIONAL; :meth:`activate` starts again."""

    def start(self) -> Self:
        """:meth:`configure` then :meth:`activate`."""

    def close(self) -> None:
        """When active, :meth:`deactivate` first; then the bus released. Idempotent; the master
        is not used again."""

    @property
    def configured(self) -> bool:
        """:meth:`configure` succeeded."""

    @property
    def active(self) -> bool:
        """Between :meth:`activate` and :meth:`deactivate` (or the master lost)."""

    @property
    def config(self) -> MasterConfig:
        """The configuration in use."""

    @config.setter
    def config(self, config: MasterConfig) -> None:
        """Run-time parameter changes: read from the next use (cycle, profile start, state
        change, SDO request)."""

    # --- commands, locks, profiles ---------------------------------------------------------------
    def command(self, command: int, names: list[str] | tuple[str, ...] = ()) -> str:
        """A DriveCommand (1 ENABLE, 2 DISABLE, 3 QUICK_STOP, 4 FAULT_RESET) on ``names``
        (empty: every axis); returns a message. The stops (2, 3) never wait behind another
        request."""

    def set_lock(self, name: str, lock: bool, confirmed: bool) -> str:
        """Lock (disable, then locked once ``confirmed``) or unlock axis ``name``; returns a
        message."""

    def restore_locks(self, locks: dict[str, tuple[bool, bool]]) -> str:
        """Take over the locks a previous master knew ({joint: (locked, pending)}) without
        actuating anything; returns a message."""

    def start_profile(self, traj: SampledTrajectory) -> ProfileHandle:
        """Check ``traj`` (limits, start at the current position, armed) and start it."""

    def cancel_profile(self, run: ProfileHandle) -> None:
        """Controlled stop of ``run`` (a handle this master returned): setpoints decelerated to
        rest, then the run finishes."""

    # --- inspection ------------------------------------------------------------------------------
    def snapshot(self) -> Snapshot:
        """A consistent copy of the master's state (never a stale state passed off as live)."""

    @property
    def axes(self) -> list[AxisStatus]:
        """The axes' status, in configuration order."""

    def feedback_sample(self, at: int | None = None) -> FeedbackSample | None:
        """Feedback of SYNC number ``at`` (None: the newest complete one); None when not kept."""

    def sync_periods(self, last: int | None = None) -> np.ndarray:
        """Measured intervals between consecutive SYNC frames (s); the ``last`` ones."""

    def sync_lateness(self, last: int | None = None) -> np.ndarray:
        """How late each SYNC cycle ran past its due time (s); the ``last`` ones."""

    @property
    def lost_sync_cycles(self) -> int:
        """SYNC cycles skipped since activation (a stall beyond the catch-up bound)."""

    def wait_cycles(self, n: int, timeout: float = 5.0) -> bool:
        """Block until ``n`` more SYNC cycles were sent; False after ``timeout`` s."""

    def bus_load(self, period: float | None = None, since: float = 0.0) -> CycleLoad:
        """The modelled bus load per SYNC cycle of every frame the master's bus sent and
        received at or after ``since`` (unix s); ``period``: the nominal cycle (s) the mean is
        taken over (None: the cycles' own lengths)."""

    @property
    def cycle_pid(self) -> int:
        """The operating-system process the SYNC cycle runs in."""

    @property
    def realtime(self) -> str:
        """The scheduling of that process, readable ('' until it is known)."""

    # --- streams ---------------------------------------------------------------------------------
    @property
    def on_setpoints(self) -> SetpointsCallback | None:
        """Called every cycle while an axis is enabled (None: not called)."""

    @on_setpoints.setter
    def on_setpoints(self, fn: SetpointsCallback | None) -> None: ...

    @property
    def record(self) -> list[tuple[float, ...]] | None:
        """Per-cycle log appended to while set: (time, setpoints, positions, torques)."""

    @record.setter
    def record(self, log: list[tuple[float, ...]] | None) -> None: ...

"""What the sequencer's state machine and the rig exchange, free of ROS: the :class:`Rig`
protocol (the node implements it with services, actions and topics; tests with a fake), the
snapshots of drive/state and the load cells it returns, the run's configuration, progress and
outcome, and :class:`Aborted`, which ends a run with its reason.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, Protocol

from superb_experiments.sequencing.planner import Motion

__all__ = [
    "MASTER_LOST",
    "OPERATOR_FEEDBACK_PERIOD",
    "OPERATOR_RE",
    "OPERATOR_WAIT",
    "STOP_WAIT_S",
    "Aborted",
    "AxisSnapshot",
    "DriveSnapshot",
    "LoadCellSnapshot",
    "Outcome",
    "ProfileHandle",
    "Progress",
    "Reply",
    "Rig",
    "SequencerConfig",
    "State",
    "auto_confirm_refusal",
]


class State(StrEnum):
    """superb_msgs/ExperimentStatus.state values."""

    IDLE = "IDLE"
    PREFLIGHT = "PREFLIGHT"
    MOVING_TO_START = "MOVING_TO_START"
    LOCKING = "LOCKING"
    TARING = "TARING"
    RECORDING = "RECORDING"
    RUNNING = "RUNNING"
    SETTLING = "SETTLING"
    STOPPING = "STOPPING"
    UNLOCKING = "UNLOCKING"
    DONE = "DONE"
    ABORTED = "ABORTED"


# --------------------------------------------------------------------------- rig snapshots
@dataclass(frozen=True)
class AxisSnapshot:
    """One axis of superb_msgs/DriveState."""

    name: str
    state: str = "OPERATION_ENABLED"
    enabled: bool = True
    locked: bool = False
    lock_pending: bool = False  # asked of the operator, not confirmed (the axis is held)
    fault: bool = False
    fault_reason: str = ""  # the master's reason beyond the CiA 402 state (a reboot)
    last_emcy_code: int = 0
    position: float = 0.0
    heartbeat_ok: bool = True
    velocity: float = 0.0


@dataclass(frozen=True)
class DriveSnapshot:
    """The newest drive/state and the rig time it arrived."""

    received: float
    armed: bool
    running_profile: bool
    axes: dict[str, AxisSnapshot]
    malformed_frames: int = 0
    simulated_bus: bool = False  # drive_node's bus leads to simulated drives (DriveState)


@dataclass(frozen=True)
class LoadCellSnapshot:
    """Running counters of loadcell/blocks as seen by the sequencer."""

    last_block: float | None   # rig time of the newest block (None: none yet)
    data_until: float | None = None  # rig time up to which samples have arrived (their stamps)
    blocks: int = 0
    samples: int = 0
    gap_samples: int = 0       # sum of gap_before over all blocks


@dataclass(frozen=True)
class Reply:
    """Outcome of one service call on the rig."""

    ok: bool
    message: str = ""
    bag_path: str = ""
    data: dict[str, Any] = field(default_factory=dict)


class ProfileHandle(Protocol):
    """A drive/run_profile goal in flight."""

    def done(self) -> bool: ...
    def result(self) -> tuple[bool, str]: ...
    def progress(self) -> float: ...
    def cancel(self) -> None: ...


class Rig(Protocol):
    """What the sequencer needs from the rig (implemented by the node over ROS)."""

    def now(self) -> float: ...
    def wait(self, seconds: float) -> None: ...
    def drive_state(self) -> DriveSnapshot | None: ...
    def loadcells(self) -> LoadCellSnapshot: ...
    def recorder_ready(self) -> bool: ...
    def recorder_stop_reason(self, bag_path: str) -> str | None: ...
    def free_disk_mb(self) -> float: ...
    def drive_command(self, command: str, joints: Sequence[str]) -> Reply: ...
    def set_lock(self, joint: str, lock: bool, confirmed: bool) -> Reply: ...
    def tare(self, duration: float) -> Reply: ...
    def start_recording(self, campaign: str, run_id: str, metadata_yaml: str) -> Reply: ...
    def stop_recording(self, reason: str) -> Reply: ...
    def start_profile(self, motion: Motion) -> ProfileHandle: ...


# --------------------------------------------------------------------------- config / results
@dataclass
class SequencerConfig:
    """Tunables of a run (the node exposes each one as a parameter)."""

    auto_confirm_locks: bool = True   # simulation: locks are confirmed without an operator
    lock_timeout: float = 5.0         # s for a lock/unlock to show in drive/state (auto)
    operator_timeout: float = 600.0   # s to wait for the operator to confirm a lock
    enable_timeout: float = 5.0       # s for ENABLE to show in drive/state
    enable_attempts: int = 3          # ENABLE tries before the run is aborted
    drive_timeout: float = 0.5        # s without drive/state = drive_node lost
    loadcell_timeout: float = 0.5     # s without a load-cell block = DAQ disconnected
    data_catchup_timeout: float = 2.0  # s to wait for lagging load-cell data before closing
    preflight_window: float = 0.5     # s of gap-free load-cell blocks required before a run
    min_free_mb: float = 500.0        # MB free on the bag disk required before a run
    pre_roll: float = 0.3             # s recorded at rest before the motion
    flush_time: float = 0.2           # s recorded beyond settle_time: messages still in flight
    position_tolerance: float = 0.01  # rad between the rig and the planned start
    settle_timeout: float = 2.0       # s for the rig to reach the start pose after the move
    rest_velocity: float = 0.005      # rad/s below which the rig counts as at rest (tare)
    tare_attempts: int = 3            # a tare refused (motion noise) is retried
    default_tare_window: float = 0.5  # s, loadcell_node's tare_duration default (tare_duration 0)
    motion_margin: float = 5.0        # s allowed beyond a motion's duration
    poll_period: float = 0.02         # s between checks while waiting
    startup_wait: float = 15.0        # s to wait for the first drive/state and load-cell block


@dataclass
class Progress:
    state: State
    repetition: int
    repetitions: int
    progress: float
    message: str


@dataclass
class Outcome:
    """Result of one experiment (superb_msgs/action/RunExperiment result)."""

    success: bool
    message: str
    bag_paths: list[str]
    repetitions_done: int
    state: State
    refused: bool = False  # failed before any motion


def auto_confirm_refusal(snap: DriveSnapshot | None) -> str | None:
    """Why ``auto_confirm_locks`` is refused with this drive/state (None: allowed): only on a
    simulated drive bus; on a real one (or before drive_node has said which) the operator
    confirms every lock."""
    if snap is not None and snap.simulated_bus:
        return None
    why = ("no drive/state received yet, so the drive bus is not known to be simulated"
           if snap is None else "drive_node's bus is not simulated (drive/state simulated_bus "
           "false)")
    return (f"auto_confirm_locks is simulation only: {why}; on a real bus the operator "
            "confirms every lock (auto_confirm_locks:=false)")


class Aborted(Exception):
    """Stop the run; ``reason`` goes into the bag's stop reason as "aborted: <reason>"."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


#: Feedback while the sequencer waits for the operator (the scripts parse it to prompt, with
#: OPERATOR_RE); repeated every OPERATOR_FEEDBACK_PERIOD s with the time left.
#: s an abort waits for the drive master's controlled stop of a cancelled profile (a ramp from
#: 30 rad/s at 200 rad/s^2 takes 0.15 s) before it asks for a quick stop instead
STOP_WAIT_S = 3.0
#: how drive_node's fault reason begins when its drive master (the cyclic process) is lost
#: (superb_drivers.drive.remote.MASTER_LOST)
MASTER_LOST = "drive master lost"
OPERATOR_WAIT = ("waiting for the operator to confirm the mechanical lock on {joint} {what} "
                 "(drive/set_lock confirmed=true)")
OPERATOR_RE = re.compile(r"waiting for the operator to confirm the mechanical lock on "
                         r"(?P<joint>actuator_[12]) (?P<what>fitted|removed)")
OPERATOR_FEEDBACK_PERIOD = 1.0

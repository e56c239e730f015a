"""The state the drive master's services share: per-axis status, the arming, the running profile.

:class:`MasterState` is the one place it lives; every service of the master (start-up
configuration, the SYNC cycle, supervision, commands, locks, profile runs) reads and writes it
under :attr:`MasterState.lock`. :class:`Snapshot` and :class:`FeedbackSample` are the copies
handed out to the ROS node.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import TYPE_CHECKING

from superb_drivers.drive import cia402 as c
from superb_drivers.drive.cia402 import State
from superb_drivers.drive.config import MasterConfig

if TYPE_CHECKING:
    from superb_drivers.drive.profile import ProfileRun
    from superb_drivers.drive.stops import ActiveStop


class DriveError(RuntimeError):
    """A drive did not do what was asked (SDO abort, timeout, refused transition)."""


@dataclass
class AxisStatus:
    """Live state of one axis as seen by the master."""

    joint_name: str
    node_id: int
    counts_per_rad: float = 1.0
    rated_torque: float = 1.0
    statusword: int = 0
    state: State = State.UNKNOWN
    mode: int = 0
    position: float = 0.0
    velocity: float = 0.0
    effort: float = 0.0
    position_setpoint: float = 0.0
    torque_setpoint: float = 0.0
    following_error: float = 0.0
    last_emcy_code: int = 0
    heartbeat_ok: bool = False
    locked: bool = False
    lock_pending: bool = False
    lock_reference: float = 0.0
    feedback_count: int = 0  # TPDO1 frames received
    feedback_sync: int = 0  # number of the SYNC the last TPDO1 answers (0: none yet)
    feedback_time: float = 0.0  # monotonic time of the last TPDO1
    feedback_stamp: float = 0.0  # stamp of that SYNC, unix time (stamp of joint_states)
    velocity_count: int = 0  # TPDO2 frames received
    velocity_time: float = 0.0  # monotonic time of the last TPDO2
    velocity_after: int = 0  # feedback_count when the last TPDO2 came
    heartbeat_time: float = 0.0
    nmt_state: int = -1  # NMT state of the last heartbeat (0x05 operational; -1: none yet)
    # why the drive can no longer be trusted whatever its CiA 402 state (a reboot lost its
    # configuration; an NMT stop); only a restart of the master clears it
    nmt_fault: str = ""

    @property
    def enabled(self) -> bool:
        return self.state == State.OPERATION_ENABLED

    @property
    def fault(self) -> bool:
        return c.is_fault(self.state) or bool(self.nmt_fault)


@dataclass
class Snapshot:
    """A consistent copy of the master state (what the ROS node publishes)."""

    stamp: float
    armed: bool
    running_profile: bool
    axes: list[AxisStatus]
    malformed_frames: int
    unexpected_frames: int
    lost_sync_cycles: int
    sync_period: float
    cycles: int
    safety_message: str
    rx_overruns: int = 0  # frames lost by a full receive FIFO (simulated bus), since start
    #: why the master itself is lost (its cyclic process died or hangs; '' while it runs): the
    #: drives' own guards stop them, and every axis counts as faulted
    master_lost: str = ""


@dataclass(frozen=True)
class FeedbackSample:
    """What the drives reported at one SYNC (rad, rad/s, Nm per axis), stamped with it."""

    sync: int
    stamp: float  # unix time
    positions: list[float]
    velocities: list[float]
    efforts: list[float]


class MasterState:
    """Axes, arming, the running profile, the stop in progress and the last safety stop;
    guarded by :attr:`lock` (re-entrant: a safety stop may come from inside the cycle that holds
    it)."""

    def __init__(self, config: MasterConfig) -> None:
        self.axes = [AxisStatus(n, i) for n, i in zip(config.joint_names, config.node_ids,
                                                       strict=True)]
        self.lock = threading.RLock()
        self.armed = False
        self.run: ProfileRun | None = None
        self.stop: ActiveStop | None = None  # the stop in progress (.stops)
        self.stop_generation = 0  # stops begun so far (an ENABLE in progress watches it)
        self.safety_message = ""

    def active_run(self) -> ProfileRun | None:
        """The profile run that is not finished yet, if any."""
        run = self.run
        return run if run is not None and not run.done.is_set() else None

    def finish_run(self, run: ProfileRun, success: bool, message: str) -> None:
        """End ``run`` (its axes get no more feedforward) and wake whoever waits on it."""
        run.success = success
        run.message = message
        for k in run.axis_indices:
            self.axes[k].torque_setpoint = 0.0
        self.run = None
        run.done.set()

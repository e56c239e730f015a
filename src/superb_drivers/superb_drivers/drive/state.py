"""The state the drive master's services share: per-axis status, the arming, the running profile,
the stop in progress, the master's clock.

:class:`MasterState` is the one place it lives; every service of the master (start-up
configuration, the SYNC cycle, supervision, commands, locks, profile runs) reads and writes it
under :attr:`MasterState.lock`. :class:`Snapshot` and :class:`FeedbackSample` are the copies
handed out to the ROS node. The records it holds are defined here too, so that this module
imports none of the services: :class:`ProfileRun` (advanced by :mod:`.profile`) and
:class:`ActiveStop` with its :class:`StopCause`, :class:`Reaction` and :class:`AxisStop`
(advanced by :mod:`.stops`, whose :data:`.stops.REACTIONS` says what each cause does).
"""

from __future__ import annotations

import enum
import threading
from dataclasses import dataclass, field

import numpy as np

from superb_drivers.drive import cia402 as c
from superb_drivers.drive.cia402 import State
from superb_drivers.drive.clock import LockStepClock, MasterClock, WallClock
from superb_drivers.drive.config import MasterConfig
from superb_drivers.drive.limits import SampledTrajectory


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
    feedback_time: float = 0.0  # s, master clock (.clock): the last TPDO1
    feedback_stamp: float = 0.0  # stamp of that SYNC, unix time (stamp of joint_states)
    velocity_count: int = 0  # TPDO2 frames received
    velocity_time: float = 0.0  # s, master clock: the last TPDO2
    velocity_after: int = 0  # feedback_count when the last TPDO2 came
    heartbeat_time: float = 0.0  # s, master clock: the last heartbeat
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


@dataclass
class ProfileRun:
    """A profile being executed; the ROS action polls it."""

    trajectory: SampledTrajectory
    axis_indices: tuple[int, ...]
    index: int = 0
    max_tracking_error: float = 0.0
    tracking_error: float = 0.0
    samples_sent: int = 0
    cancel_requested: bool = False
    done: threading.Event = field(default_factory=threading.Event)
    success: bool = False
    message: str = ""
    before: list[float] = field(default_factory=list)  # setpoints sent before the last ones
    errors: list[float] = field(default_factory=list)  # rad per cycle, see front.ProfileHandle

    @property
    def progress(self) -> float:
        return min(1.0, self.index / max(1, self.trajectory.samples))



class StopCause(enum.Enum):
    """Why motion ends."""

    CANCEL = "cancel"  # a client cancelled the profile (the axes stay enabled, holding)
    OPERATOR = "operator stop"  # DriveCommand QUICK_STOP
    DISABLE = "disable"  # DriveCommand DISABLE while an axis is enabled
    DEACTIVATE = "deactivate"  # lifecycle deactivate, shutdown, SIGTERM, drive_node gone
    SAFETY = "safety stop"  # a fault the master saw that its own ramp handles (EMCY, lock slip)
    DRIVE_REACTION = "drive quick stop"  # following error, lost feedback or heartbeat


@dataclass(frozen=True)
class Reaction:
    """What a cause does: the ramp it starts from, whether the drives quick-stop on their own,
    whether the axes are disabled at rest."""

    quick_ramp: bool  # start from the quick-stop ramp (else the cancel ramp)
    drive_quick_stop: bool  # quick-stop controlword in RPDO2 with the next SYNC
    disable: bool  # disable at rest (else hold, enabled)
    disarm: bool  # no new profile until the next ENABLE


@dataclass
class AxisStop:
    """The stop of one axis: its planned setpoints and what the drive is told."""

    k: int  # axis index
    plan: np.ndarray  # setpoints, one per SYNC cycle, the last one at rest (rad)
    deceleration: float  # rad/s^2 of the plan (0: no in-range plan)
    drive_quick_stop: bool = False  # the quick-stop controlword was asked for
    follow_position: bool = False  # no in-range plan: the setpoints follow the position
    why: str = ""  # why there is no in-range plan
    controlword: int | None = None  # what RPDO2 carries now (None: nothing asked yet)
    controlword_sent: int = 0  # times the current controlword went out
    sample: tuple[int, float] | None = None  # (SYNC number, position) of the last TPDO1 seen
    rest_samples: int = 0  # fresh samples at rest in a row


@dataclass
class ActiveStop:
    """A stop in progress (one at a time; a later cause joins it)."""

    causes: list[StopCause]
    reason: str
    axes: list[AxisStop]
    reaction: Reaction
    started: float  # monotonic
    index: int = 0  # cycles run
    plan_end: float | None = None  # monotonic time the last planned setpoint went out
    disabling: bool = False
    how: str = ""
    outcome: str = ""
    done: threading.Event = field(default_factory=threading.Event)

    @property
    def cause(self) -> StopCause:
        return self.causes[0]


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
        #: the time base of every watchdog, timeout and stop ramp of the master (.clock)
        self.clock: MasterClock = LockStepClock() if config.lock_step else WallClock()
        #: lock-step: a TPDO1 answers the newest SYNC (the next waits for it), so feedback is
        #: attributed by that, not by frame times
        self.lock_step = config.lock_step
        #: set by every TPDO1 received (the lock-stepped SYNC loop waits on it)
        self.answered = threading.Event()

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

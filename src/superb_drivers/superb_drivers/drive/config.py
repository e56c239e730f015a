"""What the drive master is told: :class:`MasterConfig` (the ROS node fills it from parameters)."""

from __future__ import annotations

from dataclasses import dataclass, field

from superb_drivers.drive.limits import AxisLimits


@dataclass(frozen=True)
class MasterConfig:
    """Everything the master needs; the ROS node fills it from parameters."""

    joint_names: tuple[str, ...] = ("actuator_1", "actuator_2")
    node_ids: tuple[int, ...] = (1, 2)
    limits: dict[str, AxisLimits] = field(default_factory=dict)
    eds: str | None = None
    sync_period: float = 1e-3
    # simulation only (0 = off, the real-bus behaviour): a cycle up to this late (s) is not
    # skipped; the loop runs the missed cycles back to back and stamps every cycle (setpoints,
    # SYNC frame, feedback) with the time it was due, so a lock-stepped simulated plant stays on
    # the nominal schedule. See docs/drives.md, "Simulated time".
    sync_catch_up: float = 0.0
    # the same while a profile runs (simulation): a slip of the schedule mid-motion freezes the
    # lock-stepped plant while host time goes on, which the load cells see as a jolt; at rest a
    # slip is harmless, so the schedule may lag further only while moving
    sync_catch_up_in_profile: float = 0.0
    # simulation only: the cycle lock-stepped with the simulated drives (.clock.LockStepClock):
    # the next SYNC only once every drive answered the last one (its TPDO1), the master's
    # watchdogs on the cycles' time, so a starved machine slows the simulation down instead of
    # faulting it. The catch-up bounds above are then how far the stamps may lag the wall clock
    # before they slip (no cycle is skipped). See docs/drives.md, "Simulated time".
    lock_step: bool = False
    # lock-step: how fast simulated time may run against the wall clock (1.0: real time at
    # most; 0: as fast as the drives answer)
    real_time_factor: float = 1.0
    # s (wall clock), lock-step: no drive answered a SYNC for this long = the simulated clock
    # stopped (the devices' process dead or hung): a safety stop that says so, then the cycle
    # runs on the wall clock until the drives answer again
    lock_step_guard: float = 1.0
    # s (wall clock), lock-step: once one drive answered a SYNC, how long the others may take
    # before the cycle goes on without them (their feedback timeout then counts)
    lock_step_straggler: float = 0.05
    # s: a cycle is computed this long before it is due and its frames (RPDOs, SYNC) sent at
    # the due time (at most half a period is used)
    sync_lead: float = 3e-4
    master_node_id: int = 127
    master_heartbeat_period: float = 0.02
    drive_heartbeat_period: float = 0.02
    drive_heartbeat_timeout: float = 0.2  # the master's consumer time for the drives
    drive_consumer_timeout: float = 0.2  # 0x1016: the drives' consumer time for the master
    rpdo_deadline: float = 0.05  # 0x1400 sub 5
    # s (and more than 3 SYNCs) without a TPDO from an enabled axis: stop; its heartbeat alone
    # does not show that it follows (a drive's PDOs can stop while its heartbeat goes on)
    feedback_timeout: float = 0.05
    following_error_limit: float = 0.05  # rad, master quick-stop threshold
    drive_following_error_window: float = 0.2  # rad, 0x6065 (drive faults beyond it)
    drive_following_error_timeout: float = 0.01  # s, 0x6066
    lock_tolerance: float = 0.002  # rad
    start_tolerance: float = 0.01  # rad
    # rad/s^2, 0x6085: the hardest ramp of the master's stop and the drive's own quick stop
    quick_stop_deceleration: float = 1000.0
    cancel_deceleration: float = 200.0  # rad/s^2, the gentlest ramp of a stop (a cancel)
    max_torque: float = 131.0  # Nm, 0x6072
    servo_gains: tuple[float, float, float] | None = None  # (kp, kd, ki) to 0x2000-0x2002
    sdo_timeout: float = 0.5
    boot_timeout: float = 2.0
    state_timeout: float = 1.0
    feedforward_half_sample: bool = True  # send the mean of tau[k-1], tau[k] with setpoint k

    def __post_init__(self) -> None:
        if len(self.joint_names) != len(self.node_ids) or not self.node_ids:
            raise ValueError("joint_names and node_ids must have the same, non-zero length")
        if len(set(self.node_ids)) != len(self.node_ids):
            raise ValueError("node ids must be unique")
        for nid in (*self.node_ids, self.master_node_id):
            if not 1 <= nid <= 127:
                raise ValueError(f"node id {nid} outside 1..127")
        if self.master_node_id in self.node_ids:
            raise ValueError("master_node_id must differ from the drive node ids")
        if not 1e-4 <= self.sync_period <= 0.1:
            raise ValueError("sync_period must be in [0.1 ms, 100 ms]")
        if not 0.0 <= self.sync_lead < self.sync_period:
            raise ValueError("sync_lead must be in [0, sync_period)")
        if not (0.0 <= self.sync_catch_up <= 1.0 and 0.0 <= self.sync_catch_up_in_profile <= 2.0):
            raise ValueError("sync_catch_up must be in [0, 1] s, sync_catch_up_in_profile in "
                             "[0, 2] s")
        if not 0.0 <= self.real_time_factor <= 100.0:
            raise ValueError("real_time_factor must be in [0, 100] (0 = uncapped)")
        if not (0.01 <= self.lock_step_guard <= 60.0
                and 0.0 < self.lock_step_straggler <= self.lock_step_guard):
            raise ValueError("lock_step_guard must be in [0.01, 60] s and lock_step_straggler "
                             "in (0, lock_step_guard]")
        self._check_stop_ramps()

    def _check_stop_ramps(self) -> None:
        """The quick-stop ramp is the harder one, within each axis's acceleration limit, and
        stops the axis from its velocity limit within the length of its range (ValueError)."""
        qs, cancel = self.quick_stop_deceleration, self.cancel_deceleration
        if not 0.0 < cancel <= qs:
            raise ValueError(f"cancel_deceleration ({cancel:g}) must be in (0, "
                             f"quick_stop_deceleration ({qs:g})]: the quick stop is the "
                             "harder ramp of a stop")
        for name, lim in self.limits.items():
            if qs > lim.acceleration:
                raise ValueError(f"quick_stop_deceleration ({qs:g} rad/s^2) exceeds the "
                                 f"acceleration limit of {name} ({lim.acceleration:g} rad/s^2)")
            span = lim.position_max - lim.position_min
            needed = lim.velocity ** 2 / (2.0 * span)
            if qs < needed:
                raise ValueError(f"quick_stop_deceleration ({qs:g} rad/s^2) is too gentle for "
                                 f"{name}: from its velocity limit ({lim.velocity:g} rad/s) a "
                                 f"stop needs {lim.velocity ** 2 / (2 * qs):.3f} rad, more than "
                                 f"its range ({span:.3f} rad); at least {needed:.0f} rad/s^2")


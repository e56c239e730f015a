"""Profile runs: a sampled trajectory checked before any motion, then fed to the setpoints one
sample per SYNC cycle, with the tracking error, a controlled stop on cancel, and the end."""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field

from superb_drivers.drive.config import MasterConfig
from superb_drivers.drive.limits import SampledTrajectory, TrajectoryRejected, check_trajectory
from superb_drivers.drive.state import MasterState

SETTLE_CYCLES = 2  # after the last sample: CSP reaches a setpoint two cycles after it is sent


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
    stopping: bool = False
    done: threading.Event = field(default_factory=threading.Event)
    success: bool = False
    message: str = ""
    _stop_velocity: list[float] = field(default_factory=list)
    errors: list[float] = field(default_factory=list)

    @property
    def progress(self) -> float:
        return min(1.0, self.index / max(1, self.trajectory.samples))


class ProfileRunner:
    """Starts runs (any thread) and advances the active one (SYNC thread, state lock held)."""

    def __init__(self, config: MasterConfig, state: MasterState) -> None:
        self.config = config
        self.state = state

    def start(self, traj: SampledTrajectory) -> ProfileRun:
        """Check ``traj`` and start it; raises TrajectoryRejected (nothing moved) when refused."""
        cfg, state = self.config, self.state
        if abs(traj.period - cfg.sync_period) > 1e-12:
            raise TrajectoryRejected(f"trajectory period {traj.period} s differs from the SYNC "
                                     f"period {cfg.sync_period} s")
        with state.lock:
            if state.active_run() is not None:
                raise TrajectoryRejected("another profile is running")
            if not state.armed:
                raise TrajectoryRejected("drives not armed: send ENABLE first"
                                         + (f" (last stop: {state.safety_message})"
                                            if state.safety_message else ""))
            idx = []
            for name in traj.joint_names:
                if name not in cfg.joint_names:
                    raise TrajectoryRejected(f"unknown joint {name!r}")
                k = cfg.joint_names.index(name)
                axis = state.axes[k]
                if axis.locked or axis.lock_pending:
                    raise TrajectoryRejected(f"{name} is locked: it never receives setpoints")
                if not axis.enabled:
                    raise TrajectoryRejected(f"{name} is not enabled ({axis.state.value})")
                if not axis.heartbeat_ok:
                    raise TrajectoryRejected(f"{name}: heartbeat lost")
                idx.append(k)
            current = {state.axes[k].joint_name: state.axes[k].position_setpoint for k in idx}
            check_trajectory(traj, cfg.limits, current, cfg.start_tolerance)
            run = ProfileRun(traj, tuple(idx))
            state.run = run
            return run

    @staticmethod
    def cancel(run: ProfileRun) -> None:
        """Controlled stop: decelerate the setpoints to rest, then finish the run."""
        run.cancel_requested = True

    def advance(self, run: ProfileRun) -> None:
        """One SYNC cycle of ``run``: the setpoints of its axes for the SYNC about to be sent."""
        state = self.state
        axes = state.axes
        traj = run.trajectory
        T = traj.period
        if not state.armed:  # a quick stop or safety stop disarmed the drives: no more setpoints
            state.finish_run(run, False, "aborted: drives disarmed"
                             + (f" ({state.safety_message})" if state.safety_message else ""))
            return
        # tracking error of the samples already reached
        errs = [abs(axes[k].following_error) for k in run.axis_indices]
        run.tracking_error = max(errs) if errs else 0.0
        if run.index >= SETTLE_CYCLES:
            run.max_tracking_error = max(run.max_tracking_error, run.tracking_error)
            run.errors.append(run.tracking_error)
        if run.cancel_requested and not run.stopping:
            run.stopping = True
            run._stop_velocity = []
            for j in range(len(run.axis_indices)):
                i = max(1, min(run.index, traj.samples - 1))
                run._stop_velocity.append(
                    float(traj.positions[i, j] - traj.positions[i - 1, j]) / T)
        if run.stopping:
            a = self.config.cancel_deceleration * T
            moving = False
            for j, k in enumerate(run.axis_indices):
                v = run._stop_velocity[j]
                v = math.copysign(max(abs(v) - a, 0.0), v)
                run._stop_velocity[j] = v
                axes[k].position_setpoint += v * T
                axes[k].torque_setpoint = 0.0
                moving = moving or v != 0.0
            if not moving:
                state.finish_run(run, False, "cancelled: controlled stop done")
            return
        if run.index >= traj.samples:
            # wait for the last setpoints to be reached (2 cycles of CSP latency)
            if run.index >= traj.samples + SETTLE_CYCLES:
                state.finish_run(run, True, "profile completed")
            run.index += 1
            for k in run.axis_indices:
                axes[k].torque_setpoint = 0.0
            return
        i = run.index
        for j, k in enumerate(run.axis_indices):
            axis = axes[k]
            axis.position_setpoint = float(traj.positions[i, j])
            if self.config.feedforward_half_sample and i > 0:
                axis.torque_setpoint = 0.5 * float(traj.torques[i - 1, j] + traj.torques[i, j])
            else:
                axis.torque_setpoint = float(traj.torques[i, j])
        run.index += 1
        run.samples_sent += 1

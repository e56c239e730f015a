"""Profile runs: a sampled trajectory checked before any motion, then fed to the setpoints one
sample per SYNC cycle, with the tracking error, a controlled stop on cancel, and the end.

A run starts only with fresh feedback from every axis (:meth:`.supervision.Supervisor.stale`).
A cancel hands the setpoints to the master's one stop (:mod:`.stops`, cause "cancel"): a ramp
planned to end inside the actuator ranges, the axes then held enabled; the run ends when the
stop does and says how it stopped.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from superb_drivers.drive.config import MasterConfig
from superb_drivers.drive.limits import SampledTrajectory, TrajectoryRejected, check_trajectory
from superb_drivers.drive.state import MasterState, ProfileRun

SETTLE_CYCLES = 2  # after the last sample: CSP reaches a setpoint two cycles after it is sent


class ProfileRunner:
    """Starts runs (any thread) and advances the active one (SYNC thread, state lock held)."""

    def __init__(self, config: MasterConfig, state: MasterState,
                 stale: Callable[[int], str | None] | None = None,
                 stop: Callable[[str], object] | None = None) -> None:
        """``stale(k)``: why axis k's feedback is not fresh (None: fresh); ``stop(reason)``:
        begin the master's stop for a cancel (:meth:`.stops.StopController.begin`)."""
        self.config = config
        self.state = state
        self.stale = stale or (lambda _k: None)
        self.stop = stop or (lambda _reason: None)

    def start(self, traj: SampledTrajectory) -> ProfileRun:
        """Check ``traj`` and start it; raises TrajectoryRejected (nothing moved) when refused."""
        cfg, state = self.config, self.state
        if abs(traj.period - cfg.sync_period) > 1e-12:
            raise TrajectoryRejected(f"trajectory period {traj.period} s differs from the SYNC "
                                     f"period {cfg.sync_period} s")
        with state.lock:
            if state.active_run() is not None:
                raise TrajectoryRejected("another profile is running")
            if state.stop is not None:
                raise TrajectoryRejected("the drives are stopping: wait for the stop to end")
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
            for k in range(len(state.axes)):  # the locked ones too: their slip is watched
                why = self.stale(k)
                if why is not None:
                    raise TrajectoryRejected(why)
            current = {state.axes[k].joint_name: state.axes[k].position_setpoint for k in idx}
            check_trajectory(traj, cfg.limits, current, cfg.start_tolerance)
            run = ProfileRun(traj, tuple(idx))
            run.before = [current[state.axes[k].joint_name] for k in idx]
            state.run = run
            return run

    @staticmethod
    def cancel(run: ProfileRun) -> None:
        """Controlled stop: decelerate the setpoints to rest (from the next cycle), then finish
        the run."""
        run.cancel_requested = True

    def advance(self, run: ProfileRun) -> None:
        """One SYNC cycle of ``run``: the setpoints of its axes for the SYNC about to be sent."""
        state = self.state
        axes = state.axes
        traj = run.trajectory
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
        if run.cancel_requested:
            # the stop takes the setpoints over from this cycle and ends the run
            self.stop("profile cancelled")
            return
        if run.index >= traj.samples:
            # wait for the last setpoints to be reached (2 cycles of CSP latency)
            if run.index >= traj.samples + SETTLE_CYCLES:
                state.finish_run(run, True, "profile completed")
            run.index += 1
            self._send(run, traj.positions[-1], None)
            return
        i = run.index
        if self.config.feedforward_half_sample and i > 0:
            torques = 0.5 * (traj.torques[i - 1] + traj.torques[i])
        else:
            torques = traj.torques[i]
        self._send(run, traj.positions[i], torques)
        run.index += 1
        run.samples_sent += 1

    def _send(self, run: ProfileRun, positions: np.ndarray, torques: np.ndarray | None) -> None:
        """Set the run's axes' setpoints for the SYNC about to be sent (``torques`` None: no
        feedforward), keeping the previous ones (the velocity a stop starts from)."""
        axes = self.state.axes
        run.before = [axes[k].position_setpoint for k in run.axis_indices]
        for j, k in enumerate(run.axis_indices):
            axes[k].position_setpoint = float(positions[j])
            axes[k].torque_setpoint = 0.0 if torques is None else float(torques[j])

"""Actuator limits and the trajectory check the drive master runs before any motion (no ROS).

A trajectory that breaks a limit is refused with :class:`TrajectoryRejected`, whose message names
the joint, the limit, the value and the time - the client gets this text back unchanged.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from superb_kinematics.params import ModelParams


class TrajectoryRejected(ValueError):
    """A trajectory was refused before any motion (the message says why)."""


@dataclass(frozen=True)
class AxisLimits:
    """Limits of one actuator (rad, rad/s, rad/s^2, Nm)."""

    position_min: float
    position_max: float
    velocity: float
    acceleration: float
    torque: float

    def __post_init__(self) -> None:
        if not self.position_min < self.position_max:
            raise ValueError("position_min must be < position_max")
        for name in ("velocity", "acceleration", "torque"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} limit must be > 0")


def model_axis_limits(params: ModelParams, velocity: float | None = None,
                      acceleration: float = 3000.0, torque: float | None = None,
                      margin: float = 0.0) -> tuple[AxisLimits, AxisLimits]:
    """Actuator ranges from the model's workspace (theta limits mapped through the four-bars).

    ``margin`` (rad) shrinks each range on both sides. Velocity and torque default to the
    model's actuator limits.
    """
    from superb_kinematics.kinematics import q_from_theta

    lim = params.limits
    act = params.actuators
    # each four-bar maps its own theta_k to q_k; sample the range to get min/max robustly
    t1 = np.linspace(lim.theta1[0], lim.theta1[1], 101)
    t2 = np.linspace(lim.theta2[0], lim.theta2[1], 101)
    q = q_from_theta(params, np.stack((t1, t2), axis=-1))
    out = []
    for k in (0, 1):
        lo, hi = float(np.min(q[:, k])) + margin, float(np.max(q[:, k])) - margin
        out.append(AxisLimits(lo, hi, velocity or act.velocity_limit, acceleration,
                              torque or act.torque_limit))
    return out[0], out[1]


@dataclass(frozen=True)
class SampledTrajectory:
    """A trajectory resampled at the SYNC period: row k is the setpoint of SYNC cycle k."""

    joint_names: tuple[str, ...]
    period: float
    positions: np.ndarray  # (N, J) rad
    torques: np.ndarray  # (N, J) Nm feedforward (zeros when not given)

    @property
    def samples(self) -> int:
        return int(self.positions.shape[0])

    @property
    def duration(self) -> float:
        return (self.samples - 1) * self.period


def resample(joint_names: Sequence[str], times: Sequence[float], positions: np.ndarray,
             torques: np.ndarray | None, period: float) -> SampledTrajectory:
    """Linear resampling of (times, positions, torques) onto ``period``; validates the input."""
    names = tuple(joint_names)
    if not names:
        raise TrajectoryRejected("trajectory has no joint names")
    if len(set(names)) != len(names):
        raise TrajectoryRejected(f"duplicate joint names in {list(names)}")
    t = np.asarray(times, dtype=float)
    pos = np.asarray(positions, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise TrajectoryRejected("trajectory needs at least 2 points")
    if pos.shape != (t.size, len(names)):
        raise TrajectoryRejected(
            f"each point needs {len(names)} positions (got shape {pos.shape})")
    if not np.all(np.isfinite(t)) or not np.all(np.isfinite(pos)):
        raise TrajectoryRejected("trajectory contains NaN or infinite values")
    if np.any(np.diff(t) <= 0):
        k = int(np.argmax(np.diff(t) <= 0)) + 1
        raise TrajectoryRejected(f"time_from_start not strictly increasing at point {k}")
    if torques is None:
        tq = np.zeros_like(pos)
    else:
        tq = np.asarray(torques, dtype=float)
        if tq.shape != pos.shape:
            raise TrajectoryRejected(
                f"effort (feedforward) must be empty or have one value per position "
                f"(got shape {tq.shape})")
        if not np.all(np.isfinite(tq)):
            raise TrajectoryRejected("feedforward torque contains NaN or infinite values")
    n = math.floor((t[-1] - t[0]) / period + 1e-9) + 1
    grid = t[0] + np.arange(n) * period
    if grid[-1] < t[-1] - 1e-12:
        grid = np.append(grid, t[-1])  # keep the final point exactly
    rp = np.stack([np.interp(grid, t, pos[:, j]) for j in range(len(names))], axis=-1)
    rt = np.stack([np.interp(grid, t, tq[:, j]) for j in range(len(names))], axis=-1)
    return SampledTrajectory(names, period, rp, rt)


def check_trajectory(traj: SampledTrajectory, limits: dict[str, AxisLimits],
                     current: dict[str, float], start_tolerance: float) -> None:
    """Refuse (TrajectoryRejected) unless every sample of every joint respects the limits.

    Velocity and acceleration are finite differences of the resampled positions, so the check
    covers exactly what would be sent to the drives.
    """
    T = traj.period
    for j, name in enumerate(traj.joint_names):
        if name not in limits:
            raise TrajectoryRejected(f"unknown joint {name!r} (axes: {sorted(limits)})")
        lim = limits[name]
        p = traj.positions[:, j]
        bad = np.flatnonzero((p < lim.position_min) | (p > lim.position_max))
        if bad.size:
            k = int(bad[0])
            raise TrajectoryRejected(
                f"{name}: position {p[k]:.4f} rad at t={k * T:.3f} s outside the actuator range "
                f"[{lim.position_min:.4f}, {lim.position_max:.4f}] rad")
        if name in current and abs(p[0] - current[name]) > start_tolerance:
            raise TrajectoryRejected(
                f"{name}: trajectory starts at {p[0]:.4f} rad but the axis is at "
                f"{current[name]:.4f} rad (more than {start_tolerance:.4f} rad away)")
        checks = (("velocity", np.diff(p) / T, lim.velocity, "rad/s"),
                  ("acceleration", np.diff(p, 2) / T**2, lim.acceleration, "rad/s^2"),
                  ("feedforward torque", traj.torques[:, j], lim.torque, "Nm"))
        for what, values, limit, unit in checks:
            if values.size == 0:
                continue
            k = int(np.argmax(np.abs(values)))
            if abs(values[k]) > limit:
                raise TrajectoryRejected(
                    f"{name}: {what} {values[k]:.3f} {unit} at t={k * T:.3f} s exceeds the "
                    f"limit {limit:.3f} {unit}")

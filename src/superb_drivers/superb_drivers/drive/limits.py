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


# relative slack of the setpoint checks: the cycle's guard re-checks values the profile check
# passed, computed from the same floats, so only rounding separates them
SLACK = 1e-9


def setpoint_violation(name: str, lim: AxisLimits, positions: np.ndarray, period: float,
                       before: tuple[float, float] | None = None,
                       acceleration: float | None = None) -> str | None:
    """The one limit check of the setpoints the master sends to an axis: why ``positions`` (one
    per SYNC cycle) would break a limit of ``lim``, or None.

    ``before``: the last two setpoints sent before them (None: the axis holds the first one), so
    that the step into the series is checked like the steps within it. ``acceleration``: the
    limit to use instead of ``lim.acceleration`` (a controlled stop's ramp)."""
    p = np.asarray(positions, dtype=float)
    if p.size == 0:
        return None
    T = period
    bad = np.flatnonzero((p < lim.position_min) | (p > lim.position_max))
    if bad.size:
        k = int(bad[0])
        return (f"{name}: position {p[k]:.4f} rad at t={k * T:.3f} s outside the actuator range "
                f"[{lim.position_min:.4f}, {lim.position_max:.4f}] rad")
    head = np.asarray(before if before is not None else (p[0], p[0]), dtype=float)
    q = np.concatenate((head, p))
    accel = lim.acceleration if acceleration is None else acceleration
    # (what, finite differences, limit, unit, index in p of the setpoint that values[0] ends at)
    checks = (("velocity", np.diff(q) / T, lim.velocity, "rad/s", 1 - head.size),
              ("acceleration", np.diff(q, 2) / T**2, accel, "rad/s^2", 2 - head.size))
    for what, values, limit, unit, first in checks:
        k = int(np.argmax(np.abs(values)))
        if abs(values[k]) > limit * (1.0 + SLACK):
            t = (k + first) * T  # of the setpoint that breaks it (negative: before the series)
            return (f"{name}: {what} {values[k]:.3f} {unit} at t={t:.3f} s exceeds the limit "
                    f"{limit:.3f} {unit}")
    return None


def check_trajectory(traj: SampledTrajectory, limits: dict[str, AxisLimits],
                     current: dict[str, float], start_tolerance: float) -> None:
    """Refuse (TrajectoryRejected) unless every sample of every joint respects the limits.

    Velocity and acceleration are finite differences of the resampled positions, from the
    current setpoint (``current``, held at rest) into the first sample and from the last sample
    into the hold after it, so the check covers exactly what would be sent to the drives
    (:func:`setpoint_violation`, the check the SYNC cycle applies to every setpoint too).
    """
    T = traj.period
    for j, name in enumerate(traj.joint_names):
        if name not in limits:
            raise TrajectoryRejected(f"unknown joint {name!r} (axes: {sorted(limits)})")
        lim = limits[name]
        p = traj.positions[:, j]
        if name in current and abs(p[0] - current[name]) > start_tolerance:
            raise TrajectoryRejected(
                f"{name}: trajectory starts at {p[0]:.4f} rad but the axis is at "
                f"{current[name]:.4f} rad (more than {start_tolerance:.4f} rad away)")
        before = (current[name], current[name]) if name in current else None
        # the hold after the last sample: the axis stays at it
        series = np.concatenate((p, p[-1:], p[-1:]))
        why = setpoint_violation(name, lim, series, T, before)
        if why is not None:
            raise TrajectoryRejected(why)
        tq = traj.torques[:, j]
        if tq.size:
            k = int(np.argmax(np.abs(tq)))
            if abs(tq[k]) > lim.torque:
                raise TrajectoryRejected(
                    f"{name}: feedforward torque {tq[k]:.3f} Nm at t={k * T:.3f} s exceeds the "
                    f"limit {lim.torque:.3f} Nm")

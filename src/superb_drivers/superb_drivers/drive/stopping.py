"""The controlled stop of a cancelled profile, planned to end inside the actuator ranges (no ROS).

From the last two setpoints sent (the axis's velocity), the setpoints decelerate at a constant
ramp to rest. The gentlest ramp that keeps every setpoint inside the range is taken, from the
configured ``cancel_deceleration`` up to the hardest allowed one (the quick-stop ramp, within
the axis's acceleration limit); the plan passes the same setpoint check as a profile
(:func:`.limits.setpoint_violation`). When no ramp can, there is no plan and the caller quick
stops at once.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from superb_drivers.drive.limits import AxisLimits, setpoint_violation

RAMP_STEP = 1.25  # ratio between the ramps tried, from the gentlest to the hardest
MAX_STOP_CYCLES = 1_000_000  # a stop longer than this is a configuration error


@dataclass(frozen=True)
class StopPlan:
    """Setpoints of the stop, one row per SYNC cycle (the last one at rest), and the ramp of each
    axis (rad/s^2)."""

    positions: np.ndarray  # (N, J) rad
    decelerations: tuple[float, ...]


def ramp_to_rest(q_before: float, q_last: float, deceleration: float,
                 period: float) -> np.ndarray:
    """Setpoints after ``q_last`` decelerating at ``deceleration`` to rest (the velocity is that
    of the step ``q_before`` -> ``q_last``); empty at rest."""
    T = period
    v0 = (q_last - q_before) / T
    dv = deceleration * T
    n = int(np.ceil(abs(v0) / dv - 1e-12)) if v0 != 0.0 else 0
    if n > MAX_STOP_CYCLES:
        raise ValueError(f"stop of {n} cycles: deceleration {deceleration} rad/s^2 too small")
    speeds = np.maximum(abs(v0) - dv * np.arange(1, n + 1), 0.0)
    return q_last + np.sign(v0) * np.cumsum(speeds) * T


def plan_stop(names: Sequence[str], limits: dict[str, AxisLimits],
              before: Sequence[float], last: Sequence[float], period: float,
              deceleration: float, hardest: float) -> StopPlan | str:
    """The stop of every axis ``names`` (setpoints ``before`` then ``last`` sent), or why no ramp
    up to ``hardest`` rad/s^2 (capped by the axis's acceleration limit) keeps it in range."""
    columns: list[np.ndarray] = []
    ramps: list[float] = []
    for name, q0, q1 in zip(names, before, last, strict=True):
        lim = limits.get(name)
        top = max(deceleration, hardest)
        if lim is not None:
            top = min(top, lim.acceleration)
        tries = [deceleration]
        while tries[-1] * RAMP_STEP < top:
            tries.append(tries[-1] * RAMP_STEP)
        if tries[-1] < top:
            tries.append(top)
        for a in tries:
            plan = ramp_to_rest(q0, q1, a, period)
            if lim is None or setpoint_violation(name, lim, plan, period, (q0, q1),
                                                 acceleration=a) is None:
                columns.append(plan)
                ramps.append(a)
                break
        else:
            v = (q1 - q0) / period
            return (f"no controlled stop of {name} (at {q1:.4f} rad, {v:+.2f} rad/s) ends inside "
                    f"the actuator range with a ramp up to {top:g} rad/s^2")
    n = max((c.size for c in columns), default=0)
    out = np.empty((n, len(columns)))
    for j, (col, q1) in enumerate(zip(columns, last, strict=True)):
        out[:, j] = col[-1] if col.size else q1
        out[:col.size, j] = col
    return StopPlan(out, tuple(ramps))

"""The servo physics of a simulated drive (pure Python, no CANopen): cyclic synchronous position.

Per communication cycle the target position is latched (clamped to the software position limits)
and interpolated linearly over the cycle; per plant sub-step (10 kHz) a PID position loop plus the
torque offset gives the motor torque, limited to ``tau_max``. The velocity is estimated from the
encoder position (first-order filter at 1 kHz). A stop ramp (quick stop, fault reaction)
decelerates the velocity reference to rest at a constant deceleration.

The gains and the torque limit come from the drive's object dictionary (``params``: ``kp``, ``kd``,
``ki`` in SI units, ``tau_max`` in Nm); which of the modes runs is the CiA 402 state's business
(:mod:`superb_drivers.sim.drive_protocol`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from enum import Enum

VELOCITY_FILTER_HZ = 1000.0
RAMP_REST_VELOCITY = 0.02  # rad/s: a ramp at zero reference below this velocity is done
RAMP_MAX_OVERRUN = 2.0  # s: a ramp is done at the latest this long after its planned end


class ServoMode(Enum):
    """What the servo does in a sub-step."""

    OFF = "off"  # no torque (the velocity is still estimated)
    TRACKING = "tracking"  # follow the interpolated target (operation enabled)
    RAMPING = "ramping"  # follow the stop ramp (quick stop, fault reaction)


@dataclass
class StopRamp:
    """Velocity reference from ``v0`` down to rest at ``decel`` (rad/s^2), started at ``t0``;
    ``p_ref`` is the position reference it integrates."""

    t0: float
    v0: float
    p_ref: float
    decel: float


class CspServo:
    """Position servo of one axis (see module docstring); the state of its loop."""

    def __init__(self) -> None:
        self.target_prev = 0.0  # rad, target of the previous cycle (interpolation start)
        self.target = 0.0  # rad, target of this cycle (interpolation end)
        self.target_velocity = 0.0  # rad/s, (target - target_prev) / period
        self.cycle_t0 = 0.0  # plant time the cycle began
        self.cycle_period = 1e-3
        self.torque_offset = 0.0  # Nm, feedforward of this cycle
        self.integral = 0.0
        self.velocity = 0.0  # rad/s, filtered estimate
        self.error = 0.0  # rad, tracking error of the last sub-step
        self.torque_command = 0.0  # Nm, torque of the last sub-step
        self.limit_active = False  # the target was clamped or the torque saturated
        self.ramp: StopRamp | None = None
        self.ramp_at_rest = False  # the ramp reached rest in the last sub-step
        self._position_prev: float | None = None

    def hold(self, position: float) -> None:
        """Enter operation at ``position``: bumpless (the target is where the axis is)."""
        self.target_prev = self.target = position
        self.target_velocity = 0.0
        self.integral = 0.0
        self.torque_offset = 0.0
        self.ramp = None

    def follow(self, position: float) -> None:
        """Not enabled: the target follows the actual position, no feedforward."""
        self.target = self.target_prev = position
        self.torque_offset = 0.0

    def begin_cycle(self, t0: float, period: float, target: float | None = None,
                    torque_offset: float = 0.0, position_min: float = -math.inf,
                    position_max: float = math.inf) -> None:
        """A new cycle from plant time ``t0``: interpolate from the last target to ``target``
        (clamped to the position limits; None: hold the last target) with ``torque_offset``."""
        self.cycle_t0 = t0
        self.cycle_period = period
        self.target_prev = self.target
        if target is not None:
            clamped = min(max(target, position_min), position_max)
            self.limit_active = clamped != target
            self.target = clamped
            self.torque_offset = torque_offset
        self.target_velocity = (self.target - self.target_prev) / period

    def start_ramp(self, t0: float, position: float, decel: float) -> None:
        """Decelerate from the current velocity estimate to rest, from ``position``."""
        self.ramp = StopRamp(t0, self.velocity, position, decel)

    def torque(self, t: float, dt: float, position: float, mode: ServoMode,
               params: Mapping[str, float]) -> float:
        """One plant sub-step at time ``t`` (length ``dt``) with the measured ``position``:
        the motor torque (Nm)."""
        pos_prev = self._position_prev
        if pos_prev is None:
            pos_prev = position
        raw_vel = (position - pos_prev) / dt
        self._position_prev = position
        alpha = min(1.0, dt * 2 * math.pi * VELOCITY_FILTER_HZ)
        vel = self.velocity = self.velocity + alpha * (raw_vel - self.velocity)
        tau = 0.0
        if mode is ServoMode.TRACKING:
            s = (t - self.cycle_t0) / self.cycle_period
            s = 0.0 if s < 0.0 else (1.0 if s > 1.0 else s)
            tp = self.target_prev
            err = self.error = tp + (self.target - tp) * s - position
            integral = self.integral + err * dt
            ki = params["ki"]
            if ki > 0:
                lim = params["tau_max"] / ki
                integral = min(max(integral, -lim), lim)
            self.integral = integral
            tau = (params["kp"] * err + params["kd"] * (self.target_velocity - vel)
                   + ki * integral + self.torque_offset)
        elif mode is ServoMode.RAMPING and self.ramp is not None:
            r = self.ramp
            v_ref = math.copysign(max(abs(r.v0) - r.decel * (t - r.t0), 0.0), r.v0)
            r.p_ref += v_ref * dt
            tau = params["kp"] * (r.p_ref - position) + params["kd"] * (v_ref - vel)
            self.ramp_at_rest = ((v_ref == 0.0 and abs(vel) < RAMP_REST_VELOCITY)
                                 or t - r.t0 > RAMP_MAX_OVERRUN + abs(r.v0) / r.decel)
        lim = params["tau_max"]
        if tau > lim or tau < -lim:
            tau = math.copysign(lim, tau)
            self.limit_active = True
        self.torque_command = tau
        return tau

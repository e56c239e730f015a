"""The sub-steps of one drive cycle in one loop: both drives' servo loops and the plant.

:meth:`.plant.Plant.step` takes the torques from a callable per sub-step; the simulated drives
give it one that goes through three calls per axis (the drive's mode, the servo loop, the
encoder), each reading its gains from a dictionary: about 0.1 ms of Python per 1 ms cycle at
10 sub-steps. :func:`step_drives` runs the same arithmetic with the gains read once per cycle
and the tracking and idle servo inlined, and gives results bit-identical to
``plant.step(torques)`` with the drives' own :meth:`~.drive_protocol.SimulatedDrive.torque`
(tested: test/sim/test_substeps.py). Where something else happens (a stop ramp, a following
error being timed, a plant with per-sub-step listeners, a forced lock motion) the drive's own
method runs for that sub-step or the whole cycle takes :meth:`Plant.step`.

Read per cycle instead of per sub-step: the drives' servo configuration (``_config()``, which
changes only with an SDO write). The CiA 402 state is read at every sub-step, as before.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

from superb_drivers.drive.cia402 import State
from superb_drivers.drive.units import COUNTS_PER_RAD
from superb_drivers.sim.drive_protocol import _RAMPING, SimulatedDrive
from superb_drivers.sim.servo import VELOCITY_FILTER_HZ, CspServo

if TYPE_CHECKING:
    from superb_drivers.sim.plant import Plant

__all__ = ["step_drives", "torques_of"]


def torques_of(drives: Sequence[SimulatedDrive | None], dt: float
               ) -> Callable[[float], tuple[float, float]]:
    """The torque function of :meth:`Plant.step` for ``drives`` (by axis, None: no drive):
    each drive's own servo loop per sub-step of ``dt`` s (the reference of
    :func:`step_drives`)."""
    d0, d1 = drives

    def torques(t: float) -> tuple[float, float]:
        return (d0.torque(t, dt) if d0 else 0.0, d1.torque(t, dt) if d1 else 0.0)

    return torques


def step_drives(plant: Plant, drives: Sequence[SimulatedDrive | None], duration: float,
                host_time: float | None = None) -> None:
    """Advance ``plant`` by ``duration`` s with the torques of ``drives`` (by axis; None: no
    drive on that axis), as ``plant.step(torques_of(drives, plant.substep), duration,
    host_time)`` does (see the module docstring)."""
    if plant._listeners or any(f is not None for f in plant._forced):
        plant.step(torques_of(drives, plant.substep), duration, host_time)
        return
    enabled, ramping = State.OPERATION_ENABLED, _RAMPING
    servo_dt = plant.substep
    alpha = min(1.0, servo_dt * 2 * math.pi * VELOCITY_FILTER_HZ)
    # per axis: the drive, its servo and its gains for this cycle (None: no torque)
    axes: list[tuple[SimulatedDrive, CspServo, float, float, float, float, float, float] | None]
    axes = []
    for d in drives:
        if d is None or not d.powered:
            axes.append(None)
            continue
        cfg = d._cfg or d._config()
        ki = cfg["ki"]
        tau_max = cfg["tau_max"]
        axes.append((d, d.servo, cfg["kp"], cfg["kd"], ki,
                     tau_max / ki if ki > 0 else 0.0, tau_max, cfg["fe_window"]))

    plant.step_host_time = time.monotonic() if host_time is None else host_time
    n = max(1, round(duration / plant.substep))
    dt = duration / n
    cpr = plant.counts_per_rad
    with plant._lock:
        q = plant._q
        qd = plant._qd
        qdd = plant._qdd
        if plant._t - plant._model_t >= plant.model_period - 1e-12:
            qkey = (q[0], q[1])
            if qkey != plant._model_q:
                plant._terms = plant._grid(q[0], q[1])
                plant._model_q = qkey
            plant._model_t = plant._t
        m00, m01, m10, m11, g00, g01, g10, g11, g20, g21 = plant._terms
        det = m00 * m11 - m01 * m10
        dyn = plant.dynamics
        friction_on = dyn.friction_on
        fv, fc, fs = dyn._viscous, dyn._coulomb, dyn._smooth  # ModelDynamics.friction, inlined
        locked = plant._locked
        record = bool(plant._chunk_listeners)
        rows: list[tuple[float, float, float, float, float, float, float]] = []
        t = plant._t
        taus = [0.0, 0.0]
        for _ in range(n):
            for k in (0, 1):
                ax = axes[k]
                if ax is None:
                    taus[k] = 0.0
                    continue
                d, servo, kp, kd, ki, ilim, tau_max, fe_window = ax
                state = d.state
                if state is not enabled and state in ramping and servo.ramp is not None:
                    taus[k] = d.torque(t, servo_dt)  # a stop ramp: the drive's own loop
                    continue
                position = math.floor(q[k] * cpr + 0.5) / COUNTS_PER_RAD
                pos_prev = servo._position_prev
                if pos_prev is None:
                    pos_prev = position
                raw_vel = (position - pos_prev) / servo_dt
                servo._position_prev = position
                vel = servo.velocity = servo.velocity + alpha * (raw_vel - servo.velocity)
                tau = 0.0
                if state is enabled:
                    s = (t - servo.cycle_t0) / servo.cycle_period
                    s = 0.0 if s < 0.0 else (1.0 if s > 1.0 else s)
                    tp = servo.target_prev
                    err = servo.error = tp + (servo.target - tp) * s - position
                    integral = servo.integral + err * servo_dt
                    if ki > 0:
                        integral = min(max(integral, -ilim), ilim)
                    servo.integral = integral
                    tau = (kp * err + kd * (servo.target_velocity - vel) + ki * integral
                           + servo.torque_offset)
                if tau > tau_max or tau < -tau_max:
                    tau = math.copysign(tau_max, tau)
                    servo.limit_active = True
                servo.torque_command = tau
                if state is enabled:
                    aerr = abs(servo.error)
                    if not (aerr <= fe_window and d._fe_since is None and not d._fe_flag):
                        d._check_following_error(aerr, t, d._cfg or d._config())
                taus[k] = tau
            t0, t1 = taus
            plant._tau = [t0, t1]
            v0, v1 = qd
            h0 = g00 * v0 * v0 + g10 * v1 * v1 + g20 * v0 * v1
            h1 = g01 * v0 * v0 + g11 * v1 * v1 + g21 * v0 * v1
            if friction_on:
                r0 = t0 - h0 - (fv * v0 + fc * math.tanh(v0 / fs))
                r1 = t1 - h1 - (fv * v1 + fc * math.tanh(v1 / fs))
            else:
                r0 = t0 - h0 - 0.0
                r1 = t1 - h1 - 0.0
            if not (locked[0] or locked[1]):
                a0 = (m11 * r0 - m01 * r1) / det
                a1 = (-m10 * r0 + m00 * r1) / det
                qdd[0] = a0
                qdd[1] = a1
                v0 += a0 * dt
                v1 += a1 * dt
                qd[0] = v0
                qd[1] = v1
                q[0] += v0 * dt
                q[1] += v1 * dt
            else:
                plant._step_held(t + dt, dt, r0, r1, m00, m01, m10, m11)
            t += dt
            plant._t = t
            if record:
                rows.append((t, q[0], q[1], qd[0], qd[1], qdd[0], qdd[1]))
        if record:
            plant._emit_chunk(rows)


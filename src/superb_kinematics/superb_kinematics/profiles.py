"""Motion profiles: jerk-limited point-to-point moves and chirps, checked before they are returned.

Point-to-point moves use ruckig (time-optimal, jerk-limited, rest to rest) for the shape of the
move. A target peak tip acceleration cannot be a ruckig limit (the tip acceleration is a
nonlinear function of q, qd and qdd), so the ruckig profile is uniformly time-scaled instead:
stretching time by 1/lambda multiplies every kinematic acceleration term (J qdd and the
centripetal qd^2 terms alike) by exactly lambda^2, which hits the target in one step, without a
bisection. Every returned :class:`Trajectory` has passed the workspace, singularity, velocity
and torque checks; otherwise :class:`ProfileLimitError` names the limit that was broken.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from ruckig import InputParameter, Result, Ruckig
from ruckig import Trajectory as RuckigTrajectory

from superb_kinematics.balance import check_build
from superb_kinematics.dynamics import inverse_dynamics
from superb_kinematics.kinematics import (
    forward_kinematics,
    inverse_kinematics,
    q_from_theta,
    singularity_margin,
)
from superb_kinematics.params import ModelParams

G = 9.80665  # m/s^2 per G
_DENSE = 4001  # samples used to find the peak tip acceleration of the base profile


class ProfileLimitError(ValueError):
    """A requested profile breaks a limit; ``limit_name`` is one of
    "workspace", "singularity", "velocity", "torque", "input"."""

    def __init__(self, limit_name: str, detail: str) -> None:
        super().__init__(f"{limit_name} limit: {detail}")
        self.limit_name = limit_name
        self.detail = detail


@dataclass(frozen=True)
class ProfileLimits:
    """Limits of the planned coordinate: an actuator angle (rad) or the tip path (m)."""

    max_velocity: float
    max_acceleration: float
    max_jerk: float


@dataclass(frozen=True)
class Trajectory:
    """A sampled, checked trajectory. Arrays: t (N,), the others (N, 2); SI units.

    ``tau_ff`` is the inverse-dynamics feedforward torque for ``build`` (friction included).
    Tip quantities are in the base frame (eq. 25).
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau_ff: np.ndarray
    theta: np.ndarray
    tip_xy: np.ndarray
    tip_accel: np.ndarray        # (N,) |tip acceleration| in m/s^2
    peak_tip_accel_g: float
    peak_torque_nm: float
    build: str
    kind: str

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])


def _finite(name: str, value: ArrayLike) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ProfileLimitError("input", f"{name} must be finite, got {value!r}")
    return arr


def _ruckig_1d(distance: float, lim: ProfileLimits) -> RuckigTrajectory:
    otg = Ruckig(1)
    inp = InputParameter(1)
    inp.current_position = [0.0]
    inp.target_position = [distance]
    inp.max_velocity = [lim.max_velocity]
    inp.max_acceleration = [lim.max_acceleration]
    inp.max_jerk = [lim.max_jerk]
    traj = RuckigTrajectory(1)
    result = otg.calculate(inp, traj)
    if result not in (Result.Working, Result.Finished):
        raise ProfileLimitError("input", f"ruckig could not plan the move ({result})")
    return traj


def _sample_1d(traj: RuckigTrajectory, tau: np.ndarray) -> tuple[np.ndarray, ...]:
    pos, vel, acc = np.empty(tau.size), np.empty(tau.size), np.empty(tau.size)
    for i, ti in enumerate(tau):
        p, v, a = traj.at_time(float(ti))
        pos[i], vel[i], acc[i] = p[0], v[0], a[0]
    return pos, vel, acc


def _default_shape(distance: float) -> ProfileLimits:
    """Self-similar s-curve (before time scaling): no cruise, jerk phases 1/4 of the ramp."""
    d = abs(distance)
    return ProfileLimits(max_velocity=1e6 * d, max_acceleration=d, max_jerk=4.0 * d)


def _validate_limits(limits: ProfileLimits) -> None:
    for name in ("max_velocity", "max_acceleration", "max_jerk"):
        v = getattr(limits, name)
        if not (math.isfinite(v) and v > 0.0):
            raise ProfileLimitError("input", f"limits.{name} must be finite and > 0, got {v!r}")


def _check_rate(rate_hz: float) -> float:
    rate = float(_finite("rate_hz", rate_hz))
    if rate <= 0.0:
        raise ProfileLimitError("input", f"rate_hz must be > 0, got {rate_hz!r}")
    return rate


def _check_theta(params: ModelParams, theta: np.ndarray, what: str) -> None:
    lim = params.limits
    tol = 1e-9
    for k, (lo, hi) in enumerate((lim.theta1, lim.theta2)):
        vals = theta[..., k]
        if np.any(vals < lo - tol) or np.any(vals > hi + tol):
            bad = float(np.degrees(vals.min() if np.any(vals < lo - tol) else vals.max()))
            raise ProfileLimitError(
                "workspace", f"{what}: theta{k + 1} reaches {bad:.3f} deg, allowed "
                f"[{math.degrees(lo):.1f}, {math.degrees(hi):.1f}] deg")


def _finish(params: ModelParams, t: np.ndarray, q: np.ndarray, qd: np.ndarray,
            qdd: np.ndarray, build: str, kind: str,
            velocity_limit: float | None = None) -> Trajectory:
    """Kinematics, checks and feedforward of a sampled motion."""
    fk = forward_kinematics(params, q, qd, qdd)
    _check_theta(params, fk.theta, "trajectory")
    margin = singularity_margin(params, q)
    if np.min(margin) < params.limits.min_singularity_margin:
        raise ProfileLimitError("singularity", f"four-bar transmission sine drops to "
                                f"{np.min(margin):.3f} < {params.limits.min_singularity_margin}")
    vmax = params.actuators.velocity_limit
    if velocity_limit is not None:
        vmax = min(vmax, velocity_limit)
    peak_v = float(np.max(np.abs(qd)))
    if peak_v > vmax * (1 + 1e-9):
        raise ProfileLimitError("velocity", f"actuator speed {peak_v:.3f} rad/s exceeds "
                                f"{vmax:.3f} rad/s")
    tau = inverse_dynamics(params, q, qd, qdd, build=build, friction=True)
    peak_tau = float(np.max(np.abs(tau)))
    if peak_tau > params.actuators.torque_limit:
        raise ProfileLimitError("torque", f"feedforward torque {peak_tau:.2f} Nm exceeds "
                                f"{params.actuators.torque_limit:.1f} Nm")
    acc = np.hypot(fk.xy_dd[:, 0], fk.xy_dd[:, 1])
    return Trajectory(t=t, q=q, qd=qd, qdd=qdd, tau_ff=tau, theta=fk.theta, tip_xy=fk.xy,
                      tip_accel=acc, peak_tip_accel_g=float(np.max(acc) / G),
                      peak_torque_nm=peak_tau, build=build, kind=kind)


def _time_grid(duration: float, rate: float) -> np.ndarray:
    n = math.ceil(duration * rate - 1e-9) + 1
    return np.arange(n) / rate


def plan_single_actuator(params: ModelParams, dof: int, start_theta: ArrayLike,
                         goal_theta: ArrayLike,
                         peak_tip_accel_g: float | None = None,
                         limits: ProfileLimits | None = None, rate_hz: float = 1000.0,
                         build: str = "balanced") -> Trajectory:
    """Jerk-limited rest-to-rest move of actuator ``dof`` (1|2); the other one stays locked.

    ``start_theta``/``goal_theta`` are parallelogram angles (rad, 2 values); the locked DoF's
    angle must be equal in both. Give ``peak_tip_accel_g`` (the move is time-scaled to reach it),
    ``limits`` on the actuator angle (rad/s, rad/s^2, rad/s^3), or both (limits set the shape,
    the target sets the speed and ``limits.max_velocity`` is still enforced).
    """
    check_build(build)
    if dof not in (1, 2):
        raise ProfileLimitError("input", f"dof must be 1 or 2, got {dof!r}")
    rate = _check_rate(rate_hz)
    th0 = _finite("start_theta", start_theta).reshape(2)
    th1 = _finite("goal_theta", goal_theta).reshape(2)
    k, other = dof - 1, 2 - dof
    if abs(th0[other] - th1[other]) > 1e-9:
        raise ProfileLimitError("input", f"theta{other + 1} must stay fixed (actuator "
                                f"{other + 1} is locked) in a single-actuator move")
    _check_theta(params, np.stack((th0, th1)), "start/goal")
    q0, q1 = q_from_theta(params, th0), q_from_theta(params, th1)
    dist = float(q1[k] - q0[k])
    if abs(dist) < 1e-12:
        raise ProfileLimitError("input", "start and goal are the same pose")
    if peak_tip_accel_g is None and limits is None:
        raise ProfileLimitError("input", "give peak_tip_accel_g, limits, or both")
    if limits is not None:
        _validate_limits(limits)
    shape = limits if limits is not None else _default_shape(dist)
    base = _ruckig_1d(dist, shape)
    lam = 1.0
    if peak_tip_accel_g is not None:
        target = float(_finite("peak_tip_accel_g", peak_tip_accel_g))
        if target <= 0.0:
            raise ProfileLimitError("input", f"peak_tip_accel_g must be > 0, got {target!r}")
        tau = np.linspace(0.0, base.duration, _DENSE)
        s, sd, sdd = _sample_1d(base, tau)
        peak = _peak_tip(params, q0, k, s, sd, sdd)
        lam = math.sqrt(target * G / peak)
    t = _time_grid(base.duration / lam, rate)
    s, sd, sdd = _sample_1d(base, np.minimum(t * lam, base.duration))
    q = np.repeat(q0[None, :], t.size, axis=0)
    qd = np.zeros_like(q)
    qdd = np.zeros_like(q)
    q[:, k] += s
    qd[:, k] = lam * sd
    qdd[:, k] = lam * lam * sdd
    vlim = limits.max_velocity if limits is not None else None
    return _finish(params, t, q, qd, qdd, build, f"single_actuator_dof{dof}", vlim)


def _peak_tip(params: ModelParams, q0: np.ndarray, k: int, s: np.ndarray, sd: np.ndarray,
              sdd: np.ndarray) -> float:
    q = np.repeat(q0[None, :], s.size, axis=0)
    qd, qdd = np.zeros_like(q), np.zeros_like(q)
    q[:, k] += s
    qd[:, k] = sd
    qdd[:, k] = sdd
    fk = forward_kinematics(params, q, qd, qdd)
    return float(np.max(np.hypot(fk.xy_dd[:, 0], fk.xy_dd[:, 1])))


def plan_end_effector(params: ModelParams, start_xy: ArrayLike, goal_xy: ArrayLike,
                      peak_tip_accel_g: float | None = None,
                      limits: ProfileLimits | None = None, rate_hz: float = 1000.0,
                      build: str = "balanced") -> Trajectory:
    """Straight-line, jerk-limited tip move (base frame, m) solved through inverse kinematics.

    ``limits`` apply to the path length (m/s, m/s^2, m/s^3); ``peak_tip_accel_g`` time-scales
    the move so that the peak tip acceleration equals the target.
    """
    check_build(build)
    rate = _check_rate(rate_hz)
    x0 = _finite("start_xy", start_xy).reshape(2)
    x1 = _finite("goal_xy", goal_xy).reshape(2)
    delta = x1 - x0
    dist = float(np.hypot(*delta))
    if dist < 1e-12:
        raise ProfileLimitError("input", "start and goal are the same point")
    if peak_tip_accel_g is None and limits is None:
        raise ProfileLimitError("input", "give peak_tip_accel_g, limits, or both")
    if limits is not None:
        _validate_limits(limits)
    unit = delta / dist
    base = _ruckig_1d(dist, limits if limits is not None else _default_shape(dist))
    lam = 1.0
    if peak_tip_accel_g is not None:
        target = float(_finite("peak_tip_accel_g", peak_tip_accel_g))
        if target <= 0.0:
            raise ProfileLimitError("input", f"peak_tip_accel_g must be > 0, got {target!r}")
        _, _, sdd = _sample_1d(base, np.linspace(0.0, base.duration, _DENSE))
        lam = math.sqrt(target * G / float(np.max(np.abs(sdd))))
    t = _time_grid(base.duration / lam, rate)
    s, sd, sdd = _sample_1d(base, np.minimum(t * lam, base.duration))
    xy = x0 + s[:, None] * unit
    try:
        ik = inverse_kinematics(params, xy, (lam * sd)[:, None] * unit,
                                (lam * lam * sdd)[:, None] * unit)
    except ValueError as exc:
        raise ProfileLimitError("workspace", str(exc)) from exc
    _check_theta(params, ik.theta, "trajectory")
    vlim = None  # path limits are not actuator limits; the actuator limit still applies
    return _finish(params, t, ik.q, ik.qd, ik.qdd, build, "end_effector", vlim)


def chirp_profile(params: ModelParams, dof: int, centre_theta: ArrayLike, f0: float, f1: float,
                  duration: float, amplitude_rad: float, rate: float = 10000.0,
                  build: str = "balanced", taper: float = 0.05) -> Trajectory:
    """Linear frequency sweep of actuator ``dof`` about the pose ``centre_theta`` (rad).

    q_k = q_c + A w(t) sin(2 pi (f0 t + (f1 - f0) t^2 / (2 T))), with a smooth (quintic) taper w
    over the first and last ``taper`` fraction of the run so the motion starts and ends at rest.
    The other actuator stays at its centre angle. ``amplitude_rad`` is on the actuator angle.
    """
    check_build(build)
    if dof not in (1, 2):
        raise ProfileLimitError("input", f"dof must be 1 or 2, got {dof!r}")
    for name, v in (("f0", f0), ("f1", f1), ("duration", duration),
                    ("amplitude_rad", amplitude_rad)):
        _finite(name, v)
    if not (f0 > 0 and f1 > 0 and duration > 0 and amplitude_rad > 0 and 0 <= taper <= 0.5):
        raise ProfileLimitError("input", "f0, f1, duration, amplitude_rad must be > 0 and "
                                "taper in [0, 0.5]")
    rate = _check_rate(rate)
    th_c = _finite("centre_theta", centre_theta).reshape(2)
    _check_theta(params, th_c, "centre")
    qc = q_from_theta(params, th_c)
    t = _time_grid(duration, rate)
    t = t[t <= duration + 1e-12]
    T = float(duration)
    phase = 2 * np.pi * (f0 * t + (f1 - f0) * t * t / (2 * T))
    w1 = 2 * np.pi * (f0 + (f1 - f0) * t / T)
    w2 = 2 * np.pi * (f1 - f0) / T
    env, denv, ddenv = _taper(t, T, taper)
    sn, cs = np.sin(phase), np.cos(phase)
    A = float(amplitude_rad)
    k = dof - 1
    q = np.repeat(qc[None, :], t.size, axis=0)
    qd, qdd = np.zeros_like(q), np.zeros_like(q)
    q[:, k] += A * env * sn
    qd[:, k] = A * (denv * sn + env * cs * w1)
    qdd[:, k] = A * (ddenv * sn + 2 * denv * cs * w1 + env * (-sn * w1 * w1 + cs * w2))
    return _finish(params, t, q, qd, qdd, build, f"chirp_dof{dof}")


def _taper(t: np.ndarray, T: float, frac: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quintic smoothstep fade-in/out (C2, so qdd stays continuous) and its time derivatives."""
    env, d1, d2 = np.ones_like(t), np.zeros_like(t), np.zeros_like(t)
    if frac <= 0.0:
        return env, d1, d2
    tau = frac * T
    for mask, x, sign in ((t < tau, t / tau, 1.0), (t > T - tau, (T - t) / tau, -1.0)):
        xm = x[mask]
        env[mask] = xm**3 * (10 - 15 * xm + 6 * xm * xm)
        d1[mask] = sign * 30 * xm * xm * (1 - xm) ** 2 / tau
        d2[mask] = 60 * xm * (1 - xm) * (1 - 2 * xm) / tau**2
    return env, d1, d2

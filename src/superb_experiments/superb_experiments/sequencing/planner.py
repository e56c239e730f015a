"""Profile planning for the sequencer: the one place that calls ``superb_kinematics``.

The sequencer plans with the model library directly (not through kinematics_node's
``kinematics/plan_profile``): the profile must exist before any motion (limit violations are
refused in preflight), the library is in-process and deterministic, and a run then does not
depend on one more node. Every :class:`Motion` has passed the library's workspace,
singularity, velocity and torque checks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from superb_kinematics.kinematics import q_from_theta, theta_from_q
from superb_kinematics.params import ModelParams, load_params
from superb_kinematics.profiles import (
    ProfileLimitError,
    ProfileLimits,
    Trajectory,
    chirp_profile,
    plan_single_actuator,
)

from superb_experiments.sequencing.spec import JOINTS, Experiment

#: Defaults for limits left out of a spec (0 in superb_msgs/ProfileSpec).
DEFAULT_MAX_ACCELERATION = 100.0  # rad/s^2
DEFAULT_MAX_JERK = 5000.0          # rad/s^3


class PlanError(ValueError):
    """A profile cannot be planned; ``limit`` names the broken limit (workspace, torque, ...)."""

    def __init__(self, limit: str, message: str) -> None:
        super().__init__(message)
        self.limit = limit


@dataclass(frozen=True)
class SlowMoveLimits:
    """Limits of the unrecorded positioning moves (move to start, return between repetitions)."""

    max_velocity: float = 0.5       # rad/s
    max_acceleration: float = 2.0   # rad/s^2
    max_jerk: float = 20.0          # rad/s^3


@dataclass(frozen=True)
class Motion:
    """A sampled trajectory for drive/run_profile: t (N,), q/qd/qdd/tau (N, len(joint_names))."""

    joint_names: tuple[str, ...]
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    peak_tip_accel_g: float
    peak_torque_nm: float
    kind: str

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0]) if self.t.size else 0.0

    def summary(self) -> dict[str, Any]:
        """Planned figures stored in the run metadata."""
        return {
            "kind": self.kind,
            "joints": list(self.joint_names),
            "samples": int(self.t.size),
            "duration_s": round(self.duration, 6),
            "planned_peak_tip_accel_g": round(self.peak_tip_accel_g, 4),
            "planned_peak_torque_nm": round(self.peak_torque_nm, 3),
            "start_q": [round(float(x), 6) for x in self.q[0]],
            "end_q": [round(float(x), 6) for x in self.q[-1]],
        }


def _columns(traj: Trajectory, cols: list[int], kind: str) -> Motion:
    return Motion(
        joint_names=tuple(JOINTS[c] for c in cols), t=np.asarray(traj.t, dtype=float),
        q=traj.q[:, cols], qd=traj.qd[:, cols], qdd=traj.qdd[:, cols], tau=traj.tau_ff[:, cols],
        peak_tip_accel_g=float(traj.peak_tip_accel_g), peak_torque_nm=float(traj.peak_torque_nm),
        kind=kind,
    )


class Planner:
    """Plans the run profile and the slow positioning moves with one parameter set."""

    def __init__(self, params: str | ModelParams = "superb",
                 slow: SlowMoveLimits | None = None) -> None:
        self.params = load_params(params) if isinstance(params, str) else params
        self.slow = slow or SlowMoveLimits()

    # --- conversions -------------------------------------------------------------------------
    def q_of(self, theta: ArrayLike) -> np.ndarray:
        return np.asarray(q_from_theta(self.params, np.asarray(theta, dtype=float)), dtype=float)

    def theta_of(self, q: ArrayLike) -> np.ndarray:
        return np.asarray(theta_from_q(self.params, np.asarray(q, dtype=float)), dtype=float)

    # --- the run profile -----------------------------------------------------------------------
    def plan(self, exp: Experiment) -> Motion:
        """The recorded motion of ``exp`` on its moving actuator only (the idle one is locked)."""
        k = exp.dof - 1
        try:
            if exp.kind == "sweep":
                traj = chirp_profile(self.params, exp.dof, exp.start_theta, exp.chirp_f0,
                                     exp.chirp_f1, exp.chirp_duration, exp.chirp_amplitude,
                                     rate=exp.sample_rate, build=exp.build)
            else:
                limits = None
                if any(v is not None for v in (exp.max_velocity, exp.max_acceleration,
                                               exp.max_jerk)):
                    limits = ProfileLimits(
                        max_velocity=exp.max_velocity or self.params.actuators.velocity_limit,
                        max_acceleration=exp.max_acceleration or DEFAULT_MAX_ACCELERATION,
                        max_jerk=exp.max_jerk or DEFAULT_MAX_JERK)
                if exp.goal_theta is None:
                    raise PlanError("input", "goal_theta: required for a profile run")
                traj = plan_single_actuator(self.params, exp.dof, exp.start_theta,
                                            exp.goal_theta, peak_tip_accel_g=exp.peak_tip_accel_g,
                                            limits=limits, rate_hz=exp.sample_rate,
                                            build=exp.build)
        except ProfileLimitError as exc:
            raise PlanError(exc.limit_name, f"profile refused: {exc}") from exc
        except ValueError as exc:  # e.g. an unknown build
            raise PlanError("input", f"profile refused: {exc}") from exc
        return _columns(traj, [k], exp.kind)

    # --- positioning moves -------------------------------------------------------------------
    def _slow_leg(self, dof: int, th_from: np.ndarray, th_to: np.ndarray, rate: float,
                  build: str) -> Trajectory | None:
        if abs(float(self.q_of(th_to)[dof - 1] - self.q_of(th_from)[dof - 1])) < 1e-5:
            return None
        s = self.slow
        lim = ProfileLimits(s.max_velocity, s.max_acceleration, s.max_jerk)
        return plan_single_actuator(self.params, dof, th_from, th_to, limits=lim, rate_hz=rate,
                                    build=build)

    def return_move(self, exp: Experiment, q_now: ArrayLike, rate: float = 1000.0) -> Motion | None:
        """Slow move of the moving actuator alone back to the start pose (idle axis locked)."""
        k = exp.dof - 1
        th_now = self.theta_of(q_now)
        th_from = np.array(exp.start_theta, dtype=float)
        th_from[k] = th_now[k]
        try:
            leg = self._slow_leg(exp.dof, th_from, np.asarray(exp.start_theta, dtype=float),
                                 rate, exp.build)
        except ProfileLimitError as exc:
            raise PlanError(exc.limit_name, f"return to start refused: {exc}") from exc
        return None if leg is None else _columns(leg, [k], "positioning")

    def move_to(self, q_now: ArrayLike, theta_goal: ArrayLike, build: str = "balanced",
                rate: float = 1000.0) -> Motion | None:
        """Slow move of both actuators from ``q_now`` to the pose ``theta_goal`` (None: there).

        Actuator 1 moves first, then actuator 2 (each leg a library-checked single-actuator
        move, so the path stays inside the workspace box).
        """
        th_now = self.theta_of(q_now)
        th_goal = np.asarray(theta_goal, dtype=float)
        mid = np.array([th_goal[0], th_now[1]])
        try:
            legs = [leg for leg in (self._slow_leg(1, th_now, mid, rate, build),
                                    self._slow_leg(2, mid, th_goal, rate, build)) if leg]
        except ProfileLimitError as exc:
            deg = ", ".join(f"{math.degrees(v):.2f}" for v in th_now)
            raise PlanError(exc.limit_name, f"move to start refused (rig at theta = ({deg}) "
                            f"deg): {exc}") from exc
        if not legs:
            return None
        t, q, qd, qdd, tau = [legs[0].t], [legs[0].q], [legs[0].qd], [legs[0].qdd], \
            [legs[0].tau_ff]
        for leg in legs[1:]:
            t.append(leg.t[1:] + t[-1][-1])
            q.append(leg.q[1:])
            qd.append(leg.qd[1:])
            qdd.append(leg.qdd[1:])
            tau.append(leg.tau_ff[1:])
        return Motion(
            joint_names=JOINTS, t=np.concatenate(t), q=np.concatenate(q),
            qd=np.concatenate(qd), qdd=np.concatenate(qdd), tau=np.concatenate(tau),
            peak_tip_accel_g=max(leg.peak_tip_accel_g for leg in legs),
            peak_torque_nm=max(leg.peak_torque_nm for leg in legs), kind="positioning")

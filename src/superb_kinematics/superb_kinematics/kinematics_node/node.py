"""kinematics_node: serves the Super-B model over ROS 2.

Services: ``forward_kinematics``, ``inverse_kinematics``, ``plan_profile``, ``predict_reactions``
(superb_msgs). Publishes ``end_effector_state`` from each ``joint_states`` message, computed
with the scalar ``scalar_kinematics.forward_kinematics_sample``; the ``joint_states`` of every
``joint_states_period`` are taken in one go by a thread of their own, not one by one by the
executor (:mod:`.drain`; why: docs/architecture.md, "The data path"). Bad requests answer
success=false with a reason; no request can stop the node.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Mapping
from typing import Any

import numpy as np
from geometry_msgs.msg import Point, Vector3
from numpy.typing import ArrayLike
from rclpy.node import Node
from rclpy.utilities import remove_ros_args
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from superb_common import NodeParameters, NodeRunner, Param, ParameterError
from superb_kinematics.dynamics import base_reactions, shaking
from superb_kinematics.kinematics import (
    forward_kinematics,
    inverse_kinematics,
    q_from_theta,
    singularity_margin,
)
from superb_kinematics.kinematics_node.drain import SubscriptionDrain
from superb_kinematics.params import ParamsError, load_params
from superb_kinematics.profiles import (
    G,
    ProfileLimitError,
    ProfileLimits,
    Trajectory,
    chirp_profile,
    plan_end_effector,
    plan_single_actuator,
)
from superb_kinematics.scalar_kinematics import forward_kinematics_sample, sample_geometry
from superb_kinematics.workspace import in_workspace
from superb_msgs.msg import EndEffectorState, ProfileSpec
from superb_msgs.srv import ForwardKinematics, InverseKinematics, PlanProfile, PredictReactions


def _finite(*values: ArrayLike) -> bool:
    return all(np.all(np.isfinite(np.asarray(v, dtype=float))) for v in values)


#: joint_states kept until taken: 0.4 s at 250 Hz, whichever way they are taken
JOINT_STATES_DEPTH = 100

#: the model is read-only (loaded at start-up); the joint names may change at run time
PARAMETERS = {
    "params": Param("superb", "parameter set: superb, ds4 or a YAML file path", read_only=True),
    "counter_mass_reading": Param("corrected", "Table I counter-mass reading: corrected or "
                                  "printed", read_only=True, choices=("corrected", "printed")),
    "joint_names": Param(["actuator_1", "actuator_2"], "joint_states names of actuator 1 (q1) "
                         "and actuator 2 (q2); used from the next message or plan"),
    "joint_states_period": Param(0.02, "s between two takes of the joint_states received "
                                 "meanwhile (each gives its end_effector_state; the latency "
                                 "added); 0 = each message by the executor as it comes",
                                 (0.0, 0.1), read_only=True),
}


def check_joint_names(values: Mapping[str, Any], _changed: Any = ()) -> str | None:
    names = list(values["joint_names"])
    if len(names) != 2 or len(set(names)) != 2 or not all(names):
        return f"joint_names must be two different, non-empty names, not {names}"
    return None


class KinematicsNode(Node):
    """Thin ROS wrapper around the numpy model; all maths lives in the library."""

    def __init__(self) -> None:
        super().__init__("kinematics_node")
        self.params = NodeParameters(self)
        p = self.params.declare_all(PARAMETERS)
        self.params.on_change(self._apply_joint_names, check_joint_names)
        self.joint_names: tuple[str, ...] = tuple(p["joint_names"])
        self.model = load_params(p["params"], counter_mass_reading=p["counter_mass_reading"])
        self.create_service(ForwardKinematics, "kinematics/forward", self._on_fk)
        self.create_service(InverseKinematics, "kinematics/inverse", self._on_ik)
        self.create_service(PlanProfile, "kinematics/plan_profile", self._on_plan)
        self.create_service(PredictReactions, "kinematics/predict_reactions", self._on_predict)
        self._geometry = sample_geometry(self.model)  # per-message forward kinematics
        self._last: tuple[float, float, float] | None = None  # (stamp s, qd1, qd2) for qdd
        self._pub = self.create_publisher(EndEffectorState, "end_effector_state", 10)
        self._out = EndEffectorState()  # reused by every joint_states message
        period = float(p["joint_states_period"])
        self._drain: SubscriptionDrain | None = None
        if period > 0:
            self._drain = SubscriptionDrain(self, JointState, "joint_states",
                                            self._on_joint_states, period,
                                            JOINT_STATES_DEPTH).start()
        else:
            self.create_subscription(JointState, "joint_states", self._on_joint_states,
                                     JOINT_STATES_DEPTH)
        self.get_logger().info(f"kinematics_node serving params={self.model.name}")

    def destroy_node(self) -> None:
        if self._drain is not None:
            self._drain.close()
        super().destroy_node()

    # --- services -----------------------------------------------------------------------
    def _apply_joint_names(self, values: Mapping[str, Any], _changed: Any) -> None:
        self.joint_names = tuple(values["joint_names"])
        self._last = None  # the acceleration estimate restarts on the new joints

    def _on_fk(self, request: ForwardKinematics.Request,
               response: ForwardKinematics.Response) -> ForwardKinematics.Response:
        try:
            q, qd, qdd = (np.asarray(v, dtype=float) for v in
                          (request.q, request.q_dot, request.q_ddot))
            if not _finite(q, qd, qdd):
                raise ValueError("q, q_dot and q_ddot must be finite")
            fk = forward_kinematics(self.model, q, qd, qdd)
            response.theta = fk.theta.tolist()
            response.position = Point(x=float(fk.xy[0]), y=float(fk.xy[1]), z=0.0)
            response.velocity = Vector3(x=float(fk.xy_d[0]), y=float(fk.xy_d[1]), z=0.0)
            response.acceleration = Vector3(x=float(fk.xy_dd[0]), y=float(fk.xy_dd[1]), z=0.0)
            response.singularity_margin = singularity_margin(self.model, q).tolist()
            inside = bool(in_workspace(self.model, fk.theta))
            response.success = True
            response.message = "" if inside else "outside the workspace limits"
        except Exception as exc:
            response.success, response.message = False, f"invalid request: {exc}"
        return response

    def _on_ik(self, request: InverseKinematics.Request,
               response: InverseKinematics.Response) -> InverseKinematics.Response:
        try:
            xy = np.array([request.position.x, request.position.y], dtype=float)
            if not _finite(xy):
                raise ValueError("position must be finite")
            ik = inverse_kinematics(self.model, xy)
            if not in_workspace(self.model, ik.theta):
                response.success = False
                response.message = (f"unreachable: theta = {np.degrees(ik.theta).round(3)} deg "
                                    "is outside the workspace limits")
                return response
            response.theta = ik.theta.tolist()
            response.q = ik.q.tolist()
            response.success, response.message = True, ""
        except Exception as exc:
            response.success, response.message = False, f"unreachable: {exc}"
        return response

    def _on_plan(self, request: PlanProfile.Request,
                 response: PlanProfile.Response) -> PlanProfile.Response:
        try:
            traj = self._plan(request.spec)
            response.trajectory = self._to_msg(traj)
            response.duration = traj.duration
            response.peak_torque = traj.peak_torque_nm
            response.peak_tip_accel_g = traj.peak_tip_accel_g
            response.success, response.message = True, ""
        except ProfileLimitError as exc:
            response.success, response.message = False, str(exc)
        except Exception as exc:
            response.success, response.message = False, f"invalid request: {exc}"
        return response

    def _plan(self, spec: ProfileSpec) -> Trajectory:
        build = spec.build or "balanced"
        rate = spec.sample_rate if spec.sample_rate > 0 else 1000.0
        g = spec.peak_tip_accel_g if spec.peak_tip_accel_g > 0 else None
        limits = None
        if spec.max_velocity > 0 or spec.max_acceleration > 0 or spec.max_jerk > 0:
            limits = ProfileLimits(
                max_velocity=spec.max_velocity or self.model.actuators.velocity_limit,
                max_acceleration=spec.max_acceleration or 200.0,
                max_jerk=spec.max_jerk or 2.0e4)
        th0, th1 = np.asarray(spec.start_theta), np.asarray(spec.goal_theta)
        if spec.mode == ProfileSpec.MODE_SINGLE_ACTUATOR:
            return plan_single_actuator(self.model, int(spec.dof), th0, th1, g, limits, rate,
                                        build)
        if spec.mode == ProfileSpec.MODE_END_EFFECTOR:
            if limits is not None:
                raise ProfileLimitError("input", "end-effector moves take peak_tip_accel_g only")
            x0 = forward_kinematics(self.model, q_from_theta(self.model, th0)).xy
            x1 = forward_kinematics(self.model, q_from_theta(self.model, th1)).xy
            return plan_end_effector(self.model, x0, x1, g, None, rate, build)
        if spec.mode == ProfileSpec.MODE_CHIRP:
            return chirp_profile(self.model, int(spec.dof), th0, spec.chirp_f0, spec.chirp_f1,
                                 spec.chirp_duration, spec.chirp_amplitude, rate, build)
        raise ProfileLimitError("input", f"unknown mode {spec.mode}")

    def _to_msg(self, traj: Trajectory) -> JointTrajectory:
        msg = JointTrajectory()
        msg.joint_names = list(self.joint_names)
        for i, t in enumerate(traj.t):
            pt = JointTrajectoryPoint()
            pt.positions = traj.q[i].tolist()
            pt.velocities = traj.qd[i].tolist()
            pt.accelerations = traj.qdd[i].tolist()
            pt.effort = traj.tau_ff[i].tolist()
            sec = math.floor(t)
            pt.time_from_start.sec = int(sec)
            pt.time_from_start.nanosec = round((t - sec) * 1e9) % 1_000_000_000
            msg.points.append(pt)
        return msg

    def _on_predict(self, request: PredictReactions.Request,
                    response: PredictReactions.Response) -> PredictReactions.Response:
        try:
            pts = request.trajectory.points
            if not pts:
                raise ValueError("trajectory has no points")
            q = np.array([p.positions for p in pts], dtype=float)
            qd = np.array([p.velocities for p in pts], dtype=float)
            qdd = np.array([p.accelerations for p in pts], dtype=float)
            if q.shape[1:] != (2,) or qd.shape != q.shape or qdd.shape != q.shape:
                raise ValueError("every point needs 2 positions, velocities and accelerations")
            if not _finite(q, qd, qdd):
                raise ValueError("trajectory values must be finite")
            t = np.array([p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec for p in pts])
            c = request.moment_point
            point = (float(c.x), float(c.y))
            if not _finite(point):
                raise ValueError("moment_point must be finite")
            out = {}
            for build in ("balanced", "unbalanced"):
                fx, fy, mz = base_reactions(self.model, q, qd, qdd, build, point=point)
                out[build] = (fx, fy, mz, shaking(fx, fy, mz))
            response.time = t.tolist()
            response.balanced_fx, response.balanced_fy, response.balanced_mz = (
                v.tolist() for v in out["balanced"][:3])
            response.unbalanced_fx, response.unbalanced_fy, response.unbalanced_mz = (
                v.tolist() for v in out["unbalanced"][:3])
            sb, su = out["balanced"][3], out["unbalanced"][3]
            response.balanced_max_force, response.balanced_max_moment = (
                sb.max_force_n, sb.max_moment_nm)
            response.unbalanced_max_force, response.unbalanced_max_moment = (
                su.max_force_n, su.max_moment_nm)
            response.force_reduction = (1 - sb.max_force_n / su.max_force_n
                                        if su.max_force_n > 0 else 0.0)
            response.moment_reduction = (1 - sb.max_moment_nm / su.max_moment_nm
                                         if su.max_moment_nm > 0 else 0.0)
            response.success, response.message = True, ""
        except Exception as exc:
            response.success, response.message = False, f"invalid request: {exc}"
        return response

    # --- topic --------------------------------------------------------------------------
    def _on_joint_states(self, msg: JointState) -> None:
        """Publish end_effector_state for one joint_states message (scalar path, no numpy)."""
        try:
            i1, i2 = (msg.name.index(n) for n in self.joint_names)
            q1, q2 = float(msg.position[i1]), float(msg.position[i2])
            vel = msg.velocity
            qd1 = float(vel[i1]) if len(vel) > i1 else 0.0
            qd2 = float(vel[i2]) if len(vel) > i2 else 0.0
            # joint_states carries no acceleration: difference successive velocities
            stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
            qdd1 = qdd2 = 0.0
            last = self._last
            if last is not None and 0.0 < stamp - last[0] < 0.1:
                dt = stamp - last[0]
                qdd1, qdd2 = (qd1 - last[1]) / dt, (qd2 - last[2]) / dt
            fk = forward_kinematics_sample(self._geometry, q1, q2, qd1, qd2, qdd1, qdd2)
            self._last = (stamp, qd1, qd2)
        except (ValueError, IndexError):
            return  # a message without our joints, non-finite or malformed, is ignored
        # one message object, filled in place (publish() serialises it before returning; z
        # stays 0; why: docs/architecture.md, the data path)
        out = self._out
        out.header = msg.header
        out.position.x, out.position.y = fk.x, fk.y
        out.velocity.x, out.velocity.y = fk.vx, fk.vy
        out.acceleration.x, out.acceleration.y = fk.ax, fk.ay
        out.acceleration_g = math.hypot(fk.ax, fk.ay) / G
        out.theta = [fk.theta1, fk.theta2]
        self._pub.publish(out)


def main(args: list[str] | None = None) -> int:
    argv = sys.argv if args is None else args
    argparse.ArgumentParser(
        prog="kinematics_node",
        description="Serve the Super-B model: kinematics/forward, kinematics/inverse, "
        "kinematics/plan_profile and kinematics/predict_reactions services, and "
        "end_effector_state computed from joint_states. ROS parameters: params "
        "(superb|ds4|FILE), counter_mass_reading (corrected|printed), joint_names "
        "(pass them as --ros-args -p name:=value).",
    ).parse_args(remove_ros_args(argv)[1:])
    with NodeRunner(argv) as runner:
        try:
            runner.add(KinematicsNode())
        except (ParamsError, ParameterError) as exc:
            print(f"kinematics_node: {exc}", file=sys.stderr)
            return 2
        # EventsExecutor (the runner's default): the cheaper executor for 250 Hz joint_states
        runner.spin()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

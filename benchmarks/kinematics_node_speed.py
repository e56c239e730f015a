"""Per-message cost of kinematics_node's joint_states -> end_effector_state path.

Usage: source scripts/env.sh && python benchmarks/kinematics_node_speed.py [--json]
       [--messages N] [--repeats R]

Feeds the same stream of ``--messages`` JointState messages (250 Hz stamps, both actuators
moving inside the workspace) to two callbacks that publish into a list:
- ``vectorised``: the callback on the vectorised model function
  (``kinematics.forward_kinematics`` on 2-element arrays, numpy for q, qd and the qdd estimate);
- ``scalar``: ``KinematicsNode._on_joint_states`` itself (``forward_kinematics_sample``).
Both include the message parsing and filling the EndEffectorState (publishing is not timed;
a last untimed pass records what each path publishes). The
model calls alone are timed too (``model_*``). Figures are microseconds per message, the best of
``--repeats`` interleaved repeats (the machine is shared); ``ratio`` = vectorised / scalar.
``max_abs_diff`` is the largest difference between the two paths' published fields. Goal: the
scalar path at most 40 us a message, 0.01 core at 250 Hz: a fifth of kinematics_node's budget of
0.05 core (issue 23), the rest being DDS and the executor.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import rclpy
from geometry_msgs.msg import Point, Vector3
from sensor_msgs.msg import JointState
from superb_kinematics.kinematics import forward_kinematics, q_from_theta
from superb_kinematics.kinematics_node.node import KinematicsNode
from superb_kinematics.params import ModelParams
from superb_kinematics.profiles import G
from superb_kinematics.scalar_kinematics import forward_kinematics_sample, sample_geometry

from superb_msgs.msg import EndEffectorState


class _Vectorised:
    """The joint_states callback on the vectorised model function (the baseline)."""

    def __init__(self, model: ModelParams, joint_names: tuple[str, str],
                 publish: Callable[[Any], None]) -> None:
        self.model, self.joint_names, self.publish = model, joint_names, publish
        self._last: tuple[float, np.ndarray] | None = None

    def __call__(self, msg: JointState) -> None:
        try:
            idx = [list(msg.name).index(n) for n in self.joint_names]
            q = np.array([msg.position[i] for i in idx], dtype=float)
            qd = np.array([msg.velocity[i] if len(msg.velocity) > i else 0.0 for i in idx])
            if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
                return
            stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
            qdd = np.zeros(2)
            if self._last is not None and 0.0 < stamp - self._last[0] < 0.1:
                qdd = (qd - self._last[1]) / (stamp - self._last[0])
            self._last = (stamp, qd)
            fk = forward_kinematics(self.model, q, qd, qdd)
        except (ValueError, IndexError):
            return
        out = EndEffectorState()
        out.header = msg.header
        out.position = Point(x=float(fk.xy[0]), y=float(fk.xy[1]), z=0.0)
        out.velocity = Vector3(x=float(fk.xy_d[0]), y=float(fk.xy_d[1]), z=0.0)
        out.acceleration = Vector3(x=float(fk.xy_dd[0]), y=float(fk.xy_dd[1]), z=0.0)
        out.acceleration_g = float(np.hypot(*fk.xy_dd) / G)
        out.theta = fk.theta.tolist()
        self.publish(out)


def _stream(model: ModelParams, n: int) -> tuple[list[JointState], np.ndarray, np.ndarray]:
    """n JointState messages at 250 Hz of a two-actuator motion about theta = (45, 135) deg."""
    t = np.arange(n) / 250.0
    th = np.radians(np.stack((45 + 20 * np.sin(2 * np.pi * 1.3 * t),
                              135 + 20 * np.sin(2 * np.pi * 0.7 * t + 1)), -1))
    q = q_from_theta(model, th)
    qd = np.gradient(q, t, axis=0)
    msgs = []
    for i in range(n):
        m = JointState(name=["actuator_1", "actuator_2"], position=q[i].tolist(),
                       velocity=qd[i].tolist())
        m.header.stamp.sec = 100 + int(t[i])
        m.header.stamp.nanosec = round((t[i] - int(t[i])) * 1e9)
        msgs.append(m)
    return msgs, q, qd


def _fields(out: EndEffectorState) -> list[float]:
    return [out.position.x, out.position.y, out.velocity.x, out.velocity.y, out.acceleration.x,
            out.acceleration.y, out.acceleration_g, *out.theta]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--messages", type=int, default=2500, help="messages per repeat")
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    rclpy.init(args=["benchmark", "--ros-args", "--log-level", "warn"])
    try:
        node = KinematicsNode()
        try:
            return _run(node, args)
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown()


def _run(node: KinematicsNode, args: argparse.Namespace) -> int:
    model = node.model
    msgs, q, qd = _stream(model, args.messages)
    sent_scalar: list[list[float]] = []
    sent_vector: list[list[float]] = []
    timing = True  # publish is a no-op while timing, records the fields otherwise

    def publisher(sent: list[list[float]]) -> Callable[[EndEffectorState], None]:
        def publish(out: EndEffectorState) -> None:
            if not timing:
                sent.append(_fields(out))
        return publish

    node._pub = type("Pub", (), {"publish": staticmethod(publisher(sent_scalar))})()
    vectorised = _Vectorised(model, ("actuator_1", "actuator_2"), publisher(sent_vector))
    geo = sample_geometry(model)
    qdd = np.zeros_like(q)
    rows = [tuple(map(float, (*q[i], *qd[i], *qdd[i]))) for i in range(len(q))]

    def run_scalar() -> None:
        node._last = None
        for m in msgs:
            node._on_joint_states(m)

    def run_vector() -> None:
        vectorised._last = None
        for m in msgs:
            vectorised(m)

    def model_scalar() -> None:
        for r in rows:
            forward_kinematics_sample(geo, *r)

    def model_vector() -> None:
        for i in range(len(q)):
            forward_kinematics(model, q[i], qd[i], qdd[i])

    jobs = {"vectorised": run_vector, "scalar": run_scalar,
            "model_vectorised": model_vector, "model_scalar": model_scalar}
    best = dict.fromkeys(jobs, float("inf"))
    for _ in range(args.repeats):
        for name, fn in jobs.items():
            t0 = time.perf_counter()
            fn()
            best[name] = min(best[name], time.perf_counter() - t0)
    timing = False
    run_scalar()
    run_vector()
    if len(sent_scalar) != len(msgs) or len(sent_vector) != len(msgs):
        print("a path dropped messages", file=sys.stderr)
        return 1
    diff = np.abs(np.array(sent_scalar) - np.array(sent_vector)).max()
    per = {k: 1e6 * v / len(msgs) for k, v in best.items()}
    out = {
        "vectorised_us_per_msg": per["vectorised"],
        "scalar_us_per_msg": per["scalar"],
        "ratio": per["vectorised"] / per["scalar"],
        "model_vectorised_us": per["model_vectorised"],
        "model_scalar_us": per["model_scalar"],
        "model_ratio": per["model_vectorised"] / per["model_scalar"],
        "scalar_core_at_250hz": per["scalar"] * 250e-6,
        "vectorised_core_at_250hz": per["vectorised"] * 250e-6,
        "max_abs_diff": float(diff),
        "messages": len(msgs),
        "repeats": args.repeats,
    }
    if args.json:
        print(json.dumps(out))
    else:
        print(f"per message, {len(msgs)} messages, best of {args.repeats}:")
        print(f"  vectorised callback {out['vectorised_us_per_msg']:8.1f} us"
              f"  ({out['vectorised_core_at_250hz']:.4f} core at 250 Hz)")
        print(f"  scalar callback     {out['scalar_us_per_msg']:8.1f} us"
              f"  ({out['scalar_core_at_250hz']:.4f} core at 250 Hz)  ratio {out['ratio']:.1f}")
        print(f"  model call alone: vectorised {out['model_vectorised_us']:.1f} us, scalar "
              f"{out['model_scalar_us']:.2f} us, ratio {out['model_ratio']:.1f}")
        print(f"  largest difference between the published fields: {diff:.2e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

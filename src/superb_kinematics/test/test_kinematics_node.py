"""Node service handlers, called in-process (no DDS traffic needed)."""

import math

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
msgs = pytest.importorskip("superb_msgs.srv")

from superb_kinematics.kinematics_node import KinematicsNode  # noqa: E402

from superb_msgs.msg import ProfileSpec  # noqa: E402


@pytest.fixture(scope="module")
def node():
    rclpy.init()
    n = KinematicsNode()
    yield n
    n.destroy_node()
    rclpy.shutdown()


def test_fk_and_bad_input(node):
    req = msgs.ForwardKinematics.Request()
    req.q = [-0.2961, -2.8267]
    res = node._on_fk(req, msgs.ForwardKinematics.Response())
    assert res.success and abs(res.position.y + 0.4243) < 1e-3
    req.q = [math.nan, 0.0]
    res = node._on_fk(req, msgs.ForwardKinematics.Response())
    assert not res.success and "finite" in res.message


def test_ik_unreachable(node):
    req = msgs.InverseKinematics.Request()
    req.position.x, req.position.y = 0.0, -0.9
    res = node._on_ik(req, msgs.InverseKinematics.Response())
    assert not res.success and "unreachable" in res.message
    req.position.x, req.position.y = 0.0, -0.42
    assert node._on_ik(req, msgs.InverseKinematics.Response()).success


def test_plan_and_predict(node):
    req = msgs.PlanProfile.Request()
    req.spec.mode = ProfileSpec.MODE_SINGLE_ACTUATOR
    req.spec.dof = 2
    req.spec.start_theta = np.radians([45, 150]).tolist()
    req.spec.goal_theta = np.radians([45, 120]).tolist()
    req.spec.peak_tip_accel_g = 1.6
    res = node._on_plan(req, msgs.PlanProfile.Response())
    assert res.success, res.message
    assert res.peak_tip_accel_g == pytest.approx(1.6, rel=0.01)
    pred = msgs.PredictReactions.Request()
    pred.trajectory = res.trajectory
    out = node._on_predict(pred, msgs.PredictReactions.Response())
    assert out.success and 0.9 < out.moment_reduction < 1.0
    req.spec.peak_tip_accel_g = 60.0
    res = node._on_plan(req, msgs.PlanProfile.Response())
    assert not res.success and res.message.split()[0] in ("velocity", "torque")

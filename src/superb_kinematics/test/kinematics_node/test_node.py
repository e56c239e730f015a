"""Node service handlers, called in-process (no DDS traffic needed)."""

import math

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
msgs = pytest.importorskip("superb_msgs.srv")

from superb_kinematics.kinematics_node.node import KinematicsNode  # noqa: E402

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


def test_joint_states_to_end_effector_state(node, monkeypatch):
    """Per message: the scalar path publishes what the vectorised model computes, with the
    acceleration differenced from successive velocities; foreign or non-finite input is dropped."""
    from sensor_msgs.msg import JointState
    from superb_kinematics.kinematics import forward_kinematics, q_from_theta
    from superb_kinematics.profiles import G

    sent = []  # the fields at publish time (the node reuses its message object)

    def publish(out):
        sent.append([out.header.stamp.nanosec, out.position.x, out.position.y, out.position.z,
                     out.velocity.x, out.velocity.y, out.velocity.z, out.acceleration.x,
                     out.acceleration.y, out.acceleration.z, *out.theta, out.acceleration_g])

    monkeypatch.setattr(node, "_pub", type("Pub", (), {"publish": staticmethod(publish)}))
    monkeypatch.setattr(node, "_last", None)
    q = q_from_theta(node.model, np.radians([40.0, 140.0]))

    def js(sec, nanosec, qd, names=("actuator_2", "actuator_1"), position=None):
        msg = JointState(name=list(names), position=position or [q[1], q[0]],
                         velocity=[qd[1], qd[0]])
        msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
        return msg

    node._on_joint_states(js(10, 0, [1.0, -2.0]))
    node._on_joint_states(js(10, 4_000_000, [1.2, -2.1]))
    node._on_joint_states(js(10, 8_000_000, [1.2, -2.1], names=("a", "b")))
    node._on_joint_states(js(10, 8_000_000, [1.2, -2.1], position=[math.nan, 0.0]))
    assert len(sent) == 2
    qdd = (np.array([1.2, -2.1]) - [1.0, -2.0]) / ((10 + 1e-9 * 4_000_000) - (10 + 0.0))
    for got, nanosec, want in zip(sent, (0, 4_000_000),
                                  (forward_kinematics(node.model, q, [1.0, -2.0]),
                                   forward_kinematics(node.model, q, [1.2, -2.1], qdd)),
                                  strict=True):
        assert got[0] == nanosec and got[3] == got[6] == got[9] == 0.0
        np.testing.assert_allclose(
            got[1:], [*want.xy, 0.0, *want.xy_d, 0.0, *want.xy_dd, 0.0, *want.theta,
                      np.hypot(*want.xy_dd) / G], rtol=1e-12, atol=1e-12)
    assert sent[1][-1] > 1.0  # the differenced acceleration, in G

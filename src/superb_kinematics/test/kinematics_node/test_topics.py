"""kinematics_node over real DDS: services answer, bad input is refused, state flows."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sensor_msgs.msg import JointState
from superb_kinematics.kinematics import q_from_theta, tip_position
from superb_kinematics.params import load_params

from superb_msgs.msg import EndEffectorState, ProfileSpec
from superb_msgs.srv import ForwardKinematics, InverseKinematics, PlanProfile, PredictReactions

pytestmark = pytest.mark.topic


def test_services_and_end_effector_state(ros_graph) -> None:
    proc = ros_graph.start("superb_kinematics", "kinematics_node")
    node = ros_graph.node
    params = load_params("superb")
    theta = np.radians([45.0, 135.0])
    q = q_from_theta(params, theta)

    fk = ros_graph.call(node.create_client(ForwardKinematics, "kinematics/forward"),
                        ForwardKinematics.Request(q=q.tolist()))
    assert fk.success
    np.testing.assert_allclose(fk.theta, theta, atol=1e-9)
    np.testing.assert_allclose([fk.position.x, fk.position.y], tip_position(params, theta),
                               atol=1e-9)

    bad = ros_graph.call(node.create_client(ForwardKinematics, "kinematics/forward"),
                         ForwardKinematics.Request(q=[math.nan, 0.0]))
    assert not bad.success and bad.message

    ik_client = node.create_client(InverseKinematics, "kinematics/inverse")
    unreachable = InverseKinematics.Request()
    unreachable.position.y = -5.0
    res = ros_graph.call(ik_client, unreachable)
    assert not res.success and "unreachable" in res.message

    spec = ProfileSpec(mode=ProfileSpec.MODE_SINGLE_ACTUATOR, dof=2, peak_tip_accel_g=1.6,
                       start_theta=np.radians([45.0, 150.0]).tolist(),
                       goal_theta=np.radians([45.0, 120.0]).tolist(), sample_rate=1000.0)
    plan = ros_graph.call(node.create_client(PlanProfile, "kinematics/plan_profile"),
                          PlanProfile.Request(spec=spec))
    assert plan.success, plan.message
    assert abs(plan.peak_tip_accel_g - 1.6) < 0.05
    assert len(plan.trajectory.points) > 100 and 0 < plan.peak_torque < 131.0

    too_far = ProfileSpec(mode=ProfileSpec.MODE_SINGLE_ACTUATOR, dof=2, peak_tip_accel_g=1.6,
                          start_theta=np.radians([45.0, 150.0]).tolist(),
                          goal_theta=np.radians([45.0, 250.0]).tolist())
    refused = ros_graph.call(node.create_client(PlanProfile, "kinematics/plan_profile"),
                             PlanProfile.Request(spec=too_far))
    assert not refused.success and refused.message

    predict = ros_graph.call(
        node.create_client(PredictReactions, "kinematics/predict_reactions"),
        PredictReactions.Request(trajectory=plan.trajectory), timeout=60)
    assert predict.success, predict.message
    assert len(predict.time) == len(plan.trajectory.points)
    assert predict.unbalanced_max_force > 10 * predict.balanced_max_force
    assert 0.9 < predict.force_reduction <= 1.0

    states: list[EndEffectorState] = []
    node.create_subscription(EndEffectorState, "end_effector_state", states.append, 10)
    pub = node.create_publisher(JointState, "joint_states", 10)

    def published_and_received() -> bool:
        msg = JointState(name=["actuator_1", "actuator_2"], position=q.tolist(),
                         velocity=[0.0, 0.0])
        msg.header.stamp = node.get_clock().now().to_msg()
        pub.publish(msg)
        return bool(states)

    ros_graph.wait_until(published_and_received, 20, "an end_effector_state")
    np.testing.assert_allclose([states[-1].position.x, states[-1].position.y],
                               tip_position(params, theta), atol=1e-9)
    assert proc.alive(), "kinematics_node died on input"

    # parameters: the model is read-only, joint_names are validated and take effect at once
    from tests.harness.parameters import set_parameter

    res = set_parameter(ros_graph, "kinematics_node", "params", "ds4")
    assert not res.successful and "read-only" in res.reason
    res = set_parameter(ros_graph, "kinematics_node", "joint_names", ["left"])
    assert not res.successful and "two different, non-empty names" in res.reason
    assert set_parameter(ros_graph, "kinematics_node", "joint_names", ["left", "right"]
                         ).successful
    plan = ros_graph.call(node.create_client(PlanProfile, "kinematics/plan_profile"),
                          PlanProfile.Request(spec=spec))
    assert plan.success and list(plan.trajectory.joint_names) == ["left", "right"]
    theta2 = np.radians([50.0, 140.0])

    def renamed_state_received() -> bool:
        msg = JointState(name=["left", "right"], position=q_from_theta(params, theta2).tolist(),
                         velocity=[0.0, 0.0])
        msg.header.stamp = node.get_clock().now().to_msg()
        pub.publish(msg)
        return bool(states) and abs(states[-1].theta[0] - theta2[0]) < 1e-9

    ros_graph.wait_until(renamed_state_received, 20, "end_effector_state from the new names")


@pytest.mark.parametrize("period", [0.02, 0.0])
def test_every_joint_state_gives_its_end_effector_state_in_order(ros_graph, period) -> None:
    """A burst of joint_states, taken in batches (the drain, joint_states_period) or one by one
    by the executor (0): one end_effector_state each, in the order sent, with its stamp."""
    from rclpy.qos import QoSProfile

    ros_graph.start("superb_kinematics", "kinematics_node",
                    ros_args=["-p", f"joint_states_period:={period}"])
    node = ros_graph.node
    q = q_from_theta(load_params("superb"), np.radians([45.0, 135.0])).tolist()
    states: list[EndEffectorState] = []
    node.create_subscription(EndEffectorState, "end_effector_state", states.append,
                             QoSProfile(depth=200))
    pub = node.create_publisher(JointState, "joint_states", QoSProfile(depth=200))

    def probe_received() -> bool:  # discovery: until one message goes through
        msg = JointState(name=["actuator_1", "actuator_2"], position=q, velocity=[0.0, 0.0])
        pub.publish(msg)
        return bool(states)

    ros_graph.wait_until(probe_received, 20, "a first end_effector_state")
    ros_graph.spin_for(0.2)
    states.clear()
    burst = 40
    for k in range(burst):
        msg = JointState(name=["actuator_1", "actuator_2"], position=q, velocity=[0.0, 0.0])
        msg.header.stamp.sec, msg.header.stamp.nanosec = 100, 1000 * (k + 1)
        pub.publish(msg)
    ros_graph.wait_until(lambda: len(states) >= burst, 20, f"{burst} end_effector_states")
    ros_graph.spin_for(0.2)
    assert [(s.header.stamp.sec, s.header.stamp.nanosec) for s in states] == [
        (100, 1000 * (k + 1)) for k in range(burst)]

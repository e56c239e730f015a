"""Every superb_msgs interface builds, imports and round-trips over DDS between two processes."""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.action import ActionClient
from superb_experiments.interface_probe.node import (
    FEEDBACK_COUNT,
    RELIABLE,
    fill,
    interface_types,
    seeded,
    value_key,
)

EXPECTED = {
    "msg": {"LoadCellBlock", "DriveAxisState", "DriveState", "EndEffectorState", "ProfileSpec",
            "ExperimentSpec", "ExperimentStatus", "RunMetadata", "LoadCellDisplayStatus"},
    "srv": {"ForwardKinematics", "InverseKinematics", "PlanProfile", "PredictReactions", "Tare",
            "DriveCommand", "SetAxisLock", "StartRecording", "StopRecording"},
    "action": {"RunProfile", "RunExperiment"},
}


@pytest.mark.parametrize("kind", sorted(EXPECTED))
def test_every_interface_is_built_and_importable(kind: str) -> None:
    types = interface_types(kind)
    assert set(types) == EXPECTED[kind]
    for t in types.values():
        parts = [t] if kind == "msg" else (
            [t.Request, t.Response] if kind == "srv" else [t.Goal, t.Result, t.Feedback]
        )
        for part in parts:
            instance = fill(part(), np.random.default_rng(1))
            assert instance == fill(part(), np.random.default_rng(1))
            assert instance != part()  # the filler really sets fields


def test_seeded_fill_depends_on_the_request_values() -> None:
    from superb_msgs.srv import Tare

    a, b = Tare.Request(duration=1.0), Tare.Request(duration=2.0)
    assert seeded(Tare.Response, value_key(a)) == seeded(Tare.Response, value_key(a))
    assert seeded(Tare.Response, value_key(a)) != seeded(Tare.Response, value_key(b))


@pytest.mark.topic
def test_probe_check_process_round_trips_everything(ros_graph) -> None:
    ros_graph.start("superb_experiments", "interface_probe", "serve")
    result = ros_graph.run("superb_experiments", "interface_probe", "check", "--timeout", "20",
                           timeout=240)
    total = sum(len(v) for v in EXPECTED.values())
    assert result.returncode == 0, result.stdout + result.stderr
    assert f"{total} interfaces passed, 0 failed" in result.stdout


@pytest.mark.topic
def test_loadcell_block_with_numpy_payload_round_trips(ros_graph) -> None:
    from superb_msgs.msg import LoadCellBlock

    ros_graph.start("superb_experiments", "interface_probe", "serve")
    node = ros_graph.node
    received: list[LoadCellBlock] = []
    node.create_subscription(LoadCellBlock, "probe/msg/LoadCellBlock/echo", received.append,
                             RELIABLE)
    pub = node.create_publisher(LoadCellBlock, "probe/msg/LoadCellBlock", RELIABLE)
    n = 100
    msg = LoadCellBlock(first_sample_index=123_456_789, sample_rate=10_000.0, sample_count=n)
    msg.raw_counts = np.arange(3 * n, dtype=np.int32) - 150
    msg.fx = np.linspace(-44.5, 44.5, n, dtype=np.float32)
    msg.saturation = np.zeros(n, dtype=np.uint8)
    ros_graph.wait_until(lambda: pub.get_subscription_count() > 0, 20, "the echo subscriber")
    ros_graph.wait_until(lambda: node.count_publishers("/probe/msg/LoadCellBlock/echo") > 0, 20,
                         "the echo publisher")

    def echoed() -> bool:
        if not received:
            pub.publish(msg)
        return bool(received)

    ros_graph.wait_until(echoed, 20, "the echoed block")
    assert received[0] == msg
    np.testing.assert_array_equal(np.asarray(received[0].raw_counts), np.asarray(msg.raw_counts))


@pytest.mark.topic
def test_service_call_and_action_with_feedback_from_the_test_process(ros_graph) -> None:
    from superb_msgs.action import RunProfile
    from superb_msgs.srv import PlanProfile

    ros_graph.start("superb_experiments", "interface_probe", "serve")
    node = ros_graph.node

    client = node.create_client(PlanProfile, "probe/srv/PlanProfile")
    request = PlanProfile.Request()
    request.spec.dof = 2
    request.spec.peak_tip_accel_g = 3.1
    response = ros_graph.call(client, request)
    assert response == seeded(PlanProfile.Response, value_key(request))

    action = ActionClient(node, RunProfile, "probe/action/RunProfile")
    ros_graph.wait_for_action_server(action)
    goal = RunProfile.Goal()
    goal.trajectory.joint_names = ["actuator_1"]
    feedback: list[RunProfile.Feedback] = []
    handle = ros_graph.wait_future(
        action.send_goal_async(goal, feedback_callback=lambda f: feedback.append(f.feedback)),
        20, "goal acceptance")
    assert handle.accepted
    result = ros_graph.wait_future(handle.get_result_async(), 20, "the action result")
    assert result.result == seeded(RunProfile.Result, value_key(goal))
    expected_feedback = [seeded(RunProfile.Feedback, value_key(goal), i + 1)
                         for i in range(FEEDBACK_COUNT)]
    assert feedback and all(f in expected_feedback for f in feedback)

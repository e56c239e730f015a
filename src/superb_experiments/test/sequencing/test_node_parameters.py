"""The sequencer's parameters over DDS: a timeout changed at run time is used by the next run's
preflight; values out of range and read-only parameters are refused with the reason.

No simulated rig: the test node stands in for drive_node (drive/state every 1.5 s, longer than
the default drive_timeout of 0.5 s), loadcell_node (blocks at 20 Hz) and the recorder (its
start service exists; the runs never get that far)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest
from rclpy.action import ActionClient
from superb_experiments.sequencing.run_experiment import spec_msg
from superb_experiments.sequencing.spec import THESIS_GOAL_DEG, THESIS_START_DEG, Experiment

from superb_msgs.action import RunExperiment
from superb_msgs.msg import DriveAxisState, DriveState, LoadCellBlock
from superb_msgs.srv import StartRecording
from tests.harness.parameters import get_parameter, set_parameter

pytestmark = pytest.mark.topic

DRIVE_STATE_PERIOD = 1.5  # s


class StandIns:
    """drive/state (every DRIVE_STATE_PERIOD s), loadcell/blocks (20 Hz) and recorder/start
    from the test node, while the test spins."""

    def __init__(self, node: Any) -> None:
        self.node = node
        self.drive_pub = node.create_publisher(DriveState, "drive/state", 10)
        self.block_pub = node.create_publisher(LoadCellBlock, "loadcell/blocks", 100)
        node.create_service(StartRecording, "recorder/start", lambda _req, res: res)
        self.blocks = 0
        self.simulated_bus = True  # drive/state simulated_bus
        node.create_timer(DRIVE_STATE_PERIOD, self._drive_state)
        node.create_timer(0.05, self._block)
        self._drive_state()

    def _drive_state(self) -> None:
        msg = DriveState(armed=True, axes=[
            DriveAxisState(joint_name=n, node_id=k, state="OPERATION_ENABLED", enabled=True,
                           heartbeat_ok=True) for k, n in enumerate(("actuator_1", "actuator_2"),
                                                                    start=1)],
                         simulated_bus=self.simulated_bus)
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self.drive_pub.publish(msg)

    def _block(self) -> None:
        msg = LoadCellBlock(first_sample_index=100 * self.blocks, sample_rate=10_000.0,
                            sample_count=100)
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self.block_pub.publish(msg)
        self.blocks += 1


def experiment(run_id: str) -> Experiment:
    return Experiment(campaign="params", run_id=run_id, dof=2, build="balanced",
                      start_theta=tuple(math.radians(x) for x in THESIS_START_DEG[2]),
                      goal_theta=tuple(math.radians(x) for x in THESIS_GOAL_DEG[2]),
                      peak_tip_accel_g=1.6)


def run(ros_graph: Any, client: ActionClient, exp: Experiment, cancel_when: str | None = None
        ) -> tuple[Any, list[str]]:
    """Send ``exp``; cancel it once the feedback shows ``cancel_when``; (result, states)."""
    states: list[str] = []
    handle = ros_graph.wait_future(client.send_goal_async(
        RunExperiment.Goal(spec=spec_msg(exp)),
        feedback_callback=lambda f: states.append(f.feedback.state)), 20, "goal accepted")
    assert handle.accepted
    result = handle.get_result_async()
    if cancel_when is not None:
        ros_graph.wait_until(lambda: result.done() or cancel_when in states, 60,
                             f"state {cancel_when}")
        handle.cancel_goal_async()
    return ros_graph.wait_future(result, 60, "experiment result").result, states


def test_a_timeout_changed_at_run_time_is_used_by_the_next_preflight(ros_graph: Any,
                                                                    tmp_bags: Path) -> None:
    ros_graph.start("superb_experiments", "sequencer", ros_args=[
        "-p", f"bags_root:={tmp_bags}", "-p", "min_free_mb:=0.0",
        # a preflight long enough to see drive/state age past drive_timeout between two messages
        "-p", f"preflight_window:={DRIVE_STATE_PERIOD + 1.0}", "-p", "loadcell_timeout:=3.0"])
    StandIns(ros_graph.node)
    client = ActionClient(ros_graph.node, RunExperiment, "experiment/run")
    ros_graph.wait_for_action_server(client, timeout=60)
    result, states = run(ros_graph, client, experiment("slow-drive-state"))
    assert not result.success
    assert "drive_node lost: no drive/state for" in result.message, result.message
    assert "MOVING_TO_START" not in states
    # refused with the reason, nothing changed
    refused = set_parameter(ros_graph, "sequencer", "drive_timeout", 100.0)
    assert not refused.successful and "out of range" in refused.reason
    refused = set_parameter(ros_graph, "sequencer", "model_params", "ds4")
    assert not refused.successful and "read-only" in refused.reason
    assert get_parameter(ros_graph, "sequencer", "drive_timeout") == 0.5
    # a drive_timeout longer than the drive/state period: the next preflight passes
    assert set_parameter(ros_graph, "sequencer", "drive_timeout",
                         DRIVE_STATE_PERIOD + 3.0).successful
    result, states = run(ros_graph, client, experiment("patient"), cancel_when="MOVING_TO_START")
    assert "MOVING_TO_START" in states, (states, result.message)
    assert not result.success and "drive_node lost" not in result.message, result.message


def test_auto_confirm_locks_only_on_a_simulated_bus(ros_graph: Any, tmp_bags: Path) -> None:
    """drive/state says the drive bus is not simulated: a run with auto_confirm_locks (set at
    start-up) is refused in its preflight, and a change to true at run time is refused, both
    with the reason; once drive/state says simulated, the change is accepted."""
    ros_graph.start("superb_experiments", "sequencer", ros_args=[
        "-p", f"bags_root:={tmp_bags}", "-p", "min_free_mb:=0.0", "-p", "auto_confirm_locks:=true",
        "-p", f"drive_timeout:={DRIVE_STATE_PERIOD + 3.0}", "-p", "loadcell_timeout:=3.0"])
    stand_ins = StandIns(ros_graph.node)
    stand_ins.simulated_bus = False
    stand_ins._drive_state()
    client = ActionClient(ros_graph.node, RunExperiment, "experiment/run")
    ros_graph.wait_for_action_server(client, timeout=60)
    result, states = run(ros_graph, client, experiment("auto-confirm-real-bus"))
    assert not result.success
    assert result.message.startswith("refused: auto_confirm_locks is simulation only"), \
        result.message
    assert "MOVING_TO_START" not in states and "LOCKING" not in states
    assert set_parameter(ros_graph, "sequencer", "auto_confirm_locks", False).successful
    refused = set_parameter(ros_graph, "sequencer", "auto_confirm_locks", True)
    assert not refused.successful
    assert "auto_confirm_locks is simulation only" in refused.reason, refused.reason
    assert "not simulated" in refused.reason
    assert get_parameter(ros_graph, "sequencer", "auto_confirm_locks") is False
    stand_ins.simulated_bus = True
    stand_ins._drive_state()
    ros_graph.wait_until(lambda: set_parameter(ros_graph, "sequencer", "auto_confirm_locks",
                                               True).successful, 10.0,
                         "auto_confirm_locks accepted once drive/state says simulated")

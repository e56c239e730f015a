"""The experiment sequencer node: action server ``experiment/run`` (superb_msgs/RunExperiment).

Thin ROS shell around ``sequencing.core.ExperimentRunner``, on the rig of ``ros_rig.RosRig``
(its parameters: ``parameters``). Profiles are planned in-process with superb_kinematics (see
sequencing/planner.py). One experiment at a time; the run executes in an executor thread and
blocks on futures, the other threads keep receiving. Progress goes to the action feedback and
to ``experiment/status``.
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.utilities import remove_ros_args

from superb_common import NodeParameters, NodeRunner, SpinThread, make_executor
from superb_experiments.sequencing.core import ExperimentRunner
from superb_experiments.sequencing.parameters import (
    parameter_table,
    sequencer_config,
    slow_move_limits,
)
from superb_experiments.sequencing.planner import Planner
from superb_experiments.sequencing.rig import (
    Progress,
    State,
    auto_confirm_refusal,
)
from superb_experiments.sequencing.ros_rig import RosRig, experiment_from_msg
from superb_experiments.sequencing.spec import Experiment
from superb_msgs.action import RunExperiment
from superb_msgs.msg import (
    ExperimentStatus,
)


class TopicMonitor:
    """A node ``sequencer_monitor`` for the sequencer's subscriptions, spun by its own
    EventsExecutor thread.

    loadcell/blocks arrive at 100 Hz; on the sequencer's MultiThreadedExecutor (needed for the
    blocking service calls of a run) every message cost about 2 ms of CPU, a quarter of a core
    in total, on a 2-core machine that also runs the simulated rig. The EventsExecutor costs a
    fraction of that; the callbacks only update snapshots under a lock.
    """

    def __init__(self) -> None:
        self.node = Node("sequencer_monitor")
        executor = make_executor("events")
        executor.add_node(self.node)
        self._spinner = SpinThread(executor, "sequencer-monitor").start()

    def close(self) -> None:
        self._spinner.close()
        self.node.destroy_node()


class Sequencer(Node):
    """Action server experiment/run; one experiment at a time."""

    def __init__(self, monitor: Node | None = None) -> None:
        super().__init__("sequencer")
        root = Path(os.environ.get("SUPERB_ROOT") or os.getcwd()) / "bags"
        self.params = NodeParameters(self)
        p = self.params.declare_all(parameter_table(root))
        self.config = sequencer_config(p)
        self.planner = Planner(str(p["model_params"]), slow_move_limits(p))
        bags_root = p["bags_root"]
        self.group = ReentrantCallbackGroup()
        self.rig = RosRig(self, self.group, Path(str(bags_root)), monitor)
        # (start-up values pass: drive/state says later whether the bus is simulated, and a run
        # with auto_confirm_locks is refused in its preflight when it is not)
        self._started = False
        self.params.on_change(self._apply_parameters, self._check_parameters)
        self._started = True
        self.status_pub = self.create_publisher(ExperimentStatus, "experiment/status", 10)
        self._busy = threading.Lock()
        self.shutting_down = False
        self._last_fb = 0.0
        self._last_state = ""
        self.server = ActionServer(
            self, RunExperiment, "experiment/run", execute_callback=self._execute,
            goal_callback=self._on_goal, cancel_callback=lambda _g: CancelResponse.ACCEPT,
            callback_group=self.group)
        self.get_logger().info(
            f"sequencer ready (auto_confirm_locks={self.config.auto_confirm_locks}, "
            f"model {self.planner.params.name})")

    def _check_parameters(self, values: Mapping[str, Any], changed: Any) -> str | None:
        """A run-time change of ``auto_confirm_locks`` to true is refused unless the newest
        drive/state says the drive bus is simulated."""
        if self._started and "auto_confirm_locks" in changed and values["auto_confirm_locks"]:
            return auto_confirm_refusal(self.rig.drive_state())
        return None

    def _apply_parameters(self, values: Mapping[str, Any], _changed: Any) -> None:
        """From the next experiment on: each run takes ``self.config`` and ``self.planner`` when
        it starts (a running one keeps its own)."""
        self.config = sequencer_config(values)
        self.planner = Planner(self.planner.params, slow_move_limits(values))
        self.rig.bags_root = Path(str(values["bags_root"]))

    def busy(self) -> bool:
        return self._busy.locked()

    def _on_goal(self, _goal: Any) -> GoalResponse:
        if self._busy.locked() or self.shutting_down:
            self.get_logger().warn("goal rejected: an experiment is running")
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def _status(self, exp: Experiment, p: Progress, goal_handle: Any) -> None:
        now = time.monotonic()
        if p.state.value == self._last_state and now - self._last_fb < 0.1 and p.progress < 1:
            return
        self._last_fb, self._last_state = now, p.state.value
        msg = ExperimentStatus(campaign=exp.campaign, run_id=exp.run_id, state=p.state.value,
                               repetition=p.repetition, repetitions=p.repetitions,
                               progress=float(p.progress), message=p.message)
        msg.header.stamp = self.get_clock().now().to_msg()
        self.status_pub.publish(msg)
        goal_handle.publish_feedback(RunExperiment.Feedback(
            state=p.state.value, repetition=p.repetition, progress=float(p.progress),
            message=p.message))

    def _execute(self, goal_handle: Any) -> RunExperiment.Result:
        result = RunExperiment.Result()
        if not self._busy.acquire(blocking=False):
            goal_handle.abort()
            result.message = "another experiment is running"
            return result
        try:
            try:
                exp = experiment_from_msg(goal_handle.request.spec)
            except ValueError as exc:
                goal_handle.abort()
                result.message = f"refused: {exc}"
                return result
            self.get_logger().info(f"experiment {exp.campaign}/{exp.run_id}: dof {exp.dof} "
                                   f"{exp.kind} {exp.build} x{exp.repetitions}")
            self._last_state = ""
            runner = ExperimentRunner(
                self.rig, self.planner, self.config,
                feedback=lambda p: self._status(exp, p, goal_handle),
                cancelled=lambda: goal_handle.is_cancel_requested or self.shutting_down,
                extra_metadata=self.rig.simulated_plant)
            out = runner.run(exp)
            result.success, result.message = out.success, out.message
            result.bag_paths, result.repetitions_done = out.bag_paths, out.repetitions_done
            # (rclpy fixes a call site's severity at its first call: two separate calls)
            if out.success:
                self.get_logger().info(f"experiment {exp.campaign}/{exp.run_id}: {out.message}")
            else:
                self.get_logger().error(f"experiment {exp.campaign}/{exp.run_id}: {out.message}")
            if out.success:
                goal_handle.succeed()
            elif goal_handle.is_cancel_requested and out.message == "aborted: cancelled":
                goal_handle.canceled()
            else:
                goal_handle.abort()
            return result
        finally:
            self._busy.release()
            idle = ExperimentStatus(state=State.IDLE.value)
            idle.header.stamp = self.get_clock().now().to_msg()
            self.status_pub.publish(idle)


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv if argv is None else argv)
    parser = argparse.ArgumentParser(
        prog="sequencer", description="Action server experiment/run (superb_msgs/RunExperiment):"
        " preflight, move to start, lock, tare, record, run, settle, unlock. Parameters: "
        "auto_confirm_locks (simulation), model_params, bags_root, timeouts (see "
        "docs/experiments.md).")
    parser.parse_args(remove_ros_args(argv)[1:])
    # a second signal does not cut the safe abort of a running experiment short
    with NodeRunner(argv, executor="multi", num_threads=4,
                    raise_on_second_sigint=False) as runner:
        monitor = TopicMonitor()
        runner.at_exit(monitor.close)
        node = runner.add(Sequencer(monitor.node))
        runner.spin()
        # a running experiment aborts safely (quick stop, bag closed) before the node goes
        node.shutting_down = True
        runner.spin_until(lambda: not node.busy(), 15.0, period=0.1)
    return 0


if __name__ == "__main__":
    sys.exit(main())

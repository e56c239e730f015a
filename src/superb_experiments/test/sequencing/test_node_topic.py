"""Topic-level test of the sequencer on the simulated rig (sim_rig + kinematics_node + recorder).

One graph (CPU is scarce): a two-repetition run (two bags holding gap-free load-cell blocks,
joint states, drive state, end-effector state and the metadata), then a sweep cancelled
mid-motion (quick stop, bag closed with "aborted: cancelled"), then a limit violation refused
before any motion.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any

import pytest
import yaml
from rclpy.action import ActionClient
from superb_experiments.recording.reader import open_run
from superb_experiments.sequencing.run_experiment import spec_msg
from superb_experiments.sequencing.spec import (
    CENTRE_DEG,
    THESIS_GOAL_DEG,
    THESIS_START_DEG,
    Experiment,
)

from superb_msgs.action import RunExperiment
from superb_msgs.msg import DriveState
from tests.harness.sim_graph import start_sim_graph

# Whole experiments on the simulated rig (docs/testing.md, marker sim_e2e): in the default run.
pytestmark = [pytest.mark.topic, pytest.mark.sim_e2e]

REQUIRED = ("/loadcell/blocks", "/joint_states", "/drive/state", "/end_effector_state",
            "/experiment/metadata")


def start_graph(ros_graph: Any, bags: Path) -> None:
    start_sim_graph(ros_graph, bags)


def profile(run_id: str, dof: int = 2, g: float = 1.6, **kw: Any) -> Experiment:
    return Experiment(
        campaign="topic", run_id=run_id, dof=dof, build="balanced",
        start_theta=tuple(math.radians(x) for x in THESIS_START_DEG[dof]),
        goal_theta=tuple(math.radians(x) for x in THESIS_GOAL_DEG[dof]),
        peak_tip_accel_g=g, settle_time=0.3, **kw)


def check_bag(path: Path, expect_reason: str) -> dict[str, Any]:
    with open_run(path, required_topics=REQUIRED) as reader:
        meta = reader.run_metadata
        blocks = [m for _t, m in reader.read("/loadcell/blocks")]
        n_states = sum(1 for _ in reader.read("/drive/state"))
    assert meta["stop_reason"] == expect_reason
    assert sum(int(b.gap_before) for b in blocks) == 0
    for a, b in itertools.pairwise(blocks):  # contiguous: no block lost either
        assert b.first_sample_index == a.first_sample_index + a.sample_count
    assert len(blocks) >= 50 and n_states >= 10
    return meta


class Runner:
    """Sends experiments to the sequencer of the graph and collects the feedback."""

    def __init__(self, ros_graph: Any) -> None:
        self.g = ros_graph
        self.client = ActionClient(ros_graph.node, RunExperiment, "experiment/run")
        ros_graph.wait_for_action_server(self.client, timeout=60)
        self.feedback: list[Any] = []

    def send(self, exp: Experiment, cancel_when: str | None = None, timeout: float = 90.0) -> Any:
        self.feedback.clear()
        fut = self.client.send_goal_async(
            RunExperiment.Goal(spec=spec_msg(exp)),
            feedback_callback=lambda f: self.feedback.append(f.feedback))
        handle = self.g.wait_future(fut, 20, "goal accepted")
        assert handle.accepted
        res_fut = handle.get_result_async()
        if cancel_when is not None:
            self.g.wait_until(
                lambda: res_fut.done() or any(f.state == cancel_when for f in self.feedback),
                60, f"state {cancel_when}")
            assert not res_fut.done(), f"ended before {cancel_when}: {res_fut.result().result}"
            self.g.spin_for(0.3)
            handle.cancel_goal_async()
        return self.g.wait_future(res_fut, timeout, "experiment result").result


def test_full_run_with_repetitions(ros_graph: Any, tmp_bags: Path) -> None:
    start_graph(ros_graph, tmp_bags)
    runner = Runner(ros_graph)
    res = runner.send(profile("rep", repetitions=2))
    assert res.success, res.message
    assert res.repetitions_done == 2
    assert [Path(p).name for p in res.bag_paths] == ["rep-r01", "rep-r02"]
    states = [f.state for f in runner.feedback]
    for s in ("PREFLIGHT", "LOCKING", "TARING", "RECORDING", "RUNNING", "SETTLING", "DONE"):
        assert s in states
    for k, path in enumerate(res.bag_paths, start=1):
        meta = check_bag(Path(path), "completed")
        run = meta["run"]
        assert run["dof"] == 2 and run["build"] == "balanced" and run["kind"] == "profile"
        assert run["repetition"] == k and run["peak_tip_accel_g"] == 1.6
        with open_run(Path(path)) as reader:
            md = [m for _t, m in reader.read("/experiment/metadata")]
            js = [m for _t, m in reader.read("/joint_states")]
        assert yaml.safe_load(md[0].metadata_yaml)["run"]["locked_joint"] == "actuator_1"
        # the profile was run: actuator 2 went from the start to the goal pose, 1 stayed
        q = [m.position for m in js]
        assert max(p[1] for p in q) - min(p[1] for p in q) > 0.3
        assert max(p[0] for p in q) - min(p[0] for p in q) < 0.005


def test_refusal_then_cancel_mid_profile(ros_graph: Any, tmp_bags: Path) -> None:
    start_graph(ros_graph, tmp_bags)
    runner = Runner(ros_graph)
    node = ros_graph.node
    last: list[DriveState] = []
    node.create_subscription(DriveState, "drive/state", last.append, 10)
    ros_graph.wait_until(lambda: len(last) >= 3, 30, "drive/state")

    # a limit violation is refused before any motion (the rig does not move, no bag)
    q_before = [a.position for a in last[-1].axes]
    res = runner.send(profile("too-fast", dof=1, g=40.0))
    assert not res.success and res.message.startswith("refused") and "torque" in res.message
    assert res.bag_paths == [] and not (tmp_bags / "topic" / "too-fast").exists()
    n = len(last)
    ros_graph.wait_until(lambda: len(last) > n, 10, "a fresh drive/state")
    assert [a.position for a in last[-1].axes] == pytest.approx(q_before, abs=1e-4)

    # a sweep cancelled mid-motion: quick stop, bag closed with the reason
    sweep = Experiment(campaign="topic", run_id="sweep-cancel", dof=1, kind="sweep",
                       start_theta=tuple(math.radians(x) for x in CENTRE_DEG), chirp_f0=10,
                       chirp_f1=100, chirp_duration=6.0, chirp_amplitude=1e-4, settle_time=0.2)
    res = runner.send(sweep, cancel_when="RUNNING")
    assert not res.success and res.message == "aborted: cancelled"
    assert len(res.bag_paths) == 1
    check_bag(Path(res.bag_paths[0]), "aborted: cancelled")
    # the quick stop holds: no profile running and the rig at rest soon after
    ros_graph.wait_until(lambda: not last[-1].running_profile
                         and all(abs(a.velocity) < 0.05 for a in last[-1].axes), 5,
                         "the rig stopped after the cancel")

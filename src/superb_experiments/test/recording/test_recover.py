"""SIGKILL mid-run: the bag stays readable, recover_bag makes it whole, loss <= 1 s."""

from __future__ import annotations

import json
import signal
import time
from pathlib import Path

import pytest
from superb_experiments.recording.reader import open_run
from superb_experiments.recording.recover import recover

from tests.harness.recorder_topics import (
    committed,
    recorder_session,
    run_yaml,
    start_req,
)

BLOCKS = "/loadcell/blocks"


@pytest.mark.topic
def test_sigkill_mid_run_keeps_data_up_to_one_second_before(ros_graph, tmp_bags: Path) -> None:
    session = recorder_session(ros_graph, tmp_bags, "-p", "segment_duration:=0.5")
    rec, rig, start = session.process, session.rig, session.start
    res = ros_graph.call(start, start_req("crash", "run1", "note: killed on purpose\n"))
    assert res.success, res.message
    run_dir = Path(res.bag_path)
    rig.running = True
    ros_graph.wait_until(lambda: committed(run_dir, BLOCKS) >= 120, 30, "1.2 s committed")
    mark = rig.sent
    ros_graph.wait_until(lambda: rig.sent >= mark + 37, 10, "0.37 s more published")
    sent_at_kill = rig.sent
    t_kill = time.time_ns()
    rec.expected_exit = True
    rec.send_signal(signal.SIGKILL)
    rec.wait(10)
    rig.running = False

    # readable as is, before any recovery (metadata.yaml lists the complete segments)
    with open_run(run_dir, required_topics=[BLOCKS]) as run:
        before = [m.first_sample_index for _, m in run.read(BLOCKS)]
        assert not run.complete
    assert before == [100 * i for i in range(len(before))]

    result = ros_graph.run("superb_experiments", "recover_bag", str(run_dir), "--json")
    assert result.returncode == 0, result.stdout + result.stderr
    report = json.loads(result.stdout)
    assert report["stop_reason"].startswith("crashed")
    assert any("incomplete segment" in d["why"] for d in report["dropped"])
    with open_run(run_dir, required_topics=[BLOCKS, "/joint_states"]) as run:
        stamps = [(t, m) for t, m in run.read(BLOCKS)]
        metas = [m for _, m in run.read("experiment/metadata")]
        assert not run.complete  # recovered runs say they crashed
    indices = [m.first_sample_index for _, m in stamps]
    assert indices == before, "recovery must keep exactly the complete segments"
    lost_blocks = sent_at_kill - len(indices)
    last_stamp = stamps[-1][1].header.stamp
    lost_s = (t_kill - (last_stamp.sec * 10**9 + last_stamp.nanosec)) / 1e9
    print(f"SIGKILL loss: {lost_blocks} blocks = {lost_blocks / 100:.2f} s; last kept sample "
          f"stamped {lost_s:.3f} s before the kill")
    assert lost_blocks <= 100, f"lost {lost_blocks} blocks (> 1 s) at SIGKILL"
    assert lost_s <= 1.0
    assert metas[0].stop_reason == "" and metas[-1].stop_reason.startswith("crashed")
    meta = run_yaml(run_dir)
    assert meta["stop_reason"].startswith("crashed")
    assert meta["run"] == {"note": "killed on purpose"}
    assert meta["message_counts"][BLOCKS] == len(indices)
    # idempotent: a second recovery changes nothing
    again = recover(run_dir)
    assert again.topics[BLOCKS] == len(indices) and again.stop_reason == report["stop_reason"]

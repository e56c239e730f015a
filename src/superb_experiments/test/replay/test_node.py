"""Replay: record -> replay -> record gives the same messages (by value), with timing and /clock."""

from __future__ import annotations

from pathlib import Path

import pytest
from superb_experiments.recording.reader import open_run

from tests.harness.recorder_topics import (
    FakeRig,
    committed,
    recorder_clients,
    start_req,
    stop_req,
    values_equal,
    wait_recorder_subscribed,
)

BLOCKS = "/loadcell/blocks"
COMPARED = [BLOCKS, "/joint_states", "/drive/state", "/loadcell/wrench", "/diagnostics"]


def read_all(run_dir: Path) -> dict[str, list]:
    with open_run(run_dir, required_topics=COMPARED) as run:
        out = {t: [(ts, m) for ts, m in run.read(t)] for t in COMPARED}
    return out


def test_value_comparison_sees_differences() -> None:
    from superb_experiments.recording.reader import run_typestore

    from tests.harness.recorder_topics import values_equal

    ts = run_typestore()
    point = ts.types["geometry_msgs/msg/Point"]
    assert values_equal(point(x=1.0, y=2.0, z=3.0), point(x=1.0, y=2.0, z=3.0)) is None
    assert "msg.y" in values_equal(point(x=1.0, y=2.0, z=3.0), point(x=1.0, y=2.5, z=3.0))


def test_replay_rejects_bad_input(tmp_path: Path) -> None:
    from superb_experiments.replay.node import main

    assert main(["replay", str(tmp_path / "missing")]) == 1
    with pytest.raises(SystemExit):
        main(["replay", str(tmp_path), "--rate", "0"])


@pytest.mark.topic
def test_record_replay_record_round_trip(ros_graph, tmp_bags: Path) -> None:
    from rosgraph_msgs.msg import Clock

    ros_graph.start("superb_experiments", "recorder", ros_args=["-p", f"bags_root:={tmp_bags}"])
    node = ros_graph.node
    rig = FakeRig(node)
    start, stop = recorder_clients(node)
    wait_recorder_subscribed(ros_graph, rig)
    res = ros_graph.call(start, start_req("rt", "original"))
    assert res.success, res.message
    original = Path(res.bag_path)
    rig.running = True
    ros_graph.wait_until(lambda: rig.sent >= 150, 30, "1.5 s of rig data")
    rig.running = False
    sent = rig.sent
    ros_graph.wait_until(lambda: committed(original, BLOCKS) >= sent, 20, "original committed")
    assert ros_graph.call(stop, stop_req("completed")).success
    for pub in rig.publishers:  # the replay must be the only publisher now
        node.destroy_publisher(pub)
    rig.timer.cancel()

    res = ros_graph.call(start, start_req("rt", "replayed"))
    assert res.success, res.message
    replayed = Path(res.bag_path)
    clocks: list[int] = []
    node.create_subscription(Clock, "/clock", lambda m: clocks.append(
        m.clock.sec * 10**9 + m.clock.nanosec), 100)
    player = ros_graph.start("superb_experiments", "replay", str(original), "--rate", "2",
                             "--clock", "--wait-subscribers", "20")
    ros_graph.wait_until(lambda: not player.alive(), 60, "replay to finish")
    assert player.popen.returncode == 0, player.log_text()
    assert "replayed" in player.log_text()
    ros_graph.wait_until(lambda: committed(replayed, BLOCKS) >= sent, 20, "replay committed")
    assert ros_graph.call(stop, stop_req("completed")).success

    a, b = read_all(original), read_all(replayed)
    for topic in COMPARED:
        assert len(b[topic]) == len(a[topic]), topic
        for k, ((_, ma), (_, mb)) in enumerate(zip(a[topic], b[topic], strict=True)):
            diff = values_equal(ma, mb, f"{topic}[{k}]")
            assert diff is None, diff
    # timing: the replayed span is the original span / rate (loose: 2 shared cores)
    span_a = (a[BLOCKS][-1][0] - a[BLOCKS][0][0]) / 1e9
    span_b = (b[BLOCKS][-1][0] - b[BLOCKS][0][0]) / 1e9
    assert span_b == pytest.approx(span_a / 2, rel=0.3), (span_a, span_b)
    # /clock followed the bag's time, monotonically, within its range
    assert len(clocks) > 10
    assert clocks == sorted(clocks)
    with open_run(original) as run:
        t_start, t_end = run.start_time, run.end_time
    assert t_start <= clocks[0] <= a[BLOCKS][0][0] and a[BLOCKS][-1][0] <= clocks[-1] < t_end

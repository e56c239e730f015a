"""A stop waits for messages still in flight: late joint states end up in the bag."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore
from superb_experiments.recording.drain import StopDrain, header_stamp_ns, message_has_header
from superb_experiments.recording.reader import open_run

from tests.harness.recorder_topics import (
    qos_reliable,
    recorder_clients,
    run_yaml,
    start_req,
    stop_req,
)

STORE = get_typestore(Stores.ROS2_JAZZY)


def _joint_bytes(sec: int, nanosec: int) -> bytes:
    T = STORE.types
    msg = T["sensor_msgs/msg/JointState"](
        header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](
            sec=sec, nanosec=nanosec), frame_id=""),
        name=["actuator_1"], position=np.array([1.0]), velocity=np.zeros(0),
        effort=np.zeros(0))
    return bytes(STORE.serialize_cdr(msg, "sensor_msgs/msg/JointState"))


def test_header_stamp_of_raw_cdr() -> None:
    assert message_has_header(STORE, "sensor_msgs/msg/JointState")
    assert not message_has_header(STORE, "std_msgs/msg/String")
    assert header_stamp_ns(_joint_bytes(12, 345)) == 12_000_000_345
    assert header_stamp_ns(b"\x00\x01") is None


def test_stop_drain_waits_for_a_message_from_after_the_stop() -> None:
    now = [0.0]
    drain = StopDrain(stop_ns=10_000_000_000, timeout_s=2.0, clock=lambda: now[0])
    drain.wait_for("/joint_states", by_stamp=True)
    drain.wait_for("/foo", by_stamp=False)
    drain.skip("/diagnostics", "excluded")
    # a late message stamped before the stop does not end the wait, even received after it
    drain.observe("/joint_states", _joint_bytes(9, 900_000_000), receive_ns=10_800_000_000)
    assert not drain.complete
    now[0] = 0.9
    drain.observe("/joint_states", _joint_bytes(10, 0), receive_ns=10_900_000_000)
    assert "/joint_states" in drain.drained and not drain.complete
    drain.observe("/foo", b"", receive_ns=9_000_000_000)  # received before the stop
    assert not drain.complete and not drain.expired()
    now[0] = 2.0
    assert drain.expired()
    rep = drain.finish()
    assert rep["timed_out"] == ["/foo"] and rep["drained"] == {"/joint_states": 0.9}
    assert rep["duration_s"] == 2.0 and rep["skipped"] == {"/diagnostics": "excluded"}
    assert rep["by_receive_time"] == ["/foo"]


class StallingJoints:
    """joint_states at 100 Hz, position[0] = sequence number; ``stalled`` holds messages back
    (stamped when made, published later), like the ~0.8 s delivery stalls of a loaded machine."""

    def __init__(self, node) -> None:
        from sensor_msgs.msg import JointState

        self.JointState = JointState
        self.node = node
        self.pub = node.create_publisher(JointState, "joint_states", qos_reliable())
        self.seq = 0
        self.running = False
        self.stalled = False
        self.held: list = []
        self.stamps: dict[int, int] = {}  # sequence number -> header stamp, ns
        self.timer = node.create_timer(0.01, self.tick)

    def tick(self) -> None:
        if not self.running:
            return
        msg = self.JointState(name=["actuator_1", "actuator_2"],
                              position=[float(self.seq), 0.0], velocity=[0.0, 0.0])
        now = self.node.get_clock().now()
        msg.header.stamp = now.to_msg()
        self.stamps[self.seq] = now.nanoseconds
        self.seq += 1
        if self.stalled:
            self.held.append(msg)
        else:
            self.pub.publish(msg)

    def release(self) -> list[int]:
        seqs = [int(m.position[0]) for m in self.held]
        for msg in self.held:
            self.pub.publish(msg)
        self.held.clear()
        self.stalled = False
        return seqs


@pytest.mark.topic
def test_messages_arriving_after_the_stop_call_are_recorded(ros_graph, tmp_bags: Path) -> None:
    rec = ros_graph.start("superb_experiments", "recorder",
                          ros_args=["-p", f"bags_root:={tmp_bags}", "-p", "fsync:=false",
                                    # generous: the test reads the log to see the drain begin
                                    "-p", "stop_drain_timeout:=10.0"])
    node = ros_graph.node
    joints = StallingJoints(node)
    start, stop = recorder_clients(node)
    ros_graph.wait_until(lambda: joints.pub.get_subscription_count() > 0, 30,
                         "the recorder subscribing to joint_states")
    res = ros_graph.call(start, start_req("drain", "late"))
    assert res.success, res.message
    run_dir = Path(res.bag_path)
    joints.running = True
    ros_graph.wait_until(lambda: joints.seq >= 50, 20, "0.5 s of joint states")
    joints.stalled = True  # from now on, joint states are "in flight"
    ros_graph.wait_until(lambda: len(joints.held) >= 30, 20, "0.3 s of held joint states")
    stop.wait_for_service(timeout_sec=10)
    future = stop.call_async(stop_req("completed"))
    # the recorder has taken the stop request and is waiting for joint_states ...
    ros_graph.wait_until(lambda: "waiting up to" in rec.log_text(), 20,
                         "the recorder draining after the stop request")
    assert not future.done()
    # ... then the held messages (stamped before the stop) arrive, and fresh ones after them
    late = joints.release()
    res = ros_graph.wait_future(future, 20, "the stop answer")
    joints.running = False
    assert res.success, res.message
    assert "drained" in res.message and "timed out" not in res.message

    with open_run(run_dir, required_topics=["/joint_states"]) as run:
        seqs = [int(m.position[0]) for _, m in run.read("joint_states")]
    meta = run_yaml(run_dir)
    drain = meta["stop_drain"]
    stop_ns = drain["stop_time_ns"]
    # messages stamped before the stop that were still held back when it was requested
    in_flight = [s for s in late if joints.stamps[s] < stop_ns]
    assert len(in_flight) >= 30
    assert seqs[0] == 0 and seqs == list(range(len(seqs)))  # nothing missing, in order
    assert set(in_flight) <= set(seqs)  # every one of them is in the bag
    assert all(s in seqs for s, t in joints.stamps.items() if t < stop_ns)
    assert "/joint_states" in drain["drained"] and drain["timed_out"] == []
    assert drain["duration_s"] < drain["timeout_s"] == 10.0
    assert drain["skipped"]["/diagnostics"].startswith("excluded")
    assert drain["skipped"]["/loadcell/blocks"] == "no publisher"

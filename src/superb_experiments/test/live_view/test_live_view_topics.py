"""Topic-level test of ``live_view``: the simulated rig served over the Foxglove WebSocket
protocol to a client speaking it (tests/harness/foxglove_client.py), what the client decodes
from the advertised schemas equal to what a plain rclpy subscriber received (the display
windows and their tare state too, before and after a tare), subscriptions made only while a
client listens, and a client's publishing refused."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from tests.harness.foxglove_client import FoxgloveClient, served_port
from tests.harness.sim_graph import SIM_SLACK

pytestmark = pytest.mark.topic
JOINTS, STATUS = "/joint_states", "/experiment/status"
DISPLAY = {k: f"/loadcell/display/{k}" for k in ("min", "max", "mean")}
STATUS_DISPLAY = "/loadcell/display/status"
DISPLAY_RATE = 50.0  # Hz


def stamp_ns(msg) -> int:
    return int(msg.header.stamp.sec) * 10**9 + int(msg.header.stamp.nanosec)


def subscribers(ros_graph, topic: str) -> list[str]:
    return [i.node_name for i in ros_graph.node.get_subscriptions_info_by_topic(topic)]


def samples(blocks) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Every sample of the blocks received: DAQ index, time (ns), [Fx, Fy, Mz], tared."""
    index, times, values, tared = [], [], [], []
    for b in blocks:
        n = b.sample_count
        index.append(b.first_sample_index + np.arange(n))
        times.append(stamp_ns(b) + np.round(np.arange(n) * 1e9 / b.sample_rate).astype(np.int64))
        values.append(np.column_stack([b.fx, b.fy, b.mz]).astype(np.float64))
        tared.append(np.full(n, bool(b.tared)))
    return (np.concatenate(index), np.concatenate(times), np.concatenate(values),
            np.concatenate(tared))


def test_live_view_serves_the_rig_read_only(ros_graph) -> None:
    from sensor_msgs.msg import JointState

    from superb_msgs.msg import ExperimentStatus, LoadCellBlock
    from superb_msgs.srv import Tare

    ros_graph.start("superb_drivers", "sim_rig", ros_args=SIM_SLACK)
    live = ros_graph.start("superb_experiments", "live_view", ros_args=[
        "-p", "port:=0", "-p", f"display_rate:={DISPLAY_RATE}"])
    node = ros_graph.node
    joints: list = []
    blocks: list = []
    statuses: list = []
    node.create_subscription(JointState, JOINTS, joints.append, 1000)
    node.create_subscription(LoadCellBlock, "/loadcell/blocks", blocks.append, 1000)
    node.create_subscription(ExperimentStatus, STATUS, statuses.append, 100)
    status_pub = node.create_publisher(ExperimentStatus, STATUS, 10)  # the sequencer's part
    port = ros_graph.wait_until(lambda: served_port(live.log_text()), 30.0,
                                "the live view serving")
    assert "on ws://127.0.0.1:" in live.log_text()  # localhost by default
    with FoxgloveClient(f"ws://127.0.0.1:{port}") as client:
        assert client.server_info["capabilities"] == []  # no clientPublish, services, params
        wanted = [JOINTS, STATUS, *DISPLAY.values(), STATUS_DISPLAY]
        client.pump(lambda: all(t in client.channels for t in wanted), 10.0, "advertisements")
        ch = client.channels[JOINTS]
        assert (ch["encoding"], ch["schemaName"], ch["schemaEncoding"]) == (
            "cdr", "sensor_msgs/msg/JointState", "ros2msg")
        assert ch["schema"].startswith("std_msgs/Header header\n")
        assert client.channels[DISPLAY["max"]]["schemaName"] == "geometry_msgs/msg/WrenchStamped"
        assert client.channels[STATUS_DISPLAY]["schemaName"] == \
            "superb_msgs/msg/LoadCellDisplayStatus"
        ros_graph.wait_until(lambda: len(joints) > 10 and len(blocks) > 10, 30.0,
                             "the simulated rig streaming")
        assert "live_view_reader" not in subscribers(ros_graph, JOINTS)  # nobody listens yet

        ids = client.subscribe(wanted)
        ros_graph.wait_until(lambda: all("live_view_reader" in subscribers(ros_graph, t)
                                         for t in (JOINTS, STATUS, "/loadcell/blocks")),
                             10.0, "the live view subscribing for its client")
        sent = []
        for k, state in enumerate(("PREFLIGHT", "TARING", "RUNNING", "DONE")):
            msg = ExperimentStatus(campaign="live", run_id="r1", state=state, repetition=k,
                                   repetitions=4, progress=k / 4.0, message=f"step {k}")
            msg.header.stamp.sec = 100 + k
            status_pub.publish(msg)
            sent.append(msg)

        def enough() -> bool:
            client.drain()
            return (len(client.of(JOINTS)) >= 100 and len(client.of(STATUS)) >= len(sent)
                    and len(client.of(DISPLAY["max"])) >= 10)

        ros_graph.wait_until(enough, 20.0, "joint states, statuses and display windows")
        ros_graph.spin_for(0.2)  # the rclpy subscriber's share of what was sent meanwhile

        # joint_states: each decoded message equals the one rclpy received with its stamp
        by_stamp = {stamp_ns(m): m for m in joints}
        got = client.of(JOINTS)
        matched = [(r.msg, by_stamp[stamp_ns(r.msg)]) for r in got
                   if stamp_ns(r.msg) in by_stamp]
        assert len(matched) >= 0.9 * len(got), (len(matched), len(got))
        for ws, rcl in matched:
            assert list(ws.name) == list(rcl.name)
            assert list(ws.position) == list(rcl.position)
            assert list(ws.velocity) == list(rcl.velocity)
            assert list(ws.effort) == list(rcl.effort)

        # experiment/status: all of them, as the rclpy subscriber got them
        assert [(stamp_ns(m), m.state, m.repetition, m.progress, m.message) for m in statuses] \
            == [(stamp_ns(m), m.state, m.repetition, m.progress, m.message) for m in sent]
        assert [(stamp_ns(r.msg), r.msg.state, r.msg.repetition, r.msg.progress, r.msg.message,
                 r.msg.campaign) for r in client.of(STATUS)] \
            == [(stamp_ns(m), m.state, m.repetition, m.progress, m.message, m.campaign)
                for m in statuses]

        # the display windows: min/max/mean of the samples rclpy received in each window
        # (windows of rate / display_rate samples on the DAQ counter, stamped with the first)
        index, times, values, _tared = samples(blocks)
        length = round(blocks[0].sample_rate / DISPLAY_RATE)
        at_time = {int(t): k for k, t in enumerate(times)}
        windows = {kind: {stamp_ns(r.msg): r.msg.wrench for r in client.of(topic)}
                   for kind, topic in DISPLAY.items()}
        checked = 0
        for start, wmax in windows["max"].items():
            k = at_time.get(start)
            if k is None or start not in windows["min"] or start not in windows["mean"]:
                continue  # a window of samples the rclpy subscriber did not get
            first = int(index[k])
            inside = (index >= first) & (index < first + length)
            if first % length or inside.sum() != length:
                continue  # the first window after subscribing, or samples missed by rclpy
            part = values[inside]
            for kind, expect in (("min", part.min(axis=0)), ("max", part.max(axis=0)),
                                 ("mean", part.mean(axis=0))):
                w = wmax if kind == "max" else windows[kind][start]
                np.testing.assert_allclose([w.force.x, w.force.y, w.torque.z], expect,
                                           rtol=1e-9, atol=1e-12, err_msg=kind)
                assert w.force.z == w.torque.x == w.torque.y == 0.0
            checked += 1
        assert checked >= 5, f"{checked} windows fully covered by the rclpy subscriber"
        spread = [windows["max"][s].force.x - windows["min"][s].force.x
                  for s in windows["max"] if s in windows["min"]]
        assert max(spread) > 0.0  # the windows are not single samples

        # the tare state at the display rate: as loadcell_node reports it, before and after a
        # tare (loadcell/tare, at rest), per window: tared when every sample of it was
        assert not any(b.tared for b in blocks), "the simulated rig starts untared"
        tare = node.create_client(Tare, "loadcell/tare")
        req = Tare.Request()
        req.duration = 0.3
        res = ros_graph.call(tare, req, timeout=30.0)
        assert res.success, res.message

        def tared_windows() -> bool:
            client.drain()
            return sum(r.msg.tared for r in client.of(STATUS_DISPLAY)) >= 10

        ros_graph.wait_until(tared_windows, 20.0, "display windows after the tare")
        ros_graph.spin_for(0.2)
        index, sample_times, _values, tared = samples(blocks)
        first_of = {int(i): k for k, i in enumerate(index)}
        seen = {False: 0, True: 0}
        for r in client.of(STATUS_DISPLAY):
            st = r.msg
            k = first_of.get(int(st.first_sample_index))
            if k is None:
                continue  # a window of samples the rclpy subscriber did not get
            inside = (index >= st.first_sample_index) & (
                index < st.first_sample_index + st.sample_count)
            if inside.sum() != st.sample_count:
                continue  # samples missed by rclpy
            assert stamp_ns(st) == int(sample_times[k])  # stamped with its first sample
            assert st.tared == bool(tared[inside].all()), (st.first_sample_index, st.tared)
            seen[bool(st.tared)] += 1
        assert seen[False] >= 5 and seen[True] >= 5, seen
        statuses_by_stamp = {stamp_ns(r.msg) for r in client.of(STATUS_DISPLAY)}
        assert len(set(windows["max"]) - statuses_by_stamp) <= 1  # one with each window

        # publishing: refused with an error status, nothing on the ROS graph
        client.send_json({"op": "advertise", "channels": [
            {"id": 1, "topic": "/drive/command_test", "encoding": "cdr",
             "schemaName": "std_msgs/msg/String", "schemaEncoding": "ros2msg",
             "schema": "string data"}]})
        client.send_binary(bytes([0x01]) + struct.pack("<I", 1) + b"\x00\x01\x00\x00")
        client.send_json({"op": "setParameters", "parameters": [
            {"name": "/live_view/port", "value": 1}]})
        client.pump(lambda: len(client.statuses) >= 2, 10.0, "the server refusing")
        assert all(s["level"] == 2 for s in client.statuses), client.statuses
        assert any("clientPublish" in s["message"] for s in client.statuses), client.statuses
        ros_graph.spin_for(0.5)
        assert node.get_publishers_info_by_topic("/drive/command_test") == []
        assert live.alive()

        # nobody listens any more: the subscriptions go
        client.unsubscribe(ids.values())
        ros_graph.wait_until(lambda: not any("live_view_reader" in subscribers(ros_graph, t)
                                             for t in (JOINTS, STATUS, "/loadcell/blocks")),
                             10.0, "the live view unsubscribing")


def test_bad_start_up_values_are_refused_clearly(ros_graph) -> None:
    import socket

    def refused(*params: str) -> str:
        res = ros_graph.run("superb_experiments", "live_view", "--ros-args",
                            *(a for p in params for a in ("-p", p)), timeout=60)
        assert res.returncode == 2, res.stdout + res.stderr
        return res.stderr

    assert "the type of 'foo' is not known: give it as 'foo:pkg/msg/Type'" in refused(
        "topics:=['joint_states','foo']")
    assert "no message definition of foo_msgs/msg/Bar" in refused(
        "topics:=['foo:foo_msgs/msg/Bar']")
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        assert f"cannot serve on 127.0.0.1:{port}" in refused(f"port:={port}")
    assert "refused to start" in refused("display_rate:=0.0")  # out of its range

"""The channels' schemas decode the rig's CDR with Foxglove's own ROS 2 decoder, and the display
stream's CDR decodes as the WrenchStamped rclpy makes."""

from __future__ import annotations

import numpy as np
import pytest
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory
from superb_experiments.live_view.reduce import WrenchSpan
from superb_experiments.live_view.schemas import (
    BLOCK_TYPE,
    WRENCH_TYPE,
    UnknownTypeError,
    ros2msg,
    span_cdrs,
    wrench_cdr,
)
from superb_experiments.recording.reader import run_typestore


def decoder(msgtype: str):
    schema = Schema(id=1, name=msgtype, encoding="ros2msg",
                    data=ros2msg(run_typestore(), msgtype).encode())
    dec = DecoderFactory().decoder_for("cdr", schema)
    assert dec is not None
    return dec


def test_the_project_message_decodes_from_its_definition() -> None:
    from rclpy.serialization import serialize_message

    from superb_msgs.msg import LoadCellBlock

    block = LoadCellBlock(first_sample_index=123456789012, sample_rate=10_000.0,
                          sample_count=4, gap_before=2, tared=True)
    block.header.stamp.sec, block.header.stamp.nanosec = 1_700_000_000, 250
    block.header.frame_id = "loadcell_link"
    block.raw_counts = np.arange(12, dtype=np.int32) - 6
    block.cell_forces = np.linspace(-1, 1, 12, dtype=np.float32)
    block.fx = np.array([1.5, -2.25, 3.0, 4.0], dtype=np.float32)
    block.fy = np.zeros(4, dtype=np.float32)
    block.mz = np.array([0.125, 0.0, -0.5, 7.0], dtype=np.float32)
    block.saturation = bytes([0, 1, 4, 0])
    text = ros2msg(run_typestore(), BLOCK_TYPE)
    assert text.splitlines()[0] == "uint8 CELL_Y=0"
    assert "MSG: std_msgs/Header" in text
    got = decoder(BLOCK_TYPE)(serialize_message(block))
    assert (got.first_sample_index, got.sample_count, got.gap_before, got.tared) == (
        123456789012, 4, 2, True)
    assert (got.header.stamp.sec, got.header.stamp.nanosec, got.header.frame_id) == (
        1_700_000_000, 250, "loadcell_link")
    assert list(got.raw_counts) == list(range(-6, 6))
    assert list(got.fx) == [1.5, -2.25, 3.0, 4.0]
    assert list(got.mz) == [0.125, 0.0, -0.5, 7.0]
    assert list(got.saturation) == [0, 1, 4, 0]


def test_the_display_wrench_is_the_message_rclpy_makes() -> None:
    from geometry_msgs.msg import WrenchStamped
    from rclpy.serialization import deserialize_message, serialize_message

    ref = WrenchStamped()
    ref.header.stamp.sec, ref.header.stamp.nanosec = 1_700_000_001, 20_000_000
    ref.header.frame_id = "loadcell_link"
    ref.wrench.force.x, ref.wrench.force.y, ref.wrench.torque.z = 12.5, -3.0, 0.75
    stamp = 1_700_000_001 * 10**9 + 20_000_000
    ours = wrench_cdr(run_typestore(), stamp, "loadcell_link", [12.5, -3.0, 0.75])
    # (not byte for byte: rclpy leaves the alignment padding uninitialised)
    assert len(ours) == len(serialize_message(ref))
    assert deserialize_message(ours, WrenchStamped) == ref
    got = decoder(WRENCH_TYPE)(ours)
    assert (got.wrench.force.x, got.wrench.force.y, got.wrench.force.z) == (12.5, -3.0, 0.0)
    assert (got.wrench.torque.x, got.wrench.torque.y, got.wrench.torque.z) == (0.0, 0.0, 0.75)


def test_a_span_gives_min_max_mean_messages() -> None:
    span = WrenchSpan(5 * 10**9, 12345, 10, np.array([-1.0, -2.0, -3.0]), np.array([1.0, 2.0, 3.0]),
                      np.array([0.5, 0.25, 0.125]))
    dec = decoder(WRENCH_TYPE)
    msgs = {k: dec(v) for k, v in span_cdrs(run_typestore(), span, "f").items()}
    assert sorted(msgs) == ["max", "mean", "min"]
    assert msgs["min"].wrench.torque.z == -3.0
    assert msgs["max"].wrench.force.y == 2.0
    assert msgs["mean"].wrench.force.x == 0.5
    assert all(m.header.stamp.sec == 5 and m.header.frame_id == "f" for m in msgs.values())


def test_an_unknown_type_is_refused_clearly() -> None:
    with pytest.raises(UnknownTypeError, match="no message definition of foo_msgs/msg/Bar"):
        ros2msg(run_typestore(), "foo_msgs/msg/Bar")

"""The channels' schemas decode the rig's CDR with Foxglove's own ROS 2 decoder."""

from __future__ import annotations

import numpy as np
import pytest
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory
from superb_experiments.live_view.schemas import BLOCK_TYPE, UnknownTypeError, ros2msg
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


def test_an_unknown_type_is_refused_clearly() -> None:
    with pytest.raises(UnknownTypeError, match="no message definition of foo_msgs/msg/Bar"):
        ros2msg(run_typestore(), "foo_msgs/msg/Bar")

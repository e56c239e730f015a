"""The sequencer's raw LoadCellBlock header reader agrees with rclpy's serialization."""

from __future__ import annotations

import pytest
from rclpy.serialization import serialize_message
from superb_experiments.sequencing.blockhdr import block_counters, block_end_stamp

from superb_msgs.msg import LoadCellBlock


@pytest.mark.parametrize("frame_id", ["", "l", "loadcell_link", "x" * 13])
@pytest.mark.parametrize("count,gap", [(100, 0), (7, 123456789012), (0, 1)])
def test_counters_match_the_message(frame_id: str, count: int, gap: int) -> None:
    msg = LoadCellBlock(first_sample_index=2**40 + 5, sample_rate=10000.0, sample_count=count,
                        gap_before=gap, tared=True)
    msg.header.frame_id = frame_id
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 34
    msg.fx = [1.0] * count
    assert block_counters(serialize_message(msg)) == (2**40 + 5, count, gap)


def test_not_cdr_le() -> None:
    assert block_counters(b"\x01\x00\x00\x00" + bytes(64)) is None
    assert block_counters(b"\x00\x01\x00\x00\x05") is None


@pytest.mark.parametrize("frame_id", ["", "loadcell_link"])
def test_end_stamp_is_after_the_last_sample(frame_id: str) -> None:
    msg = LoadCellBlock(first_sample_index=5, sample_rate=10000.0, sample_count=100)
    msg.header.frame_id = frame_id
    msg.header.stamp.sec, msg.header.stamp.nanosec = 1_797_000_000, 250_000_000
    assert block_end_stamp(serialize_message(msg)) == pytest.approx(1_797_000_000.26, abs=1e-6)
    msg.sample_rate = 0.0  # no rate, no time span
    assert block_end_stamp(serialize_message(msg)) is None
    assert block_end_stamp(b"\x01\x00\x00\x00" + bytes(64)) is None

"""The live view's own CDR: a LoadCellBlock read in place gives the fields rclpy serialized,
whatever the alignment (frame names, array lengths); the display messages it packs are what
rclpy and Foxglove's ROS 2 decoder read; bytes that are not a block are refused clearly."""

from __future__ import annotations

import numpy as np
import pytest
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory
from superb_experiments.live_view.cdr import (
    CdrError,
    read_block,
    span_cdrs,
    status_cdr,
    wrench_cdr,
)
from superb_experiments.live_view.reduce import WrenchSpan
from superb_experiments.live_view.schemas import STATUS_TYPE, WRENCH_TYPE, ros2msg
from superb_experiments.recording.reader import run_typestore


def block_bytes(n: int, frame_id: str, *, seed: int = 0, tared: bool = True,
                cells: int | None = None) -> tuple[object, bytes]:
    """A LoadCellBlock of ``n`` random samples and its CDR as rclpy serializes it."""
    from rclpy.serialization import serialize_message

    from superb_msgs.msg import LoadCellBlock

    rng = np.random.default_rng(seed)
    cells = 3 * n if cells is None else cells
    block = LoadCellBlock(first_sample_index=int(rng.integers(0, 2**40)), sample_rate=9_999.5,
                          sample_count=n, gap_before=int(rng.integers(0, 9)), tared=tared)
    block.header.stamp.sec, block.header.stamp.nanosec = 1_700_000_123, 999_999_999
    block.header.frame_id = frame_id
    block.raw_counts = rng.integers(-2**23, 2**23, cells).astype(np.int32)
    block.cell_forces = rng.normal(0, 50, cells).astype(np.float32)
    block.fx, block.fy, block.mz = rng.normal(0, 20, (3, n)).astype(np.float32)
    block.saturation = bytes(rng.integers(0, 8, n).astype(np.uint8))
    return block, serialize_message(block)


@pytest.mark.parametrize("frame_id", ["", "a", "loadcell_link", "abcdefg", "loadcell_link_2"])
@pytest.mark.parametrize("n", [0, 1, 3, 100])
def test_a_block_read_in_place_gives_the_fields_rclpy_wrote(frame_id: str, n: int) -> None:
    block, data = block_bytes(n, frame_id, seed=n + len(frame_id), tared=n % 2 == 1)
    view = read_block(data)
    assert view.stamp_ns == 1_700_000_123 * 10**9 + 999_999_999
    assert view.frame_id == frame_id
    assert view.first_index == block.first_sample_index
    assert view.sample_rate == 9_999.5
    assert view.tared is (n % 2 == 1)
    assert view.values.shape == (3, n)
    np.testing.assert_array_equal(view.values, np.array([block.fx, block.fy, block.mz]))


def test_cell_arrays_of_another_length_do_not_shift_the_samples() -> None:
    block, data = block_bytes(5, "loadcell_link", cells=7)  # not 3 per sample
    np.testing.assert_array_equal(read_block(data).values, [block.fx, block.fy, block.mz])


def test_bytes_that_are_not_a_block_are_refused() -> None:
    _block, data = block_bytes(10, "loadcell_link")
    with pytest.raises(CdrError, match="encapsulation"):
        read_block(b"\x01\x00\x00\x00" + data[4:])  # big-endian CDR
    mz_end = len(data) - (4 + 10)  # saturation (uint8[10]) follows mz; not read
    read_block(data[:mz_end])
    for cut in (3, 10, 60, mz_end - 1):
        with pytest.raises(CdrError):
            read_block(data[:cut])
    from rclpy.serialization import serialize_message

    from superb_msgs.msg import LoadCellBlock

    odd = LoadCellBlock(sample_count=4)
    odd.fx = odd.fy = odd.mz = np.ones(3, dtype=np.float32)
    with pytest.raises(CdrError, match="sample_count is 4"):
        read_block(serialize_message(odd))


def decode(msgtype: str, data: bytes):
    """``data`` decoded by Foxglove's ROS 2 decoder from the definition the live view
    advertises."""
    schema = Schema(id=1, name=msgtype, encoding="ros2msg",
                    data=ros2msg(run_typestore(), msgtype).encode())
    dec = DecoderFactory().decoder_for("cdr", schema)
    assert dec is not None
    return dec(data)


@pytest.mark.parametrize("frame_id", ["", "f", "loadcell_link", "abcdefgh"])
def test_the_display_wrench_is_the_message_rclpy_makes(frame_id: str) -> None:
    from geometry_msgs.msg import WrenchStamped
    from rclpy.serialization import deserialize_message, serialize_message

    ref = WrenchStamped()
    ref.header.stamp.sec, ref.header.stamp.nanosec = 1_700_000_001, 20_000_000
    ref.header.frame_id = frame_id
    ref.wrench.force.x, ref.wrench.force.y, ref.wrench.torque.z = 12.5, -3.0, 0.75
    ours = wrench_cdr(1_700_000_001 * 10**9 + 20_000_000, frame_id, [12.5, -3.0, 0.75])
    # (not byte for byte: rclpy leaves the alignment padding uninitialised)
    assert len(ours) == len(serialize_message(ref))
    assert deserialize_message(ours, WrenchStamped) == ref
    got = decode(WRENCH_TYPE, ours)
    assert (got.wrench.force.x, got.wrench.force.y, got.wrench.force.z) == (12.5, -3.0, 0.0)
    assert (got.wrench.torque.x, got.wrench.torque.y, got.wrench.torque.z) == (0.0, 0.0, 0.75)
    assert got.header.frame_id == frame_id


@pytest.mark.parametrize("tared", [False, True])
def test_the_status_is_the_message_rclpy_makes(tared: bool) -> None:
    from rclpy.serialization import deserialize_message

    from superb_msgs.msg import LoadCellDisplayStatus

    ours = status_cdr(7 * 10**9 + 5, "loadcell_link", 2**40 + 3, 200, tared)
    got = deserialize_message(ours, LoadCellDisplayStatus)
    assert (got.header.stamp.sec, got.header.stamp.nanosec, got.header.frame_id) == (
        7, 5, "loadcell_link")
    assert (got.first_sample_index, got.sample_count, got.tared) == (2**40 + 3, 200, tared)
    fox = decode(STATUS_TYPE, ours)
    assert (fox.first_sample_index, fox.sample_count, fox.tared) == (2**40 + 3, 200, tared)


def test_a_span_gives_min_max_mean_and_status_messages() -> None:
    span = WrenchSpan(5 * 10**9, 12345, 10, np.array([-1.0, -2.0, -3.0]),
                      np.array([1.0, 2.0, 3.0]), np.array([0.5, 0.25, 0.125]), True)
    msgs = span_cdrs(span, "f")
    assert sorted(msgs) == ["max", "mean", "min", "status"]
    wrenches = {k: decode(WRENCH_TYPE, v) for k, v in msgs.items() if k != "status"}
    assert wrenches["min"].wrench.torque.z == -3.0
    assert wrenches["max"].wrench.force.y == 2.0
    assert wrenches["mean"].wrench.force.x == 0.5
    status = decode(STATUS_TYPE, msgs["status"])
    assert (status.first_sample_index, status.sample_count, status.tared) == (12345, 10, True)
    assert all(m.header.stamp.sec == 5 and m.header.frame_id == "f"
               for m in [*wrenches.values(), status])

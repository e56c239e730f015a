"""The CDR the live view reads and writes on its hot path, without a generic (de)serializer: the
fields of a superb_msgs/LoadCellBlock the display reduction needs, read in place, and its own
display messages (geometry_msgs/WrenchStamped, superb_msgs/LoadCellDisplayStatus) packed.

Why: rosbags' deserializer builds every field of a 3.8 kB block (raw counts, cell forces: not
needed for display) and its serializer an object tree per message; at 100 blocks/s and 50
windows of four messages/s that was most of live_view's CPU at rest (docs/graph.md, "The live
view's cost"). Here a block costs two ``struct`` reads and one numpy view of its Fx, Fy, Mz.

Plain CDR (XCDR1, little endian), as rmw_fastrtps writes it and rosbags/mcap_ros2 read it: a
4-byte encapsulation header, then each field aligned to its own size (8 for 64-bit types)
counted from the end of that header; a string is a uint32 length (with the NUL), its bytes and
the NUL; a sequence a uint32 count, then its elements. The tests compare with rclpy's own
serialization (test_cdr.py). numpy only, no ROS imports.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from superb_experiments.live_view.reduce import WrenchSpan

#: the encapsulation header of little-endian plain CDR
CDR_LE = b"\x00\x01\x00\x00"
_HEAD = 4  # the payload's alignment is counted from here
_STAMP = struct.Struct("<iII")  # header.stamp.sec, .nanosec, frame_id's length
_BLOCK = struct.Struct("<QdI")  # first_sample_index, sample_rate, sample_count
_U32 = struct.Struct("<I")
_WRENCH = struct.Struct("<6d")
_STATUS = struct.Struct("<QI?")  # first_sample_index, sample_count, tared


class CdrError(ValueError):
    """Bytes that are not the CDR of the expected message."""


@dataclass(frozen=True)
class BlockView:
    """What the display needs of one superb_msgs/LoadCellBlock: ``stamp_ns`` (ROS time of its
    first sample), ``frame_id``, ``first_index`` (DAQ counter), ``sample_rate`` (Hz),
    ``tared`` and ``values``: [Fx, Fy, Mz] x samples (3, n), float32 (N, N, N m), a read-only
    view into the message's bytes (no copy)."""

    stamp_ns: int
    frame_id: str
    first_index: int
    sample_rate: float
    tared: bool
    values: NDArray[np.float32]


def _aligned(pos: int, size: int) -> int:
    """``pos`` (an offset in the whole buffer) moved up to a multiple of ``size`` in the
    payload."""
    return pos + (-(pos - _HEAD) % size)


def read_block(data: bytes) -> BlockView:
    """The display's fields of the CDR of a superb_msgs/LoadCellBlock (CdrError: not one)."""
    size = len(data)
    if data[:4] != CDR_LE:
        raise CdrError(f"not little-endian plain CDR (encapsulation {bytes(data[:4])!r})")
    try:
        sec, nanosec, name_len = _STAMP.unpack_from(data, _HEAD)
        pos = _HEAD + _STAMP.size
        frame_id = bytes(data[pos:pos + name_len - 1]).decode()
        pos = _aligned(pos + name_len, 8)
        first_index, sample_rate, count = _BLOCK.unpack_from(data, pos)
        pos = _aligned(pos + _BLOCK.size, 8) + 8  # gap_before (uint64): not needed
        tared = data[pos] != 0
        pos = _aligned(pos + 1, 4)
        for _skipped in range(2):  # raw_counts (int32[]), cell_forces (float32[])
            (n,) = _U32.unpack_from(data, pos)
            pos += 4 + 4 * n
        lengths = [_U32.unpack_from(data, pos + k * (4 * count + 4))[0] for k in range(3)]
    except (struct.error, IndexError, UnicodeDecodeError) as exc:
        raise CdrError(f"not a LoadCellBlock ({size} bytes): {exc}") from exc
    if lengths != [count] * 3:
        raise CdrError(f"fx, fy, mz hold {lengths} samples, sample_count is {count}")
    if pos + 3 * (4 * count + 4) > size:
        raise CdrError(f"a LoadCellBlock of {count} samples does not fit in {size} bytes")
    # fx, its successor's count, fy, ..., mz: three rows 4 * count + 4 bytes apart
    values = np.ndarray((3, count), dtype="<f4", buffer=data, offset=pos + 4,
                        strides=(4 * count + 4, 4))
    return BlockView(sec * 10**9 + nanosec, frame_id, first_index, sample_rate, tared, values)


def _header(stamp_ns: int, frame_id: str) -> bytes:
    """Encapsulation and std_msgs/Header, padded so that a 64-bit field can follow."""
    name = frame_id.encode() + b"\x00"
    head = CDR_LE + _STAMP.pack(stamp_ns // 10**9, stamp_ns % 10**9, len(name)) + name
    return head + bytes(_aligned(len(head), 8) - len(head))


def wrench_cdr(stamp_ns: int, frame_id: str, values: Iterable[float]) -> bytes:
    """CDR of a geometry_msgs/WrenchStamped stamped ``stamp_ns`` with force (Fx, Fy, 0) and
    torque (0, 0, Mz) from ``values`` = [Fx, Fy, Mz] (the base reactions of the rig's plane)."""
    fx, fy, mz = values
    return _header(stamp_ns, frame_id) + _WRENCH.pack(fx, fy, 0.0, 0.0, 0.0, mz)


def status_cdr(stamp_ns: int, frame_id: str, first_index: int, count: int, tared: bool) -> bytes:
    """CDR of a superb_msgs/LoadCellDisplayStatus (see its definition)."""
    return _header(stamp_ns, frame_id) + _STATUS.pack(first_index, count, tared)


def span_cdrs(span: WrenchSpan, frame_id: str) -> dict[str, bytes]:
    """The four messages of one display window, by kind: ``min``, ``max``, ``mean``
    (WrenchStamped) and ``status`` (LoadCellDisplayStatus), all stamped with the ROS time of
    the window's first sample."""
    stamp = span.stamp_ns
    return {"min": wrench_cdr(stamp, frame_id, span.minimum.tolist()),
            "max": wrench_cdr(stamp, frame_id, span.maximum.tolist()),
            "mean": wrench_cdr(stamp, frame_id, span.mean.tolist()),
            "status": status_cdr(stamp, frame_id, span.first_index, span.count, span.tared)}

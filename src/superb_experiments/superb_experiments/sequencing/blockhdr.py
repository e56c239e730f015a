"""Read the counters of a serialized superb_msgs/LoadCellBlock without deserializing its arrays.

The sequencer only needs ``sample_count`` and ``gap_before`` of each block (100 blocks/s);
deserializing the whole message costs far more than these few bytes. Layout (XCDR1, little
endian, offsets after the 4-byte encapsulation header, aligned to the field size):
header.stamp (int32 sec, uint32 nanosec), header.frame_id (uint32 length incl. NUL + bytes),
first_sample_index (uint64), sample_rate (float64), sample_count (uint32), gap_before (uint64).
"""

from __future__ import annotations

import struct

CDR_LE = (b"\x00\x01", b"\x00\x03")  # plain CDR / PL_CDR, little endian


def _align(offset: int, size: int) -> int:
    return (offset + size - 1) // size * size


def block_counters(data: bytes) -> tuple[int, int, int] | None:
    """(first_sample_index, sample_count, gap_before) or None if the bytes are not LE CDR."""
    if len(data) < 4 or bytes(data[:2]) not in CDR_LE:
        return None
    body = memoryview(data)[4:]
    try:
        (n,) = struct.unpack_from("<I", body, 8)
        off = _align(12 + n, 8)
        first, _rate = struct.unpack_from("<Qd", body, off)
        (count,) = struct.unpack_from("<I", body, off + 16)
        (gap,) = struct.unpack_from("<Q", body, _align(off + 20, 8))
    except struct.error:
        return None
    return int(first), int(count), int(gap)


def block_end_stamp(data: bytes) -> float | None:
    """Stamp (s, ROS time) just after the block's last sample: header.stamp + count / rate;
    None if the bytes are not LE CDR or the rate is not positive."""
    if len(data) < 4 or bytes(data[:2]) not in CDR_LE:
        return None
    body = memoryview(data)[4:]
    try:
        sec, nsec, n = struct.unpack_from("<iII", body, 0)
        off = _align(12 + n, 8)
        _first, rate = struct.unpack_from("<Qd", body, off)
        (count,) = struct.unpack_from("<I", body, off + 16)
    except struct.error:
        return None
    if not rate > 0:
        return None
    return sec + 1e-9 * nsec + count / rate

"""Frames in blocks (loadcell.wire_block) against the frame-by-frame path: the records are
drive.wire's, and a block of them validates and decodes as batch_from_messages does with their
python-can messages."""

from __future__ import annotations

import can
import numpy as np
from superb_drivers.drive.wire import FRAME, pack_frame, unpack_frame
from superb_drivers.loadcell.frames import (
    DEFAULT_ARBITRATION_ID,
    SAMPLES_PER_FRAME,
    VERSION_OFFSET,
    batch_from_messages,
    encode_frames,
)
from superb_drivers.loadcell.wire_block import (
    WIRE_DTYPE,
    batch_from_records,
    records_of_payloads,
)

AID = DEFAULT_ARBITRATION_ID


def _payloads(rng: np.random.Generator, m: int) -> np.ndarray:
    raw = rng.integers(-(1 << 23), 1 << 23, size=(m, SAMPLES_PER_FRAME, 3))
    return encode_frames(rng.integers(0, 1 << 32, size=m), raw,
                         status=rng.integers(0, 8, size=m))


def test_records_are_the_wire_format_of_each_frame():
    payloads = _payloads(np.random.default_rng(1), 50)
    records = records_of_payloads(payloads, AID)
    assert records.dtype.itemsize == FRAME.size
    expected = b"".join(pack_frame(can.Message(arbitration_id=AID, is_extended_id=False,
                                               is_fd=True, bitrate_switch=True,
                                               data=bytes(p))) for p in payloads)
    assert records.tobytes() == expected


def _mixed_stream(rng: np.random.Generator, n: int) -> list[bytes]:
    """Wire records of good frames and every kind a reader must reject or skip, shuffled."""
    out = []
    for p in _payloads(rng, n):
        kind = rng.choice(["good"] * 6 + ["foreign", "extended", "error", "remote", "classic",
                                          "short", "bad_version", "reserved", "bad_count"])
        data, fd, aid = bytearray(p), True, AID
        msg = dict(is_extended_id=False, is_remote_frame=False, is_error_frame=False)
        if kind == "foreign":
            aid = AID + 1
        elif kind == "extended":
            msg["is_extended_id"] = True
        elif kind == "error":
            msg["is_error_frame"] = True
        elif kind == "remote":
            msg["is_remote_frame"], data = True, bytearray()
        elif kind == "classic":
            data, fd = data[:8], False
        elif kind == "short":
            data = data[:32]
        elif kind == "bad_version":
            data[VERSION_OFFSET] = 7
        elif kind == "reserved":
            data[-1] = 1
        elif kind == "bad_count":
            data[4] = 0
        out.append(pack_frame(can.Message(arbitration_id=aid, is_fd=fd, bitrate_switch=fd,
                                          data=data, dlc=len(data), **msg)))
    return out


def test_a_block_decodes_as_its_messages_do():
    rng = np.random.default_rng(23)
    stream = _mixed_stream(rng, 600)
    rx = np.sort(rng.uniform(0.0, 1.0, len(stream)))
    messages = []
    for raw, t in zip(stream, rx, strict=True):
        m = unpack_frame(raw)
        m.timestamp = float(t)
        messages.append(m)
    ref = batch_from_messages(messages, AID)
    got = batch_from_records(np.frombuffer(b"".join(stream), dtype=WIRE_DTYPE), rx, AID)
    assert got.rejected == ref.rejected and got.foreign == ref.foreign
    assert sum(ref.rejected.values()) > 50 and ref.foreign > 10 and len(ref.frames) > 200
    for field in ("counter", "count", "status", "raw", "rx_time"):
        np.testing.assert_array_equal(getattr(got.frames, field), getattr(ref.frames, field))


def test_an_empty_block_is_an_empty_batch():
    got = batch_from_records(np.zeros(0, dtype=WIRE_DTYPE), np.zeros(0), AID)
    assert len(got.frames) == 0 and not got.rejected and got.foreign == 0

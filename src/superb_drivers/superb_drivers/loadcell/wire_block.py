"""CAN frames of the project's UNIX-socket links in blocks: numpy views of their wire records.

The links between processes (``superb_drivers.drive.wire``) carry each CAN frame as one 72-byte
record: arbitration id (uint32), flags (extended, remote, error, CAN FD, bit rate switch), data
length, two pad bytes, 64 data bytes. :data:`WIRE_DTYPE` is that record as a numpy structured
type, so that a block of frames is packed (:func:`records_of_payloads`, the simulated DAQ's
side) and validated and decoded (:func:`batch_from_records`, loadcell_node's side) in a few
vectorised operations instead of a python-can message per frame. The records are the same
bytes as ``drive.wire.pack_frame`` gives, and :func:`batch_from_records` sorts frames as
:func:`.frames.batch_from_messages` does (tested: test/loadcell/test_wire_block.py).
"""

from __future__ import annotations

from collections import Counter

import numpy as np

from superb_drivers.drive.wire import F_BRS, F_ERROR, F_EXTENDED, F_FD, F_REMOTE, FRAME

from .frames import FRAME_BYTES, FrameBatch, _empty_decoded, check_payloads, decode_frames

__all__ = ["RECORD_BYTES", "WIRE_DTYPE", "batch_from_records", "records_of_payloads"]

WIRE_DTYPE = np.dtype([("id", "<u4"), ("flags", "u1"), ("length", "u1"), ("pad", "V2"),
                       ("data", "u1", (64,))])
RECORD_BYTES = WIRE_DTYPE.itemsize
assert FRAME.size == RECORD_BYTES


def records_of_payloads(payloads: np.ndarray, arbitration_id: int) -> np.ndarray:
    """(M,) wire records of M CAN FD frames (bit rate switch, standard id ``arbitration_id``)
    with the (M, 64) uint8 ``payloads``; ``.tobytes()`` is what goes on the link."""
    payloads = np.asarray(payloads, dtype=np.uint8).reshape(-1, FRAME_BYTES)
    out = np.zeros(payloads.shape[0], dtype=WIRE_DTYPE)
    out["id"] = arbitration_id
    out["flags"] = F_FD | F_BRS
    out["length"] = FRAME_BYTES
    out["data"] = payloads
    return out


def batch_from_records(records: np.ndarray, rx_time: np.ndarray, arbitration_id: int
                       ) -> FrameBatch:
    """Validate wire records (``WIRE_DTYPE``, in link order) received at ``rx_time`` (s, per
    record) and decode the good ones, as :func:`.frames.batch_from_messages` does with the
    messages of the same records: error frames rejected, other ids (or extended ones) counted
    as foreign, then remote, classic CAN and not 64 bytes rejected by reason, then the payload
    checks. The good frames keep their order."""
    records = np.asarray(records, dtype=WIRE_DTYPE).reshape(-1)
    rx_time = np.asarray(rx_time, dtype=np.float64).reshape(-1)
    flags = records["flags"]
    error = (flags & F_ERROR) != 0
    ours = ~error & (records["id"] == arbitration_id) & ((flags & F_EXTENDED) == 0)
    remote = ours & ((flags & F_REMOTE) != 0)
    classic = ours & ~remote & ((flags & F_FD) == 0)
    short = ours & ~remote & ~classic & (records["length"] != FRAME_BYTES)
    good = ours & ~remote & ~classic & ~short
    rejected: Counter[str] = Counter()
    for reason, mask in (("error_frame", error), ("remote_frame", remote),
                         ("not_can_fd", classic), ("bad_length", short)):
        n = int(np.count_nonzero(mask))
        if n:
            rejected[reason] += n
    foreign = int(records.shape[0] - np.count_nonzero(error) - np.count_nonzero(ours))
    if not good.any():
        return FrameBatch(_empty_decoded(), rejected, foreign)
    data = records["data"][good]
    rx = rx_time[good]
    reasons = check_payloads(data)
    ok = reasons == ""
    if not np.all(ok):
        rejected.update(str(r) for r in reasons[~ok])
        data, rx = data[ok], rx[ok]
    return FrameBatch(decode_frames(data, rx), rejected, foreign)

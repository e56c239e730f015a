"""The simulated DAQ's framing: acquired samples queued until six make a CAN FD frame, the
malformed frames of its test hook, and a frame type the virtual bus copies cheaply.

The frame layout is that of ``superb_drivers.loadcell.frames``.
"""

from __future__ import annotations

from typing import Any

import can
import numpy as np

from superb_drivers.loadcell.frames import (
    FRAME_BYTES,
    SAMPLES_PER_FRAME,
    VERSION_OFFSET,
    encode_frames,
)

__all__ = ["MALFORMED_KINDS", "PendingSamples", "SimFrame", "malformed_frame"]

MALFORMED_KINDS = ("short", "classic", "bad_version", "bad_count")


class SimFrame(can.Message):
    """A can.Message with a cheap deep copy (the virtual bus deep-copies every frame it carries;
    the generic copy of the bytearray costs more than everything else the simulator does)."""

    __slots__ = ()

    def __deepcopy__(self, memo: dict[int, Any] | None) -> can.Message:
        return can.Message(timestamp=self.timestamp, arbitration_id=self.arbitration_id,
                           is_extended_id=self.is_extended_id, channel=self.channel,
                           dlc=self.dlc, data=self.data, is_fd=self.is_fd,
                           bitrate_switch=self.bitrate_switch)


class PendingSamples:
    """Acquired samples not yet framed, in DAQ sample order: raw counts (n, 3) and their
    over-range flags (n,). ``first`` is the DAQ counter of the oldest, ``n`` how many there are."""

    def __init__(self) -> None:
        self.chunks: list[tuple[np.ndarray, np.ndarray]] = []
        self.first = 0
        self.n = 0

    def append(self, raw: np.ndarray, over: np.ndarray, k_next: int) -> None:
        """Queue the samples just acquired, ``k_next`` being the counter after the last one."""
        if self.n == 0:  # invariant: first + n == k_next
            self.first = int(k_next - raw.shape[0])
        self.chunks.append((raw, over))
        self.n += raw.shape[0]

    def drop_oldest(self, n: int) -> None:
        """Lose the ``n`` oldest samples (a gap in the stream), n <= :attr:`n`."""
        allraw, allover = self._joined()
        self.chunks = [(allraw[n:], allover[n:])] if allraw.shape[0] > n else []
        self.first += n
        self.n = allraw.shape[0] - n

    def take_frames(self) -> tuple[int, np.ndarray, np.ndarray] | None:
        """The whole frames' worth of samples, oldest first, removed from the queue: (counter of
        the first, raw (6 m, 3), over (6 m,)); None while fewer than six are queued."""
        m = self.n // SAMPLES_PER_FRAME
        if m == 0:
            return None
        allraw, allover = self._joined()
        take = m * SAMPLES_PER_FRAME
        first = self.first
        rest_raw, rest_over = allraw[take:], allover[take:]
        self.chunks = [(rest_raw, rest_over)] if rest_raw.shape[0] else []
        self.first = first + take
        self.n = rest_raw.shape[0]
        return first, allraw[:take], allover[:take]

    def _joined(self) -> tuple[np.ndarray, np.ndarray]:
        return (np.concatenate([c[0] for c in self.chunks]),
                np.concatenate([c[1] for c in self.chunks]))


def malformed_frame(kind: str) -> tuple[bytes, bool]:
    """The payload of a malformed frame of ``kind`` (one of :data:`MALFORMED_KINDS`) and
    whether it is sent as CAN FD: ``short`` (32 bytes), ``classic`` (8 bytes, not FD),
    ``bad_version``, ``bad_count`` (more samples than a frame holds). Raises ValueError for
    another kind."""
    if kind not in MALFORMED_KINDS:
        raise ValueError(f"malformed frame kind {kind!r}: one of {', '.join(MALFORMED_KINDS)}")
    data = bytearray(encode_frames([0], np.zeros((1, SAMPLES_PER_FRAME, 3),
                                                 dtype=np.int32))[0].tobytes())
    fd = True
    if kind == "short":
        data = data[:32]
    elif kind == "classic":
        data, fd = data[:8], False
    elif kind == "bad_version":
        data[VERSION_OFFSET] = 0x7F
    else:
        data[4] = SAMPLES_PER_FRAME + 1
    assert len(data) in (8, 32, FRAME_BYTES)
    return bytes(data), fd

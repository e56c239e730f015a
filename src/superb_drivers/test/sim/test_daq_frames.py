"""The simulated DAQ's framing: samples queued into whole frames in order, gaps drop the oldest,
malformed frames are what the load-cell decoder must refuse."""

from __future__ import annotations

import can
import numpy as np
import pytest
from superb_drivers.loadcell.frames import (
    DEFAULT_ARBITRATION_ID,
    FRAME_BYTES,
    SAMPLES_PER_FRAME,
    batch_from_messages,
)
from superb_drivers.sim.daq_frames import MALFORMED_KINDS, PendingSamples, malformed_frame


def samples(k0: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    raw = (np.arange(k0, k0 + n, dtype=np.int32)[:, None] * [1, 10, 100]).astype(np.int32)
    return raw, np.arange(k0, k0 + n) % 7 == 0


def test_whole_frames_leave_in_order_and_the_rest_waits() -> None:
    q = PendingSamples()
    q.append(*samples(0, 4), k_next=4)
    assert q.take_frames() is None and q.n == 4
    q.append(*samples(4, 11), k_next=15)
    first, raw, over = q.take_frames()  # type: ignore[misc]
    assert first == 0 and raw.shape == (2 * SAMPLES_PER_FRAME, 3)
    assert np.array_equal(raw[:, 0], np.arange(12))
    assert np.array_equal(over, np.arange(12) % 7 == 0)
    assert (q.first, q.n) == (12, 3)
    q.append(*samples(15, 3), k_next=18)
    first, raw, _ = q.take_frames()  # type: ignore[misc]
    assert first == 12 and np.array_equal(raw[:, 0], np.arange(12, 18)) and q.n == 0


def test_a_gap_drops_the_oldest_samples_and_moves_the_counter() -> None:
    q = PendingSamples()
    q.append(*samples(100, 5), k_next=105)
    q.append(*samples(105, 5), k_next=110)
    q.drop_oldest(3)
    assert (q.first, q.n) == (103, 7)
    first, raw, _ = q.take_frames()  # type: ignore[misc]
    assert first == 103 and np.array_equal(raw[:, 0], np.arange(103, 109))


@pytest.mark.parametrize("kind", MALFORMED_KINDS)
def test_malformed_frames_are_refused_by_the_decoder(kind: str) -> None:
    data, fd = malformed_frame(kind)
    assert fd == (kind != "classic")
    assert len(data) == {"short": 32, "classic": 8}.get(kind, FRAME_BYTES)
    msg = can.Message(arbitration_id=DEFAULT_ARBITRATION_ID, is_extended_id=False, is_fd=fd,
                      data=data)
    batch = batch_from_messages([msg], DEFAULT_ARBITRATION_ID)
    assert len(batch.frames) == 0 and sum(batch.rejected.values()) == 1, batch.rejected


def test_an_unknown_malformed_kind_is_refused() -> None:
    with pytest.raises(ValueError, match="short"):
        malformed_frame("garbled")

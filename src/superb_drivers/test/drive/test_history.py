"""The SYNC history (drive.history, no bus): setpoints by SYNC number, TPDO attribution by
receive time, feedback complete per SYNC."""

from __future__ import annotations

import math
import time

from superb_drivers.drive.history import ATTRIBUTION_DEPTH, HIST, SyncHistory


def sent_history(n: int, t0: float, period: float = 1e-3) -> SyncHistory:
    """SYNCs 1..n begun with setpoints (m, -m) and sent at t0 + m * period."""
    h = SyncHistory(2)
    for m in range(1, n + 1):
        h.begin(m, [float(m), -float(m)], stamp=100.0 + m)
        h.mark_sent(m, t0 + m * period)
    return h


def test_setpoints_are_kept_by_sync_number_until_overwritten():
    h = sent_history(10, time.time())
    assert h.setpoint(7, 0) == 7.0 and h.setpoint(7, 1) == -7.0
    assert h.setpoint(11, 0) is None  # not sent yet
    h2 = sent_history(HIST + 3, time.time())
    assert h2.setpoint(3, 0) is None  # its slot now holds SYNC HIST + 3
    assert h2.setpoint(HIST + 3, 1) == -float(HIST + 3)


def test_a_frame_answers_the_newest_sync_sent_before_it():
    t0 = time.time() - 0.5
    h = sent_history(40, t0)
    assert h.sync_of(t0 + 20e-3 + 1e-7) == 20
    assert h.sync_of(t0 + 20.9e-3) == 20
    assert h.sync_of(t0 + 21e-3) == 21  # sent at that very time
    assert h.sync_of(t0 + 1.0) == 40  # later than all: the newest
    h.begin(41, [0.0, 0.0], 0.0)  # begun, not sent: nothing answers it yet
    assert h.sync_of(t0 + 0.4) == 40


def test_frames_without_a_usable_timestamp_are_not_attributed():
    t0 = time.time() - 0.5
    h = sent_history(ATTRIBUTION_DEPTH + 10, t0)
    assert h.sync_of(None) == 0
    assert h.sync_of(0.0) == 0
    assert h.sync_of(123.4) == 0  # a clock of the interface's own, far from the host's
    assert h.sync_of(t0 + 0.5e-3) == 0  # before the first SYNC
    assert h.sync_of(t0 + 5e-3 + 1e-7) == 0  # older than the attribution depth
    assert h.sync_of(t0 + 11e-3 + 1e-7) == 11


def test_stamps_of_known_syncs_and_the_receive_time_otherwise():
    h = sent_history(5, time.time())
    assert h.stamp(3) == 103.0
    before = time.time()
    assert before <= h.stamp(6) <= time.time()  # unknown: when asked
    assert before <= h.stamp(0) <= time.time()


def test_feedback_of_a_sync_is_complete_once_every_axis_answered():
    h = sent_history(5, time.time())
    h.store_feedback(4, 0, 1.0, 2.0, 3.0)
    assert h.feedback_of(4, [0, 1]) is None
    assert h.feedback_of(4, [0]) is not None
    h.store_feedback(4, 1, -1.0, -2.0, -3.0)
    values = h.feedback_of(4, [0, 1])
    assert values is not None and values.tolist() == [[1.0, 2.0, 3.0], [-1.0, -2.0, -3.0]]
    values[0, 0] = math.nan  # a copy
    assert h.feedback_of(4, [0, 1])[0, 0] == 1.0
    h.store_feedback(4 + HIST, 0, 9.0, 9.0, 9.0)  # the same slot, a later SYNC
    assert h.feedback_of(4, [0]) is None


def test_sync_statistics_read_while_the_sync_thread_appends() -> None:
    """drive_node reads the SYNC period/lateness tails while the SYNC thread appends to them:
    the read must never fail ("deque mutated during iteration")."""
    import collections
    import threading

    from superb_drivers.drive.cycle import _tail

    values: collections.deque[float] = collections.deque(maxlen=20_000)
    stop = threading.Event()

    def append() -> None:
        i = 0
        while not stop.is_set():
            values.append(float(i))
            i += 1

    writer = threading.Thread(target=append)
    writer.start()
    try:
        for _ in range(2000):  # the old read failed a few times in 2000
            assert _tail(values, 1000).size <= 1000
            _tail(values, None)
    finally:
        stop.set()
        writer.join()

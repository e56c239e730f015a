"""Real-time set-up (superb_drivers.drive.realtime): what is achieved or why not, never a crash."""

from __future__ import annotations

import gc
import os
import sys
import threading

import pytest
from superb_drivers.drive.realtime import SWITCH_INTERVAL_S, make_realtime, set_fifo


def in_thread(fn):
    """Run ``fn`` in a thread of its own (scheduling is per thread: the test's stays as it is)."""
    out: list[object] = []
    t = threading.Thread(target=lambda: out.append(fn()))
    t.start()
    t.join(timeout=10.0)
    return out[0]


def test_fifo_is_set_for_the_calling_thread_or_the_reason_is_given():
    def attempt():
        why = set_fifo(10)
        return why, os.sched_getscheduler(0)

    why, policy = in_thread(attempt)
    if why is None:
        assert policy == os.SCHED_FIFO
    else:
        assert "not permitted" in why and policy != os.SCHED_FIFO
    assert os.sched_getscheduler(0) != os.SCHED_FIFO  # this thread untouched


def test_a_priority_out_of_range_is_refused_with_the_range():
    why = in_thread(lambda: set_fifo(500))
    assert why is not None and "outside" in why


def test_priority_zero_leaves_the_scheduler_and_still_freezes_gc():
    before = sys.getswitchinterval()
    try:
        report = in_thread(lambda: make_realtime(0))
        assert report.fifo_priority == 0 and not report.memory_locked
        assert report.gc_frozen and gc.get_freeze_count() > 0
        assert sys.getswitchinterval() == pytest.approx(SWITCH_INTERVAL_S)
        assert report.summary().startswith("SCHED_OTHER")
    finally:
        gc.unfreeze()
        sys.setswitchinterval(before)

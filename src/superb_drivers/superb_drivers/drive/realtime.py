"""Real-time set-up of a cyclic process (no ROS): SCHED_FIFO, locked memory, frozen GC.

A Python loop of 1 ms on a machine whose cores are busy is late by several periods at p99 under
the default scheduler; under SCHED_FIFO the kernel runs it as soon as its sleep ends. Each step
is tried and reported; one that is not permitted (no root, no CAP_SYS_NICE, a container without
RT budget) leaves the process as it was, and the report says why (:class:`RealtimeReport`).

- :func:`set_fifo`: SCHED_FIFO for the calling thread (Linux scheduling is per thread; threads
  started afterwards inherit it);
- :func:`lock_memory`: ``mlockall(MCL_CURRENT | MCL_FUTURE)``: no page fault in the cycle;
- :func:`freeze_gc`: everything allocated so far leaves the collector's generations
  (``gc.freeze``) and full collections become rare (a full pass over a big heap stalls the
  cycle: docs/drives.md, "Simulated time").
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import os
import sys
from dataclasses import dataclass, field

MCL_CURRENT, MCL_FUTURE = 1, 2
SWITCH_INTERVAL_S = 1e-4  # a thread waiting for the GIL gets it within this (default 5 ms)


@dataclass
class RealtimeReport:
    """What :func:`make_realtime` achieved; ``fallbacks`` says what was not permitted."""

    fifo_priority: int = 0  # 0: the default scheduler
    memory_locked: bool = False
    gc_frozen: bool = False
    fallbacks: list[str] = field(default_factory=list)

    def summary(self) -> str:
        parts = [f"SCHED_FIFO {self.fifo_priority}" if self.fifo_priority else "SCHED_OTHER",
                 "memory locked" if self.memory_locked else "memory not locked",
                 "gc frozen" if self.gc_frozen else "gc as usual"]
        text = ", ".join(parts)
        return text + (f" (fallback: {'; '.join(self.fallbacks)})" if self.fallbacks else "")


def set_fifo(priority: int, thread_id: int = 0) -> str | None:
    """SCHED_FIFO at ``priority`` (1-99) for the calling thread (``thread_id`` 0) or the thread
    of that native id (``threading.Thread.native_id``); None, or why not."""
    if not hasattr(os, "sched_setscheduler"):
        return "no sched_setscheduler on this platform"
    low, high = os.sched_get_priority_min(os.SCHED_FIFO), os.sched_get_priority_max(os.SCHED_FIFO)
    if not low <= priority <= high:
        return f"priority {priority} outside {low}..{high}"
    try:
        os.sched_setscheduler(thread_id, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as exc:
        return f"SCHED_FIFO {priority} not permitted ({exc.strerror})"
    return None


def lock_memory() -> str | None:
    """mlockall current and future pages; None, or why not."""
    name = ctypes.util.find_library("c")
    if name is None or not sys.platform.startswith("linux"):
        return "no libc mlockall here"
    libc = ctypes.CDLL(name, use_errno=True)
    if libc.mlockall(MCL_CURRENT | MCL_FUTURE) != 0:
        return f"mlockall failed ({os.strerror(ctypes.get_errno())})"
    return None


def freeze_gc() -> None:
    """Move every object allocated so far out of the collector's generations, and make the
    generation-2 passes (over whatever is new) rarer."""
    gc.collect()
    gc.freeze()
    threshold0, threshold1, _ = gc.get_threshold()
    gc.set_threshold(threshold0, threshold1, 100)


def make_realtime(priority: int) -> RealtimeReport:
    """All of the above for a cyclic process (``priority`` 0: the scheduler is left alone), plus
    a short GIL switch interval so that the cyclic thread is not kept waiting by the process'
    other threads."""
    report = RealtimeReport()
    if priority > 0:
        why = set_fifo(priority)
        if why is None:
            report.fifo_priority = priority
        else:
            report.fallbacks.append(why)
        why = lock_memory()
        if why is None:
            report.memory_locked = True
        else:
            report.fallbacks.append(why)
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    freeze_gc()
    report.gc_frozen = True
    return report

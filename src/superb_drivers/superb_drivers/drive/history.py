"""The last ``HIST`` SYNC cycles: what was sent with each SYNC and what the drives answered.

SYNC number m (1-based) lives at slot ``m % HIST``, tagged with m so that a slot overwritten by a
later cycle is recognised. Per SYNC: its stamp (unix time it was sent, or in catch-up mode when
it was due), the time it actually went out (to tell which SYNC a TPDO answers), the position
setpoints sent with it, and per axis the feedback (position, velocity, torque) that answers it.

TPDO number n answers SYNC n and reports the position reached at that SYNC, i.e. the setpoint of
SYNC n - 1 (CSP interpolation): the following error compares the two.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

HIST = 512  # cycles of setpoint history (feedback later than this is not checked)
ATTRIBUTION_DEPTH = 64  # SYNCs back that a TPDO may answer (a drive answers within the cycle)


class SyncHistory:
    """Ring buffers of the recent SYNCs (written by the SYNC thread, read by the bus thread)."""

    def __init__(self, n_axes: int) -> None:
        self.stamps = np.zeros(HIST)  # unix stamp of SYNC m: feedback of SYNC m is stamped so
        self.sent = np.full(HIST, np.inf)  # unix time SYNC m was sent (inf until then)
        self.setpoints = np.zeros((HIST, n_axes))  # position setpoints sent with SYNC m
        self.tags = np.full(HIST, -1, dtype=np.int64)  # which SYNC each slot holds
        self.feedback = np.zeros((HIST, n_axes, 3))  # (position, velocity, torque) of SYNC n
        self.feedback_tags = np.full((HIST, n_axes), -1, dtype=np.int64)
        self.newest = 0  # number of the newest SYNC begun (possibly being sent right now)

    def begin(self, m: int, setpoints: Sequence[float], stamp: float) -> None:
        """SYNC ``m`` is about to be sent with these setpoints; no TPDO answers it yet."""
        i = m % HIST
        self.setpoints[i] = setpoints
        self.stamps[i] = stamp
        self.sent[i] = np.inf
        self.tags[i] = m
        self.newest = m

    def mark_sent(self, m: int, unix_time: float) -> None:
        self.sent[m % HIST] = unix_time

    def setpoint(self, m: int, k: int) -> float | None:
        """Position setpoint of axis ``k`` sent with SYNC ``m``; None if no longer known."""
        i = m % HIST
        return float(self.setpoints[i, k]) if self.tags[i] == m else None

    def stamp(self, n: int) -> float:
        """Unix time stamp of SYNC number ``n``, at which the drive sampled its TPDOs (the
        reception time if that SYNC is not known)."""
        if n > 0 and self.tags[n % HIST] == n:
            return float(self.stamps[n % HIST])
        return time.time()

    def sync_of(self, frame_time: float | None) -> int:
        """Number of the newest SYNC sent before a frame with this (unix) timestamp: the SYNC
        whose synchronous TPDOs it carries (a drive answers a SYNC within the cycle). 0 when the
        frame has no timestamp or is older than the recent SYNCs. Unlike counting TPDOs, a lost
        frame does not shift every later attribution. The timestamp must be on the host's
        clock (socketcan, the virtual buses); an interface that stamps frames on a clock of its
        own (more than 1 s off) gets 0, and the caller counts frames instead."""
        if not frame_time or abs(frame_time - time.time()) > 1.0:
            return 0
        m = self.newest
        for _ in range(ATTRIBUTION_DEPTH):
            if m <= 0:
                break
            if self.tags[m % HIST] == m and self.sent[m % HIST] <= frame_time:
                return m
            m -= 1
        return 0

    def store_feedback(self, n: int, k: int, position: float, velocity: float,
                       torque: float) -> None:
        """Axis ``k``'s answer to SYNC ``n``: its position then, with the velocity and torque of
        its latest TPDO2 (rad, rad/s, Nm)."""
        self.feedback[n % HIST, k] = (position, velocity, torque)
        self.feedback_tags[n % HIST, k] = n

    def feedback_of(self, n: int, axes: Sequence[int]) -> np.ndarray | None:
        """A copy of the feedback of SYNC ``n`` (axes x (position, velocity, torque)) if every
        axis of ``axes`` has answered it, else None."""
        tags = self.feedback_tags[n % HIST]
        if all(tags[k] == n for k in axes):
            return self.feedback[n % HIST].copy()
        return None

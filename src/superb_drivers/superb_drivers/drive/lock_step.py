"""The lock-stepped SYNC schedule against simulated drives (``MasterConfig.lock_step``).

Cycle n runs at simulated time ``t0 + n T`` (:class:`.clock.LockStepClock` held there), and the
SYNC of cycle n + 1 goes out only once every drive answered SYNC n with its TPDO1, so plant time,
the master's watchdogs and the stamps advance together, one period per cycle, however the
machine schedules the processes. What the wall clock still decides:

- **The real-time-factor cap** (``real_time_factor``): cycle n is not run before the wall
  clock's ``n T / factor`` since the start (1.0: never faster than real time; 0: as fast as the
  drives answer). A cycle that is late on that schedule is run at once, back to back with the
  next ones (nothing is skipped: the plant only slows down).
- **The stamps' lag** (unix stamps of the setpoints, the SYNC frame, the feedback: the start's
  date plus simulated time): the other nodes still run on the wall clock, so at rest the stamps
  may lag it by at most ``sync_catch_up`` and while a profile runs by at most
  ``sync_catch_up_in_profile``; beyond that the schedule slips (the stamps jump forward by the
  excess; simulated time and the watchdogs do not jump).
- **The guard** (``lock_step_guard``): no drive answering a SYNC for that long means the
  simulated clock stopped (the devices' process dead or hung). That is reported (``on_stopped``,
  the master's safety stop) and the cycle goes on without waiting, on the wall clock's pace,
  until a drive answers again. Once one drive has answered, the others get
  ``lock_step_straggler`` more; one that does not answer is not waited for from then on (its
  feedback timeout counts, in simulated time) until it answers again.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from superb_drivers.drive.clock import LockStepClock
from superb_drivers.drive.config import MasterConfig
from superb_drivers.drive.state import MasterState

__all__ = ["LockStepPacer"]


class LockStepPacer:
    """The schedule of one run of the lock-stepped SYNC loop (module docstring): call
    :meth:`next_cycle` before computing a cycle and :meth:`await_answers` after its SYNC."""

    def __init__(self, config: MasterConfig, state: MasterState,
                 on_stopped: Callable[[str], None]) -> None:
        if not isinstance(state.clock, LockStepClock):
            raise TypeError("the lock-stepped loop needs the master's LockStepClock")
        self.config = config
        self.state = state
        self.clock: LockStepClock = state.clock
        self.on_stopped = on_stopped
        n_axes = len(state.axes)
        self.t0 = self.clock.start()  # s, simulated time of cycle 0
        self.wall0 = time.monotonic()  # s, wall time cycle 0 is due (moved by a slip)
        self.stamp0 = time.time()  # unix time of cycle 0 (moved by a slip)
        self.n = 0  # the cycle about to run
        self.slipped = 0.0  # s the stamps slipped forward so far
        self.clock_stops = 0  # times the guard found no drive answering
        self.waited = 0.0  # s of wall time spent waiting for answers
        self._expect = set(range(n_axes))  # axes whose answer the next SYNC waits for
        self._counts = [0] * n_axes  # TPDO1 counts when the SYNC went out

    @property
    def expected(self) -> frozenset[int]:
        """The axes the next SYNC's answers are waited for."""
        return frozenset(self._expect)

    def next_cycle(self, moving: bool) -> tuple[float, float, float]:
        """Wait until the cycle may run (the cap); hold the clock at its time. Returns (its
        simulated time, its unix stamp, how late it is on the wall schedule, s)."""
        cfg = self.config
        T = cfg.sync_period
        factor = cfg.real_time_factor if cfg.real_time_factor > 0 or not self._expect else 0.0
        if not self._expect and factor == 0.0:
            factor = 1.0  # nobody answers: the wall clock paces the cycle
        late = 0.0
        if factor > 0:
            due = self.wall0 + self.n * T / factor
            lead = min(cfg.sync_lead, 0.5 * T)
            delay = due - lead - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            late = max(0.0, time.monotonic() - due)
            bound = cfg.sync_catch_up_in_profile if moving else cfg.sync_catch_up
            if late > bound:
                slip = late - bound
                self.wall0 += slip
                self.stamp0 += slip * factor
                self.slipped += slip * factor
                late = bound
        t = self.t0 + self.n * T
        self.clock.hold(t)
        return t, self.stamp0 + self.n * T, late

    def sync_going_out(self) -> None:
        """The cycle's SYNC is about to be sent: its answers count from here."""
        self.state.answered.clear()
        self._counts = [a.feedback_count for a in self.state.axes]

    def await_answers(self) -> None:
        """Wait until the expected drives answered the SYNC just sent (module docstring)."""
        cfg = self.config
        axes = self.state.axes
        answered: set[int] = set()
        start = time.monotonic()
        first: float | None = None
        while True:
            self.state.answered.clear()
            answered = {k for k, a in enumerate(axes) if a.feedback_count > self._counts[k]}
            if self._expect <= answered:
                break
            now = time.monotonic()
            if answered:
                first = now if first is None else first
                if now - first >= cfg.lock_step_straggler:
                    break
                left = cfg.lock_step_straggler - (now - first)
            else:
                if now - start >= cfg.lock_step_guard:
                    self.clock_stops += 1
                    self.on_stopped(
                        "simulated clock stopped: no simulated drive answered a SYNC within "
                        f"{cfg.lock_step_guard:g} s of wall time (the simulated devices' "
                        "process is dead or hung)")
                    break
                left = cfg.lock_step_guard - (now - start)
            self.state.answered.wait(left)
        self.waited += time.monotonic() - start
        self._expect = answered
        self.n += 1

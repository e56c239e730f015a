"""The drive master's time base: every watchdog, timeout and stop ramp of the master reads it.

Two clocks meet one contract (:class:`MasterClock`):

- :class:`WallClock`, the real bus: ``time.monotonic()``.
- :class:`LockStepClock`, against simulated drives (``MasterConfig.lock_step``): while the SYNC
  loop runs, time is the loop's cycle count times the period (:meth:`LockStepClock.hold`, one
  call per cycle), so it advances only as fast as the simulated drives answer the SYNCs and
  the plant steps. A starved machine then slows the simulation down instead of firing the
  master's watchdogs (feedback timeout, heartbeat loss, the stop's settle time). While the loop
  does not run (configured, not active) it follows the wall clock from where the loop left it
  (:meth:`LockStepClock.release`), so it never jumps and never runs backwards.

Times are seconds on the monotonic clock's scale; only differences are meaningful.
"""

from __future__ import annotations

import threading
import time
from typing import Protocol

__all__ = ["LockStepClock", "MasterClock", "WallClock"]


class MasterClock(Protocol):
    """What the master's parts read the time from."""

    def now(self) -> float:
        """The master's time (s, monotonic: never decreases)."""
        ...


class WallClock:
    """The master's time on the real bus: the wall clock (``time.monotonic``)."""

    def now(self) -> float:
        return time.monotonic()


class LockStepClock:
    """Simulated time: held at the running cycle's time by the SYNC loop, else the wall clock
    from where the loop released it (module docstring). Thread-safe."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._held: float | None = None  # the cycle's time while the loop holds the clock
        self._offset = 0.0  # s the simulated time is behind the wall clock while released

    def now(self) -> float:
        held = self._held
        if held is not None:
            return held
        return time.monotonic() - self._offset

    def start(self) -> float:
        """The SYNC loop starts: the clock stops following the wall clock and reads, until
        :meth:`hold` moves it, the time it read now (returned: the loop's time 0)."""
        with self._lock:
            t = self.now()
            self._held = t
            return t

    def hold(self, t: float) -> None:
        """The SYNC loop's cycle at ``t`` (s) runs: the clock reads ``t`` until the next call or
        :meth:`release`. ``t`` earlier than the clock reads is ignored (time never goes back)."""
        with self._lock:
            if self._held is None or t >= self._held:
                self._held = t

    def release(self) -> None:
        """The loop stopped: follow the wall clock from the time it held."""
        with self._lock:
            if self._held is not None:
                self._offset = time.monotonic() - self._held
                self._held = None

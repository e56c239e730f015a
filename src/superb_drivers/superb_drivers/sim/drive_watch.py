"""A simulated drive's watch over its master: the heartbeat consumer (0x1016) and the RPDO
deadline (the RPDO event timer, 0x1400 sub 5), as a CiA 402 drive monitors them.

An expiry must be seen on two consecutive checks: frames that are queued but not yet processed
(the simulating process was descheduled) get one check to arrive. Times are s on one clock
(the drive set's clock, :meth:`.drive.SimulatedDriveSet.now`: plant time while SYNCs come).
"""

from __future__ import annotations

__all__ = ["CommWatch"]


class CommWatch:
    """What the drive has seen of its master's heartbeat and RPDOs, and when it counts as lost."""

    def __init__(self) -> None:
        self.hb_last: float | None = None  # s, the newest heartbeat (None: none yet, no watch)
        self.hb_lost = False
        self._suspect_hb = False
        self._suspect_rpdo = False

    def reset_heartbeat(self) -> None:
        """Watch the heartbeat afresh from the next one received (a new consumer time, a reset,
        power back)."""
        self.hb_last = None
        self.hb_lost = False

    def on_heartbeat(self, now: float) -> None:
        """A heartbeat of the producer watched came at ``now``."""
        self.hb_last = now
        self.hb_lost = False

    def heartbeat_lost(self, now: float, consumer: int) -> bool:
        """Whether the heartbeat is lost as of ``now``, with 0x1016 sub 1 = ``consumer``
        (producer id << 16 | time in ms; time 0: not watched). True once per loss."""
        timeout = (consumer & 0xFFFF) / 1000.0
        late = (timeout > 0 and self.hb_last is not None and not self.hb_lost
                and now - self.hb_last > timeout)
        lost = late and self._suspect_hb
        if lost:
            self.hb_lost = True
        self._suspect_hb = late
        return lost

    def rpdo_lost(self, now: float, last_rpdo: float | None, timer: float) -> bool:
        """Whether the RPDO deadline counts as missed as of ``now``: the newest RPDO came at
        ``last_rpdo`` (None: none, or not watched in this state), more than the event timer
        ``timer`` (s; 0: no deadline) ago, on this check and the one before."""
        late = timer > 0 and last_rpdo is not None and now - last_rpdo > timer
        lost = late and self._suspect_rpdo
        self._suspect_rpdo = late and not lost
        return lost

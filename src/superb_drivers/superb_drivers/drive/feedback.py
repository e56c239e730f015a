"""The drives' feedback: TPDO1/TPDO2 decoded into the axes, attributed to the SYNC they answer,
and read back as one coherent sample per SYNC (what the ROS node publishes as joint_states).

TPDO1 (statusword, position) answers every SYNC; TPDO2 (velocity, torque) only every
``TPDO2_EVERY``-th one (:mod:`.configure`). The sample of a SYNC therefore has the position
sampled at that SYNC and the velocity and torque of the last TPDO2 at or before it (held up to
``TPDO2_EVERY - 1`` SYNCs: 9 ms at 1 kHz); a TPDO2 that answers the same SYNC as the TPDO1
already stored replaces the held values of that SYNC."""

from __future__ import annotations

from collections.abc import Callable, Iterable

import canopen

from superb_drivers.drive import cia402 as c
from superb_drivers.drive.configure import TPDO1, TPDO2
from superb_drivers.drive.history import HIST, SyncHistory
from superb_drivers.drive.state import FeedbackSample, MasterState
from superb_drivers.drive.units import permille_to_nm

#: s (master clock) without feedback from an axis: left out of the coherent sample
FEEDBACK_STALE = 0.5


class FeedbackReceiver:
    """TPDO callbacks (bus thread) and the feedback samples (any thread)."""

    def __init__(self, state: MasterState, history: SyncHistory) -> None:
        self.state = state
        self.history = history

    def tpdo1_callback(self, k: int) -> Callable[[canopen.pdo.PdoMap], None]:
        axis = self.state.axes[k]
        state, history = self.state, self.history
        clock = state.clock

        def cb(m: canopen.pdo.PdoMap) -> None:
            if len(m.data) != TPDO1.size:
                return  # counted as malformed by the frame monitor
            sw, pos = TPDO1.unpack(m.data)
            with state.lock:
                axis.statusword = sw
                axis.state = c.decode_statusword(sw)
                axis.position = pos / axis.counts_per_rad
                axis.feedback_count += 1
                if state.lock_step:
                    axis.feedback_sync = history.newest
                else:
                    axis.feedback_sync = (history.sync_of(m.timestamp)
                                          or axis.feedback_sync + 1)
                axis.feedback_time = clock.now()
                axis.feedback_stamp = history.stamp(axis.feedback_sync)
                # complete at once: velocity and torque of the last TPDO2 (held)
                history.store_feedback(axis.feedback_sync, k, axis.position, axis.velocity,
                                       axis.effort)
            state.answered.set()  # (lock-step: the SYNC loop waits for the answers)
        return cb

    def tpdo2_callback(self, k: int) -> Callable[[canopen.pdo.PdoMap], None]:
        axis = self.state.axes[k]
        state, history = self.state, self.history
        clock = state.clock

        def cb(m: canopen.pdo.PdoMap) -> None:
            if len(m.data) != TPDO2.size:
                return
            vel, tq = TPDO2.unpack(m.data)
            with state.lock:
                axis.velocity = vel / axis.counts_per_rad
                axis.effort = permille_to_nm(tq, axis.rated_torque)
                axis.velocity_count += 1
                axis.velocity_time = clock.now()
                axis.velocity_after = axis.feedback_count
                # a drive sends TPDO2 right after its TPDO1 of the same SYNC (a lower COB-ID:
                # first on the bus): that SYNC's sample gets the values sampled with it (in
                # lock-step: the drive's TPDO1 of the next SYNC cannot have come yet)
                n = (axis.feedback_sync if state.lock_step
                     else history.sync_of(m.timestamp) or axis.feedback_sync)
                if n == axis.feedback_sync:
                    history.store_feedback(n, k, axis.position, axis.velocity, axis.effort)
        return cb

    def sample(self, at: int | None = None) -> FeedbackSample | None:
        """Feedback of one SYNC: the position every answering axis reported at that SYNC, with
        the velocity and torque of its last TPDO2 (at that SYNC or up to ``TPDO2_EVERY - 1``
        before), and the SYNC's stamp. ``at``: that SYNC's number, None for the newest complete one;
        None if it is not (or no longer) complete in the history.

        An axis that has not answered for ``FEEDBACK_STALE`` s (a dead drive) keeps its last
        values; the others are one coherent sample."""
        now = self.state.clock.now()
        axes = self.state.axes
        with self.state.lock:
            live = [k for k, a in enumerate(axes)
                    if a.feedback_count > 0 and now - a.feedback_time < FEEDBACK_STALE]
            if not live:
                return None
            newest = min(axes[k].feedback_sync for k in live)
            if at is not None:
                candidates: Iterable[int] = (at,) if newest - HIST < at <= newest else ()
            else:
                candidates = range(newest, max(0, newest - 8), -1)
            for n in candidates:
                values = self.history.feedback_of(n, live)
                if values is not None:
                    for k, a in enumerate(axes):
                        if k not in live:
                            values[k] = (a.position, a.velocity, a.effort)
                    return FeedbackSample(n, self.history.stamp(n), values[:, 0].tolist(),
                                          values[:, 1].tolist(), values[:, 2].tolist())
        return None

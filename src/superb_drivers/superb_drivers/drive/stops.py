"""The one stop of the drive master: every way motion ends goes through it (no ROS).

A stop is produced by the SYNC cycle itself (:meth:`StopController.advance`, called every cycle
with the state lock held), so nothing outside the cycle, neither an SDO round trip nor a thread
of drive_node, stands between the decision and the setpoints:

1. the setpoints of every enabled axis follow a planned ramp to rest from the velocity of the
   last two setpoints sent (:func:`.stopping.plan_stop`: the gentlest ramp of the cause that
   keeps the axis inside its range, up to the quick-stop ramp), each checked by the cycle's
   guard like any other setpoint;
2. the final setpoint is held until the axis is at rest: :data:`REST_SAMPLES` fresh position
   samples (TPDO1, every SYNC) in a row within :data:`REST_POSITION` of it and moving slower
   than :data:`REST_VELOCITY` (at most :data:`MAX_SETTLE_S`, then it goes on and says so);
3. then, when the cause asks for it, the axes are disabled by the controlword in RPDO2, which
   the drive latches at the next SYNC, and the stop ends once their statuswords say so.

Where no ramp keeps an axis in range, or the cause needs the drive's own reaction (a following
error, lost feedback, a lost heartbeat, a setpoint the master itself refused), the quick-stop
controlword goes out in RPDO2 with the next SYNC: the drive ramps down on its own quick-stop ramp
(0x6085, the same deceleration as the planned ramp, which the setpoints keep following so that
what is recorded is what the drive does), stays in QUICK STOP ACTIVE (0x605A = 6) holding the
axis, and is disabled once at rest. :attr:`ActiveStop.how` says which happened and why.

What each cause does is one table, :data:`REACTIONS`.
"""

from __future__ import annotations

import logging
import struct
from collections.abc import Callable

import numpy as np

from superb_drivers.drive import cia402 as c
from superb_drivers.drive.config import MasterConfig
from superb_drivers.drive.state import ActiveStop, AxisStop, MasterState, Reaction, StopCause
from superb_drivers.drive.stopping import plan_stop

LOG = logging.getLogger(__name__)

CONTROLWORD_RPDO = struct.Struct("<H")  # RPDO2: controlword 0x6040 (u16)
REST_VELOCITY = 0.05  # rad/s: an axis slower than this (from its positions) counts as at rest
REST_POSITION = 0.005  # rad: ... and this close to its last setpoint
REST_SAMPLES = 10  # fresh position samples at rest in a row before the stop ends
MAX_SETTLE_S = 1.0  # s: an axis not at rest this long after its last setpoint: goes on, logged
CONTROLWORD_REPEAT = 5  # cycles a controlword is sent again while no statusword confirms it


REACTIONS: dict[StopCause, Reaction] = {
    StopCause.CANCEL: Reaction(quick_ramp=False, drive_quick_stop=False, disable=False,
                               disarm=False),
    StopCause.OPERATOR: Reaction(quick_ramp=True, drive_quick_stop=False, disable=True,
                                 disarm=True),
    StopCause.DISABLE: Reaction(quick_ramp=False, drive_quick_stop=False, disable=True,
                                disarm=True),
    StopCause.DEACTIVATE: Reaction(quick_ramp=False, drive_quick_stop=False, disable=True,
                                   disarm=True),
    StopCause.SAFETY: Reaction(quick_ramp=True, drive_quick_stop=False, disable=True,
                               disarm=True),
    StopCause.DRIVE_REACTION: Reaction(quick_ramp=True, drive_quick_stop=True, disable=True,
                                       disarm=True),
}


def _join(a: Reaction, b: Reaction) -> Reaction:
    """The reaction of two causes together: the harder of each."""
    return Reaction(a.quick_ramp or b.quick_ramp, a.drive_quick_stop or b.drive_quick_stop,
                    a.disable or b.disable, a.disarm or b.disarm)


class StopController:
    """Begins stops (any thread) and runs them (SYNC thread, state lock held)."""

    def __init__(self, config: MasterConfig, state: MasterState,
                 on_event: Callable[[str], None]) -> None:
        self.config = config
        self.state = state
        self.on_event = on_event
        #: the last two setpoints sent to each axis (the cycle keeps them; None: not enabled)
        self.sent: list[tuple[float, float] | None] = [None] * len(state.axes)

    # --- any thread ------------------------------------------------------------------------------
    def begin(self, cause: StopCause, reason: str) -> ActiveStop | None:
        """Start a stop of every enabled axis (or join the one in progress: the harder reaction
        of the two, replanned from the setpoints sent last). None when no axis is enabled and
        nothing is stopping (there is nothing to stop)."""
        state = self.state
        with state.lock:
            current = state.stop
            reaction = REACTIONS[cause]
            if current is not None and not current.done.is_set():
                joined = _join(current.reaction, reaction)
                if cause not in current.causes:
                    current.causes.append(cause)
                    current.reason += f"; then {reason}"
                if reaction.disarm:
                    state.armed = False
                if joined != current.reaction:
                    replan = (joined.quick_ramp != current.reaction.quick_ramp
                              or joined.drive_quick_stop != current.reaction.drive_quick_stop)
                    current.reaction = joined
                    if replan and not current.disabling:
                        current.axes = self._plan([a.k for a in current.axes], joined, current)
                        current.index = 0
                        current.plan_end = None
                        self._degrade(current)
                    current.how = self._describe(current)
                    LOG.info("stop joined by %s (%s): %s", cause.value, reason, current.how)
                return current
            targets = [k for k, a in enumerate(state.axes)
                       if (a.enabled or a.state == c.State.QUICK_STOP_ACTIVE)
                       and not (a.locked or a.lock_pending)]
            state.stop_generation += 1
            if reaction.disarm:
                state.armed = False
            if not targets:
                return None
            stop = ActiveStop([cause], reason, [], reaction, self.state.clock.now())
            stop.axes = self._plan(targets, reaction, stop)
            degraded = self._degrade(stop)
            stop.how = self._describe(stop)
            state.stop = stop
        LOG.warning("stop (%s): %s; %s", cause.value, reason, stop.how)
        if degraded:
            self.on_event(degraded)
        return stop

    def _degrade(self, stop: ActiveStop) -> str:
        """An axis left to the drive's own quick stop ends disabled (it holds in QUICK STOP
        ACTIVE until then) and disarms the master: the reason, for the safety message ("" when
        every axis has its planned ramp)."""
        whys = [a.why for a in stop.axes if a.follow_position]
        if not whys:
            return ""
        stop.reaction = _join(stop.reaction, REACTIONS[StopCause.DRIVE_REACTION])
        self.state.armed = False
        reason = f"{stop.reason}: {whys[0]}: the drive's own quick stop"
        if not self.state.safety_message:
            self.state.safety_message = reason
        return reason

    def _plan(self, targets: list[int], reaction: Reaction, stop: ActiveStop) -> list[AxisStop]:
        """Per axis: the planned ramp from its last two setpoints, or the drive's own quick
        stop where no ramp keeps it in range."""
        cfg, axes = self.config, self.state.axes
        hardest = max(cfg.cancel_deceleration, cfg.quick_stop_deceleration)
        first = hardest if reaction.quick_ramp else cfg.cancel_deceleration
        out = []
        for k in targets:
            axis = axes[k]
            sent = self.sent[k]
            q0, q1 = sent if sent is not None else (axis.position_setpoint,
                                                    axis.position_setpoint)
            plan = plan_stop([axis.joint_name], cfg.limits, [q0], [q1], cfg.sync_period, first,
                             hardest)
            if isinstance(plan, str):
                LOG.error("%s: the drive's own quick stop", plan)
                out.append(AxisStop(k, np.empty(0), 0.0, drive_quick_stop=True,
                                    follow_position=True, why=plan))
                continue
            out.append(AxisStop(k, plan.positions[:, 0], plan.decelerations[0],
                                drive_quick_stop=reaction.drive_quick_stop))
        return out

    def _describe(self, stop: ActiveStop) -> str:
        parts = []
        for a in stop.axes:
            name = self.state.axes[a.k].joint_name
            if a.follow_position:
                parts.append(f"{name}: drive quick stop ({a.why}; 0x6085 "
                             f"{self.config.quick_stop_deceleration:g} rad/s^2)")
            elif a.drive_quick_stop:
                parts.append(f"{name}: drive quick stop (the fault needs the drive's own "
                             f"reaction), setpoints on the same {a.deceleration:g} rad/s^2 ramp "
                             f"({a.plan.size} cycles)")
            elif a.plan.size:
                parts.append(f"{name}: planned ramp at {a.deceleration:g} rad/s^2 "
                             f"({a.plan.size} cycles)")
            else:
                parts.append(f"{name}: at rest")
        then = "then disabled at rest" if stop.reaction.disable else "then held at rest"
        return "; ".join(parts) + f"; {then}"

    def wait(self, stop: ActiveStop, timeout: float) -> bool:
        """Block until ``stop`` ended (at rest, disabled when asked) or ``timeout`` s passed."""
        return stop.done.wait(timeout)

    def longest(self) -> float:
        """A bound on how long a stop from the velocity limit takes (s): for waits."""
        cfg = self.config
        v = max((lim.velocity for lim in cfg.limits.values()), default=30.0)
        return (v / max(1.0, min(cfg.cancel_deceleration, cfg.quick_stop_deceleration))
                + MAX_SETTLE_S + cfg.state_timeout + 0.5)

    # --- SYNC thread, state lock held ------------------------------------------------------------
    def owns(self, k: int) -> bool:
        """Whether axis k's setpoints come from the stop in progress."""
        stop = self.state.stop
        return stop is not None and any(a.k == k for a in stop.axes)

    def following_position(self, k: int) -> bool:
        stop = self.state.stop
        return stop is not None and any(a.k == k and a.follow_position for a in stop.axes)

    def advance(self, now: float) -> list[tuple[int, int]]:
        """One cycle of the stop in progress: the setpoints of its axes for the SYNC about to be
        sent; returns the controlwords to send with it, as (axis index, controlword)."""
        state = self.state
        stop = state.stop
        if stop is None:
            return []
        axes = state.axes
        i = stop.index
        stop.index += 1
        words: list[tuple[int, int]] = []
        planned_out = True
        for a in stop.axes:
            axis = axes[a.k]
            axis.torque_setpoint = 0.0
            if a.follow_position:  # (ignored by the quick-stopping drive; kept in range)
                lim = self.config.limits.get(axis.joint_name)
                q = axis.position
                if lim is not None:
                    q = min(max(q, lim.position_min), lim.position_max)
                axis.position_setpoint = q
            elif a.plan.size:
                axis.position_setpoint = float(a.plan[min(i, a.plan.size - 1)])
                planned_out = planned_out and i >= a.plan.size - 1
            wanted = None
            if stop.disabling:
                wanted = c.CMD_DISABLE_VOLTAGE
            elif a.drive_quick_stop:
                wanted = c.CMD_QUICK_STOP
            if wanted is not None:
                if a.controlword != wanted:
                    a.controlword, a.controlword_sent = wanted, 0
                if a.controlword_sent < CONTROLWORD_REPEAT and not self._confirmed(a):
                    words.append((a.k, wanted))
                    a.controlword_sent += 1
        if not planned_out:
            return words
        if stop.plan_end is None:
            stop.plan_end = now
        if stop.disabling:
            if all(not (axes[a.k].enabled or axes[a.k].state == c.State.QUICK_STOP_ACTIVE)
                   for a in stop.axes):
                self._finish(stop, now, "disabled at rest")
            elif now - stop.plan_end > MAX_SETTLE_S + self.config.state_timeout:
                self._finish(stop, now, "not disabled: the drives did not confirm "
                             "(statusword); disable by SDO follows")
            return words
        settled = all([self._at_rest(a) for a in stop.axes])  # (each axis sampled every cycle)
        if not settled and now - stop.plan_end > MAX_SETTLE_S:
            LOG.error("stop: not at rest %.2f s after the last setpoint; going on",
                      MAX_SETTLE_S)
            settled = True
        if settled:
            if stop.reaction.disable:
                stop.disabling = True
            else:
                self._finish(stop, now, "held at rest")
        return words

    def _at_rest(self, a: AxisStop) -> bool:
        """Whether axis ``a`` has been at rest for REST_SAMPLES fresh position samples: its
        velocity from consecutive TPDO1 positions (over the SYNCs between them) and, unless
        the drive stops on its own quick stop, its distance from the held setpoint."""
        axis = self.state.axes[a.k]
        now = (axis.feedback_sync, axis.position)
        last, a.sample = a.sample, now
        if last is None or now[0] <= last[0]:
            return a.rest_samples >= REST_SAMPLES  # no fresh sample this cycle
        v = (now[1] - last[1]) / ((now[0] - last[0]) * self.config.sync_period)
        # (a drive on its own quick stop ends where its own ramp takes it)
        near = (a.drive_quick_stop
                or abs(axis.position - axis.position_setpoint) <= REST_POSITION)
        a.rest_samples = a.rest_samples + 1 if abs(v) <= REST_VELOCITY and near else 0
        return a.rest_samples >= REST_SAMPLES

    def _confirmed(self, a: AxisStop) -> bool:
        """Whether the statusword shows what the controlword asked for."""
        st = self.state.axes[a.k].state
        if a.controlword == c.CMD_QUICK_STOP:
            return st != c.State.OPERATION_ENABLED
        return st not in (c.State.OPERATION_ENABLED, c.State.QUICK_STOP_ACTIVE)

    def _finish(self, stop: ActiveStop, now: float, outcome: str) -> None:
        state = self.state
        stop.outcome = f"{outcome} after {now - stop.started:.3f} s"
        run = state.active_run()
        if run is not None:
            if stop.causes == [StopCause.CANCEL]:
                state.finish_run(run, False, f"cancelled: controlled stop done ({stop.how}; "
                                             f"{stop.outcome})")
            else:
                state.finish_run(run, False, f"aborted: {stop.reason} ({stop.how}; "
                                             f"{stop.outcome})")
        state.stop = None
        if stop.reaction.disarm:
            state.armed = False
        for a in stop.axes:
            self.sent[a.k] = None if stop.reaction.disable else self.sent[a.k]
        stop.done.set()
        LOG.warning("stop (%s) done: %s", stop.cause.value, stop.outcome)

"""The cyclic loop of the master: the SYNC producer on its schedule (with the simulation's
catch-up), and per cycle supervision, the profile sample, the RPDO setpoints, then SYNC.

One thread runs :meth:`SyncLoop._loop` at the SYNC period: each cycle is computed and its RPDOs
sent ``sync_lead`` before it is due, its SYNC at the due time. A cycle up to
``sync_catch_up`` late (simulation only, 0 on a real bus) is run late, back to back, and
stamped with the time it was due; later ones are skipped and counted
(:attr:`SyncLoop.lost_sync`). See docs/drives.md, "Simulated time".

Every setpoint sent to an enabled axis passes the one limit check of the master
(:func:`.limits.setpoint_violation`: range, velocity and acceleration from the two setpoints
before it), whatever produced it (a profile, the stop, the hold). A setpoint that would break a
limit is not sent: the axis keeps the previous one and the drive's own quick stop is asked for
(profiles and stops are checked before, so this only catches a fault of the master itself).

While a stop runs (:mod:`.stops`) its setpoints replace the profile's, and the controlwords it
asks for go out in RPDO2 with the cycle's RPDO1s. The master's heartbeat is sent by this loop
too (:class:`Heartbeat`): a cycle that hangs stops it, and the drives' heartbeat consumer
(0x1016) stops them.
"""

from __future__ import annotations

import itertools
import logging
import threading
import time
from collections import deque
from collections.abc import Callable

import can
import canopen
import numpy as np

from superb_drivers.drive.clock import LockStepClock, MasterClock
from superb_drivers.drive.config import MasterConfig
from superb_drivers.drive.configure import RPDO1
from superb_drivers.drive.history import SyncHistory
from superb_drivers.drive.limits import setpoint_violation
from superb_drivers.drive.lock_step import LockStepPacer
from superb_drivers.drive.profile import ProfileRunner
from superb_drivers.drive.state import MasterState
from superb_drivers.drive.stops import CONTROLWORD_RPDO, StopCause, StopController
from superb_drivers.drive.supervision import Supervisor
from superb_drivers.drive.units import INT32_MAX, INT32_MIN, nm_to_permille

LOG = logging.getLogger(__name__)

STATS_DEPTH = 200_000  # cycles of SYNC period and lateness statistics kept


def _tail(values: deque[float], last: int | None) -> np.ndarray:
    """The last ``last`` values (all if None). Safe while the SYNC thread appends: it reads a
    copy (``deque.copy`` is one C call under the GIL), never the deque itself."""
    snapshot = values.copy()
    if last is None or last >= len(snapshot):
        return np.array(snapshot)
    return np.fromiter(itertools.islice(reversed(snapshot), last), float, last)[::-1]


NMT_OPERATIONAL_STATE = 0x05  # the master's own heartbeat payload


class Heartbeat:
    """The master's heartbeat (COB-ID 0x700 + master node id, NMT state operational), sent by
    the master's own threads: by the SYNC loop while it runs, else by a thread of its own (from
    configure to activate, and after deactivate). Never by the kernel (python-can's
    ``send_periodic`` on SocketCAN is a kernel timer that outlives a hung process)."""

    def __init__(self, config: MasterConfig, network: canopen.Network,
                 clock: MasterClock) -> None:
        """``clock``: the master's (in lock-step the heartbeat is due by simulated time)."""
        self.config = config
        self.network = network
        self.clock = clock
        self._last = -float("inf")  # s, master clock: the last heartbeat sent
        self._lock = threading.Lock()
        self._idle = threading.Event()  # set: the idle thread sends (the loop does not run)
        self._closed = threading.Event()
        self._thread: threading.Thread | None = None
        self.sent = 0  # heartbeats sent

    def due(self, now: float) -> tuple[int, bytes] | None:
        """The heartbeat frame when one is due at ``now`` (master clock), else None."""
        with self._lock:
            if now - self._last < self.config.master_heartbeat_period:
                return None
            self._last = now
            self.sent += 1
        return 0x700 + self.config.master_node_id, bytes([NMT_OPERATIONAL_STATE])

    def start_idle(self) -> None:
        """Send from the idle thread (the loop is not running)."""
        self._idle.set()
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="drive-master-heartbeat",
                                            daemon=True)
            self._thread.start()

    def stop_idle(self) -> None:
        """The loop sends from now on."""
        self._idle.clear()

    def close(self) -> None:
        self._closed.set()
        self._idle.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)

    def _run(self) -> None:
        while not self._closed.is_set():
            if not self._idle.wait(0.1) or self._closed.is_set():
                continue
            frame = self.due(self.clock.now())
            if frame is not None:
                try:
                    self.network.send_message(*frame)
                except (can.CanError, OSError) as exc:
                    LOG.error("master heartbeat not sent: %s", exc)
            self._closed.wait(min(0.01, self.config.master_heartbeat_period / 4))


class SyncLoop:
    """The SYNC thread (see module docstring); ``pace()`` is called right after each SYNC."""

    def __init__(self, config: MasterConfig, network: canopen.Network, state: MasterState,
                 history: SyncHistory, supervisor: Supervisor, profiles: ProfileRunner,
                 nodes: list[canopen.RemoteNode], pace: Callable[[], object] | None,
                 stops: StopController, heartbeat: Heartbeat) -> None:
        """``nodes``: the master's list of drive nodes (filled at start-up)."""
        self.config = config
        self.network = network
        self.state = state
        self.history = history
        self.supervisor = supervisor
        self.profiles = profiles
        self.nodes = nodes
        self.pace = pace
        self.stops = stops
        self.heartbeat = heartbeat
        self.cycles = 0  # SYNC cycles run
        self.lost_sync = 0  # cycles skipped because the loop was too late for them
        self.periods: deque[float] = deque(maxlen=STATS_DEPTH)  # s between SYNCs sent
        self.lateness: deque[float] = deque(maxlen=STATS_DEPTH)  # s past due, per cycle sent
        self.record: list[tuple[float, ...]] | None = None  # optional per-cycle log (benchmarks)
        #: called every cycle while an axis is enabled: (unix time, setpoints rad, torques Nm)
        self.on_setpoints: Callable[[float, list[float], list[float]], None] | None = None
        self._sync_sent_at: float | None = None  # when this cycle's SYNC went out
        #: monotonic time the last SYNC went out (other work of the process can keep clear of
        #: the next cycle's computation and send: :meth:`quiet_delay`)
        self.last_sync_sent = 0.0
        #: the lock-stepped schedule of the current (or last) run (.lock_step), else None
        self.pacer: LockStepPacer | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def running(self) -> bool:
        """Whether the SYNC thread runs."""
        return self._thread is not None and self._thread.is_alive()

    def start(self) -> None:
        """Start the loop (again after :meth:`stop`: a deactivated master activated again)."""
        self._stop.clear()
        self.heartbeat.stop_idle()
        self._thread = threading.Thread(target=self._loop, name="drive-master-sync", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """End the loop (no more setpoints nor SYNC); waits for the thread up to 2 s."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        if isinstance(self.state.clock, LockStepClock):
            self.state.clock.release()
        self.heartbeat.start_idle()

    def _loop(self) -> None:
        if self.config.lock_step:
            self._loop_lock_step()
        else:
            self._loop_wall()

    def _loop_lock_step(self) -> None:
        """The cycle lock-stepped with the simulated drives (:mod:`.lock_step`): each cycle at
        its simulated time, its SYNC once the drives answered the previous one."""
        pacer = self.pacer = LockStepPacer(
            self.config, self.state,
            lambda reason: self.supervisor.safety_stop(reason, StopCause.SAFETY))
        prev_sync: float | None = None
        while not self._stop.is_set():
            self._sync_sent_at = None
            t, stamp, late = pacer.next_cycle(self.state.active_run() is not None)
            self.lateness.append(late)
            self._run_cycle(t, stamp, None, pacer)
            pacer.await_answers()
            sent = self._sync_sent_at
            if prev_sync is not None and sent is not None:
                self.periods.append(sent - prev_sync)
            prev_sync = sent
            self.cycles += 1

    def _run_cycle(self, now: float, stamp: float | None, due: float | None,
                   pacer: LockStepPacer | None = None) -> None:
        """One cycle at ``now`` (master clock): computed, its RPDOs sent, its SYNC (stamped
        ``stamp``, None: the unix time it is sent) at the wall clock's ``due`` (None: at once),
        then ``pace()``."""
        try:
            frames, setpoints = self._cycle(now)
            # the RPDOs go out now (a drive latches them at the next SYNC); at the due time
            # only the SYNC is sent, one frame
            for cob_id, payload in frames:
                self.network.send_message(cob_id, payload)
            if due is not None:
                delay = due - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                self.lateness.append(max(0.0, time.monotonic() - due))
            if pacer is not None:
                pacer.sync_going_out()
            self._send(setpoints, time.time() if stamp is None else stamp, now)
            if self.pace is not None:
                self.pace()
        except can.CanError as exc:
            LOG.error("CAN send failed: %s", exc)
            self.supervisor.safety_stop(f"CAN send failed: {exc}", StopCause.SAFETY)
        except Exception:
            LOG.exception("setpoint cycle failed")

    def _loop_wall(self) -> None:
        """Each cycle is computed ``sync_lead`` before it is due (supervision, profile sample,
        setpoint checks: the variable part) and its RPDOs sent then; the SYNC alone goes out at
        the due time, so that its punctuality does not depend on how long the computation and
        the other frames took nor on the GIL being free meanwhile."""
        T = self.config.sync_period
        catch_up = self.config.sync_catch_up
        wall_offset = time.time() - time.monotonic()  # due times (monotonic) -> unix stamps
        next_t = time.monotonic() + T
        prev_sync: float | None = None
        while not self._stop.is_set():
            self._sync_sent_at = None
            lead = min(self.config.sync_lead, 0.5 * T)
            delay = next_t - lead - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            now = time.monotonic()
            late = now - next_t
            moving = self.state.active_run() is not None
            bound = (max(catch_up, self.config.sync_catch_up_in_profile)
                     if moving and catch_up > 0 else catch_up)
            if late > max(T, bound):
                missed = int(late / T)
                self.lost_sync += missed
                next_t += missed * T
            due = next_t
            next_t += T
            # (stamped when sent, or in catch-up mode when due)
            self._run_cycle(now, due + wall_offset if catch_up > 0 else None, due)
            sent = self._sync_sent_at
            if prev_sync is not None and sent is not None:
                self.periods.append(sent - prev_sync)
            prev_sync = sent
            self.cycles += 1

    def _send(self, setpoints: list[float], stamp: float, now: float) -> None:
        """The cycle's SYNC (stamped ``stamp``), recorded in the history with the setpoints its
        RPDOs carried."""
        m = self.cycles + 1
        self.history.begin(m, setpoints, stamp)  # the SYNC about to be sent
        self.history.mark_sent(m, time.time())
        self._send_sync(stamp if self.config.sync_catch_up > 0 or self.config.lock_step
                        else None)
        self.last_sync_sent = self._sync_sent_at or time.monotonic()
        axes = self.state.axes
        if self.on_setpoints is not None and (self.state.stop is not None
                                              or any(a.enabled for a in axes)):
            self.on_setpoints(stamp, setpoints, [a.torque_setpoint for a in axes])
        if self.record is not None:
            self.record.append((now, *setpoints, *(a.position for a in axes),
                                *(a.torque_setpoint for a in axes)))

    def _send_sync(self, stamp: float | None) -> None:
        """Send the SYNC frame; :attr:`_sync_sent_at` is when it was handed to the bus (the
        setpoint period is measured between these: a thread preempted right after the send
        does not stretch it). With ``stamp`` (catch-up mode) the frame carries the time it was
        due as its timestamp: a simulated bus (``drive.bus.CheapCopyVirtualBus``) delivers it
        with that time, a real bus ignores it."""
        msg = can.Message(arbitration_id=self.network.sync.cob_id, is_extended_id=False,
                          data=b"", timestamp=stamp or 0.0)
        bus = self.network.bus
        if bus is None:
            raise can.CanOperationError("the network is not connected")
        with self.network.send_lock:
            self._sync_sent_at = time.monotonic()
            bus.send(msg)

    def _cycle(self, now: float) -> tuple[list[tuple[int, bytes]], list[float]]:
        """Compute one SYNC cycle: check feedback, the setpoints of every unlocked axis (RPDO1
        frames to send before the SYNC; RPDO2 controlwords of a stop; the heartbeat when due)
        and the setpoints of all axes. ``now``: monotonic time (timeouts)."""
        state = self.state
        axes = state.axes
        stops = self.stops
        frames: list[tuple[int, bytes]] = []
        with state.lock:
            self.supervisor.check(now, self.cycles)
            words: list[tuple[int, int]] = []
            run = state.run
            if state.stop is not None:
                words = stops.advance(now)
            elif run is not None and not run.done.is_set():
                self.profiles.advance(run)
                if state.stop is not None:  # the run was cancelled: its stop starts now
                    words = stops.advance(now)
            for k, (axis, node) in enumerate(zip(axes, self.nodes, strict=True)):
                if axis.locked or axis.lock_pending:
                    stops.sent[k] = None
                    continue
                if stops.owns(k):
                    if stops.following_position(k):
                        stops.sent[k] = None
                    else:
                        self._guard(k)
                elif not axis.enabled:
                    # track the actual position so that ENABLE is bumpless
                    axis.position_setpoint = axis.position
                    axis.torque_setpoint = 0.0
                    stops.sent[k] = None
                else:
                    self._guard(k)
                frames.append((node.rpdo[1].cob_id, RPDO1.pack(
                    max(INT32_MIN, min(INT32_MAX, round(
                        axis.position_setpoint * axis.counts_per_rad))),
                    nm_to_permille(axis.torque_setpoint, axis.rated_torque))))
            for k, word in words:
                frames.append((self.nodes[k].rpdo[2].cob_id, CONTROLWORD_RPDO.pack(word)))
            beat = self.heartbeat.due(now)
            if beat is not None:
                frames.append(beat)
            return frames, [a.position_setpoint for a in axes]

    def _guard(self, k: int) -> None:
        """The last check of the setpoint of enabled axis k before it is sent (see module
        docstring)."""
        axis = self.state.axes[k]
        q = axis.position_setpoint
        sent = self.stops.sent[k]
        lim = self.config.limits.get(axis.joint_name)
        why = None
        if lim is not None:
            # scalar pre-filter (every cycle, in the SYNC thread); the reason, if any, from the
            # one check
            T = self.config.sync_period
            s0, s1 = sent if sent is not None else (q, q)
            if (not lim.position_min <= q <= lim.position_max
                    or abs(q - s1) > lim.velocity * T
                    or abs(q - 2 * s1 + s0) > lim.acceleration * T * T):
                why = setpoint_violation(axis.joint_name, lim, np.array([q]), T, sent)
        if why is not None:
            # refused: this cycle goes on at the velocity of the last step (no step in the
            # setpoints), where that stays in range; the stop plans from there
            if sent is None:
                held = axis.position
            else:
                held = 2 * sent[1] - sent[0]
                if lim is not None and not lim.position_min <= held <= lim.position_max:
                    held = sent[1]
            axis.position_setpoint, axis.torque_setpoint = held, 0.0
            q = held
            self.supervisor.safety_stop(f"setpoint refused: {why}", StopCause.DRIVE_REACTION)
        self.stops.sent[k] = (sent[1], q) if sent is not None else (q, q)

    def quiet_delay(self, margin: float = 5e-5) -> float:
        """Seconds until just after the next SYNC goes out: work that starts then (a report)
        has most of a cycle before the next one is computed, instead of holding the GIL while
        it is due."""
        if not self.last_sync_sent:
            return 0.0
        T = self.config.sync_period
        since = time.monotonic() - self.last_sync_sent
        return max(0.0, T - since % T + margin) if since % T > margin * 2 else 0.0

    def sync_periods(self, last: int | None = None) -> np.ndarray:
        """Measured intervals between consecutive SYNC frames sent (s); the ``last`` ones."""
        return _tail(self.periods, last)

    def sync_lateness(self, last: int | None = None) -> np.ndarray:
        """How late each SYNC cycle ran (s past its due time; in catch-up mode a cycle run back
        to back after a stall is as late as the stall); the ``last`` ones."""
        return _tail(self.lateness, last)

    def wait_cycles(self, n: int, timeout: float = 5.0) -> bool:
        """Block until ``n`` more SYNC cycles have been sent."""
        target = self.cycles + n
        deadline = time.monotonic() + timeout
        while self.cycles < target:
            if time.monotonic() > deadline:
                return False
            time.sleep(self.config.sync_period)
        return True

"""drive_node's side of the cyclic process (no ROS): :class:`CyclicMaster`, the drive master's
front (:class:`.front.DriveMasterFront`, as :class:`.master.DriveMaster`) with the master running
in :mod:`.cyclic_process`. What differs from the in-process master is where it runs:

- commands, locks, profiles and configuration changes are requests, answered by the process
  (its exceptions are raised here); a profile goes in whole and is checked there;
- state, feedback, setpoints and the running profile come in reports every few milliseconds,
  kept here: ``snapshot()`` and ``feedback_sample()`` read the newest without asking;
- the master's events (safety stops) call ``on_event`` from a thread of this class.

Nothing in this process can delay a SYNC; if this process dies, the cyclic process stops the
drives on its own (:mod:`.cyclic_process`).

A master that is gone is seen: when the cyclic process ends, or sends no report for
``watchdog`` s (by default the drives' consumer time ``drive_consumer_timeout``: it hangs, its
SYNC, setpoints and heartbeat stop with it, and the drives' own heartbeat consumer stops them),
:attr:`CyclicMaster.lost` says why, ``on_event`` is told once (a message beginning with
:data:`MASTER_LOST`), and every snapshot from then on is the last one with the master disarmed
and every axis faulted with that reason.
"""

from __future__ import annotations

import contextlib
import logging
import queue
import subprocess
import threading
import time
from collections.abc import Callable
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np

from superb_drivers.drive.bus_load import Frame, load_of
from superb_drivers.drive.bus_timing import DEFAULT_BITRATE, CycleLoad
from superb_drivers.drive.config import MasterConfig
from superb_drivers.drive.cyclic_messages import (
    STATS_TAIL,
    BusSpec,
    Event,
    Reply,
    Report,
    Start,
)
from superb_drivers.drive.front import DriveMasterFront, ProfileHandle
from superb_drivers.drive.limits import SampledTrajectory
from superb_drivers.drive.remote_calls import RequestChannel, spawn_cyclic_process
from superb_drivers.drive.remote_mirror import FeedbackHistory, RemoteRun, RunTable
from superb_drivers.drive.state import AxisStatus, DriveError, FeedbackSample, Snapshot

LOG = logging.getLogger(__name__)

REQUEST_TIMEOUT_S = 60.0  # a configuration resets and configures every drive over SDO
CLOSE_TIMEOUT_S = 5.0
DEFAULT_PRIORITY = 80  # SCHED_FIFO of the cyclic process (below the kernel's IRQ threads, 50+)
MASTER_LOST = "drive master lost"  # how the reason of a lost master begins


class CyclicMaster:
    """The drive master in its own process (module docstring). Thread-safe."""

    def __init__(self, config: MasterConfig, bus: BusSpec, priority: int = DEFAULT_PRIORITY,
                 on_event: Callable[[str], None] | None = None,
                 report_period: float = 0.005, watchdog: float | None = None) -> None:
        """``watchdog``: s without a report, once reports have begun, after which the cyclic
        process counts as lost (hung); by default the drives' consumer time for the master's
        heartbeat (``drive_consumer_timeout``: by then a hung process' drives have stopped),
        at least ten report periods."""
        self._config = config
        self.watchdog = max(config.drive_consumer_timeout if watchdog is None else watchdog,
                            10 * report_period)
        self.lost = ""  # why the cyclic process is lost ('' while it reports)
        self._last_report: float | None = None  # monotonic time of the newest report
        self.on_event = on_event or (lambda msg: LOG.warning("%s", msg))
        self.process, self._conn = spawn_cyclic_process(priority)
        self._requests = RequestChannel(self._conn, self._exit_text)
        self._snapshot: Snapshot | None = None
        self._feedback = FeedbackHistory()
        self._runs = RunTable()
        self._stats: tuple[np.ndarray, np.ndarray] | None = None  # the reports' SYNC tails
        self._configured = self._active = False
        self._closed = False
        self.realtime = ""  # the process' real-time set-up (make_realtime's summary)
        self._on_setpoints: Callable[[float, list[float], list[float]], None] | None = None
        self._record: list[tuple[float, ...]] | None = None
        self._events: queue.Queue[str | None] = queue.Queue()
        self._lock = threading.Lock()  # the mirror (snapshot, feedback, runs)
        self._conn.send(Start(config, bus, report_period))
        self._reader = threading.Thread(target=self._read, name="cyclic-master-read",
                                        daemon=True)
        self._reader.start()
        self._event_thread = threading.Thread(target=self._dispatch_events, daemon=True,
                                              name="cyclic-master-events")
        self._event_thread.start()
        self._watch_stop = threading.Event()
        self._watcher = threading.Thread(target=self._watch, name="cyclic-master-watchdog",
                                         daemon=True)
        self._watcher.start()

    # --- the channel -----------------------------------------------------------------------------
    def _read(self) -> None:
        while True:
            try:
                message = self._conn.recv()
            except (EOFError, OSError):
                break
            if isinstance(message, Report):
                self._take(message)
            elif isinstance(message, Reply):
                if message.snapshot is not None:
                    with self._lock:
                        self._snapshot = message.snapshot
                self._requests.on_reply(message)
            elif isinstance(message, Event):
                if message.snapshot is not None:  # the state the event speaks of
                    with self._lock:
                        self._snapshot = message.snapshot
                self._events.put(message.message)
        # the process ended: nobody answers any more
        self._requests.fail_all()
        with self._lock:
            runs = list(self._runs.runs.values())
        with contextlib.suppress(subprocess.TimeoutExpired):  # its exit code, if it ended
            self.process.wait(timeout=0.5)
        if not self._closed:
            self._lose(f"cyclic process ended ({self._exit_text()})")
        for run in runs:
            if not run.done.is_set():
                run.message = (f"aborted: {self.lost}" if self.lost
                               else f"aborted: cyclic process ended ({self._exit_text()})")
                run.done.set()
        self._active = False
        self._events.put(None)

    def _watch(self) -> None:
        """The cyclic process is lost when it sends no report for :attr:`watchdog` s."""
        period = self.watchdog / 4
        while not self._watch_stop.wait(period):
            if self._closed or self.lost:
                return
            last = self._last_report
            if last is None:  # the process is still starting
                continue
            silent = time.monotonic() - last
            if silent > self.watchdog and self._requests.unread():
                continue  # reports wait in the socket: this process' reader is behind, not it
            if silent > self.watchdog:
                self._lose(f"cyclic process {self.process.pid} sent no report for "
                           f"{silent:.2f} s (hung)")
                return

    def _lose(self, why: str) -> None:
        """The master is gone: say so once (``on_event``), fault the mirror."""
        with self._lock:
            if self.lost:
                return
            self.lost = f"{MASTER_LOST}: {why}; the drives' own guards stop them"
            reason = self.lost
        LOG.error("%s", reason)
        self._events.put(reason)

    def _dispatch_events(self) -> None:
        while (message := self._events.get()) is not None:
            try:
                self.on_event(message)
            except Exception:
                LOG.exception("on_event failed")

    def _take(self, report: Report) -> None:
        self._last_report = time.monotonic()
        with self._lock:
            if report.snapshot is not None:
                self._snapshot = report.snapshot
            self._configured, self._active = report.configured, report.active
            self.realtime = report.realtime
            if report.periods is not None and report.lateness is not None:
                self._stats = (np.asarray(report.periods), np.asarray(report.lateness))
            self._feedback.add(report.feedback)
            self._runs.update(report.runs)
        callback = self._on_setpoints
        if callback is not None:
            for stamp, positions, torques in report.setpoints:
                callback(stamp, positions, torques)
        if self._record is not None:
            self._record.extend(report.record)

    def _exit_text(self) -> str:
        code = self.process.poll()
        return "running" if code is None else f"exit code {code}"

    def _call(self, method: str, *args: Any, timeout: float = REQUEST_TIMEOUT_S) -> Any:
        """Send a request and wait for its reply; raises what the process raised (DriveError
        at once when the process is lost)."""
        if self.lost and method not in ("close", "deactivate"):
            raise DriveError(self.lost)
        return self._requests.call(method, args, timeout)

    # --- life cycle ------------------------------------------------------------------------------
    def configure(self) -> CyclicMaster:
        self._call("configure")
        self._configured = True
        return self

    def activate(self) -> CyclicMaster:
        self._call("activate")
        self._active = True
        return self

    def deactivate(self) -> None:
        """The process' master stops the drives (its one stop) and deactivates; nothing to ask
        a lost process (the drives' own guards stopped them)."""
        if not self.lost:
            self._call("deactivate")
        self._active = False

    def start(self) -> CyclicMaster:
        return self.configure().activate()

    @property
    def configured(self) -> bool:
        return self._configured

    @property
    def active(self) -> bool:
        return self._active

    def close(self) -> None:
        """Release the bus and end the process (killed if it does not end). Idempotent."""
        if self._closed:
            return
        self._closed = True
        self._watch_stop.set()
        with contextlib.suppress(DriveError, OSError):
            self._call("close", timeout=CLOSE_TIMEOUT_S)
        try:
            self.process.wait(timeout=CLOSE_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            LOG.error("cyclic process did not end: killed")
            self.process.kill()
            self.process.wait(timeout=CLOSE_TIMEOUT_S)
        with contextlib.suppress(OSError):
            self._conn.close()
        self._reader.join(timeout=CLOSE_TIMEOUT_S)
        self._active = False

    # --- configuration ---------------------------------------------------------------------------
    @property
    def config(self) -> MasterConfig:
        return self._config

    @config.setter
    def config(self, config: MasterConfig) -> None:
        """Run-time parameter changes: the process' master takes them from its next use."""
        self._call("set_config", config, timeout=CLOSE_TIMEOUT_S)
        self._config = config

    # --- commands, locks, profiles ---------------------------------------------------------------
    def command(self, command: int, names: list[str] | tuple[str, ...] = ()) -> str:
        return str(self._call("command", command, list(names)))

    def set_lock(self, name: str, lock: bool, confirmed: bool) -> str:
        return str(self._call("set_lock", name, lock, confirmed))

    def restore_locks(self, locks: dict[str, tuple[bool, bool]]) -> str:
        return str(self._call("restore_locks", locks))

    def start_profile(self, traj: SampledTrajectory) -> RemoteRun:
        """Send the whole trajectory; the process checks it (TrajectoryRejected) and runs it."""
        run_id = int(self._call("start_profile", traj))
        with self._lock:
            return self._runs.add(run_id)

    def cancel_profile(self, run: ProfileHandle) -> None:
        """Ask the process to cancel ``run``; raises DriveError when it is not a run of this
        master."""
        if not isinstance(run, RemoteRun):  # a handle of another master
            raise DriveError(f"not a profile run of this master: {run!r}")
        self._call("cancel_profile", run.run_id, timeout=CLOSE_TIMEOUT_S)

    # --- inspection (from the reports) -----------------------------------------------------------
    def snapshot(self) -> Snapshot:
        """The newest state the process reported; once it is lost, that state disarmed with
        every axis faulted by :attr:`lost` (never a stale state passed off as live)."""
        with self._lock:
            snap = self._snapshot
            lost = self.lost
        if snap is None:
            if lost:
                raise DriveError(lost)
            snap = self._call("snapshot", timeout=CLOSE_TIMEOUT_S)
        if lost:
            axes = [replace(a, nmt_fault=a.nmt_fault or lost) for a in snap.axes]
            snap = replace(snap, armed=False, running_profile=False, axes=axes,
                           safety_message=lost, master_lost=lost)
        return snap

    @property
    def axes(self) -> list[AxisStatus]:
        return self.snapshot().axes

    def feedback_sample(self, at: int | None = None) -> FeedbackSample | None:
        with self._lock:
            return self._feedback.get(at)

    def _tail(self, k: int, last: int | None) -> np.ndarray:
        """The last ``last`` SYNC periods (k 0) or lateness (k 1): from the reports (at most
        a second old) when they hold that many, else asked."""
        stats = self._stats
        if stats is not None and last is not None and 0 < last <= min(STATS_TAIL,
                                                                     stats[k].size):
            return stats[k][-last:]
        return np.asarray(self._call("stats", last, timeout=CLOSE_TIMEOUT_S)[k])

    def sync_periods(self, last: int | None = None) -> np.ndarray:
        return self._tail(0, last)

    def sync_lateness(self, last: int | None = None) -> np.ndarray:
        return self._tail(1, last)

    def bus_frames(self, since: float = 0.0) -> tuple[float, list[Frame]]:
        """The bit rate (bit/s) and the frames the cyclic process' bus meter kept, at or after
        ``since`` (unix s): every frame its bus sent and received (:mod:`.bus_load`)."""
        bitrate, frames = self._call("bus_frames", since, timeout=CLOSE_TIMEOUT_S)
        return float(bitrate), list(frames)

    def bus_load(self, period: float | None = None, since: float = 0.0) -> CycleLoad:
        """The modelled bus load per SYNC cycle of those frames (computed here, not in the
        cyclic process); ``period``: the nominal cycle (s) the mean is taken over (None: the
        cycles' own lengths); see :class:`.bus_timing.LoadFigures`."""
        bitrate, frames = self.bus_frames(since)
        return load_of(frames, bitrate or DEFAULT_BITRATE, period)

    @property
    def lost_sync_cycles(self) -> int:
        snap = self._snapshot
        return snap.lost_sync_cycles if snap is not None else 0

    @property
    def cycle_pid(self) -> int:
        """The cyclic process."""
        return self.process.pid

    @property
    def cycles(self) -> int:
        snap = self._snapshot
        return snap.cycles if snap is not None else 0

    def wait_cycles(self, n: int, timeout: float = 5.0) -> bool:
        """Block until the reports show ``n`` more SYNC cycles sent."""
        target = self.cycles + n
        deadline = time.monotonic() + timeout
        while self.cycles < target:
            if time.monotonic() > deadline or self.process.poll() is not None:
                return False
            time.sleep(self._config.sync_period * 5)
        return True

    # --- streams ---------------------------------------------------------------------------------
    @property
    def on_setpoints(self) -> Callable[[float, list[float], list[float]], None] | None:
        return self._on_setpoints

    @on_setpoints.setter
    def on_setpoints(self, fn: Callable[[float, list[float], list[float]], None] | None) -> None:
        self._on_setpoints = fn
        self._stream()

    @property
    def record(self) -> list[tuple[float, ...]] | None:
        return self._record

    @record.setter
    def record(self, log: list[tuple[float, ...]] | None) -> None:
        self._record = log
        self._stream()

    def _stream(self) -> None:
        if self._closed or self.process.poll() is not None:
            return
        with contextlib.suppress(DriveError):
            self._call("stream", self._on_setpoints is not None, self._record is not None,
                       timeout=CLOSE_TIMEOUT_S)


if TYPE_CHECKING:  # mypy checks that CyclicMaster meets the front (drive/front.py)
    def _meets_front(master: CyclicMaster) -> DriveMasterFront:
        return master

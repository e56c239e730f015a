"""The cyclic process: the drive master (SYNC, RPDO setpoints, TPDO feedback, supervision) in a
process that does nothing else (no ROS), started by :class:`.remote.CyclicMaster`.

Why a process: in drive_node the SYNC thread shared one GIL with rclpy's executor, whose
callbacks (services, the action, publishing) delayed cycles by milliseconds on a busy machine.
Here the only other threads are the bus receiver (TPDOs, heartbeats, EMCY), the request
handlers and the reporter; the process runs under SCHED_FIFO with its memory locked and its
garbage collector frozen where that is permitted (:mod:`.realtime`), else as it can, and says
which in every report.

Every guard of the master stays here (limits, following error, heartbeat and feedback
supervision, quick stop): a profile goes in whole before it starts (it is checked here), and
the node only sees batches of feedback and setpoints. When drive_node goes away (its end of the
socket closes: a crash, a SIGKILL), this process runs the master's one stop (a planned ramp to
rest, then the drives disabled), releases the bus and exits: the drives end at rest, not driven by a
master nobody commands. If this process itself dies, the drives' own watchdogs stop them (the
master heartbeat and the RPDO deadline, docs/drives.md).

    python -m superb_drivers.drive.cyclic_process --fd FD [--priority P]
"""

from __future__ import annotations

import argparse
import contextlib
import itertools
import logging
import signal
import socket
import sys
import threading
import time
from collections import deque
from multiprocessing.connection import Connection
from typing import Any

from superb_drivers.drive.bus import make_bus
from superb_drivers.drive.bus_load import BusLoadMeter, meter_bus
from superb_drivers.drive.cyclic_messages import (
    STATS_EVERY_S,
    STATS_TAIL,
    Event,
    Reply,
    Report,
    Request,
    RunStatus,
    Start,
)
from superb_drivers.drive.master import DriveMaster
from superb_drivers.drive.profile import ProfileRun
from superb_drivers.drive.realtime import make_realtime

LOG = logging.getLogger("superb_drivers.cyclic_process")

MAX_FEEDBACK_PER_REPORT = 512  # SYNCs (the master's history)
#: requests answered in the receiving thread (quick, no bus traffic); the others get a thread
QUICK = frozenset({"set_config", "stats", "stream", "cancel_profile", "snapshot",
                   "bus_frames"})


class CyclicServer:
    """The process' side of the channel: the master, the requests, the reports."""

    def __init__(self, conn: Connection, start: Start, realtime: str) -> None:
        self.conn = conn
        self.start = start
        self.realtime = realtime
        self.master: DriveMaster | None = None
        self.meter: BusLoadMeter | None = None  # every frame of the master's bus
        self._send_lock = threading.Lock()
        self._runs: dict[int, ProfileRun] = {}
        self._run_ids = itertools.count(1)
        self._last_feedback = 0  # newest SYNC whose feedback was reported
        # filled by the SYNC thread, drained by the reporter (deque: both ends are atomic)
        self._setpoints: deque[tuple[float, list[float], list[float]]] = deque()
        self._record: deque[tuple[float, ...]] = deque()
        self._stats_sent = 0.0  # monotonic time of the last statistics in a report
        self._stop = threading.Event()
        self._reporter = threading.Thread(target=self._report_loop, name="cyclic-report",
                                          daemon=True)

    # --- the channel -----------------------------------------------------------------------------
    def send(self, message: object) -> None:
        with self._send_lock, contextlib.suppress(OSError, ValueError):
            self.conn.send(message)  # (drive_node gone: serve() ends on its own)

    def serve(self) -> None:
        """Answer requests until "close" or until drive_node's end of the channel closes."""
        self._reporter.start()
        try:
            while True:
                try:
                    request = self.conn.recv()
                except (EOFError, OSError):
                    self._orphaned()
                    return
                if not isinstance(request, Request):
                    continue
                if request.method == "close":
                    self._answer(request)
                    return
                if request.method in QUICK:
                    self._answer(request)
                else:
                    threading.Thread(target=self._answer, args=(request,), daemon=True,
                                     name=f"cyclic-{request.method}").start()
        finally:
            self._stop.set()
            self._reporter.join(timeout=1.0)
            if self.master is not None:
                self.master.close()

    def _answer(self, request: Request) -> None:
        try:
            value = self._call(request.method, request.args)
            error = None
        except BaseException as exc:  # sent back and raised in drive_node
            value, error = None, exc
        snapshot = self.master.snapshot() if self.master is not None else None
        self.send(Reply(request.id, value, _picklable(error), snapshot))

    def _call(self, method: str, args: tuple[Any, ...]) -> Any:
        if method == "configure":
            if self.master is None:
                spec = self.start.bus
                bus = make_bus(spec.interface, spec.channel, spec.bitrate, rx_depth=spec.rx_depth,
                               connect_timeout=spec.connect_timeout)
                self.meter = meter_bus(bus, spec.bitrate)
                self.master = DriveMaster(self.start.config, bus, on_event=self._on_event)
            self.master.configure()
            return None
        master = self.master
        if master is None:
            if method in ("close", "deactivate"):
                return None
            raise RuntimeError(f"{method}: the cyclic process has no configured master")
        if method == "start_profile":
            run = master.start_profile(*args)
            run_id = next(self._run_ids)
            self._runs[run_id] = run
            return run_id
        if method == "cancel_profile":
            cancelled = self._runs.get(int(args[0]))
            if cancelled is not None:
                master.cancel_profile(cancelled)
            return None
        if method == "set_config":
            master.config = args[0]
            return None
        if method == "stats":
            last = args[0]
            return master.sync_periods(last), master.sync_lateness(last)
        if method == "stream":
            setpoints, record = args
            master.on_setpoints = self._on_setpoints if setpoints else None
            master.record = self._record if record else None  # type: ignore[assignment]
            return None
        if method == "snapshot":
            return master.snapshot()
        if method == "bus_frames":  # (the load is computed by the caller: not in this process)
            meter = self.meter
            return (meter.bitrate, meter.frames(*args)) if meter is not None else (0.0, [])
        if method in ("activate", "deactivate", "close"):
            getattr(master, method)()
            return None
        if method in ("command", "set_lock", "restore_locks"):
            return getattr(master, method)(*args)
        raise ValueError(f"unknown request {method!r}")

    def _on_event(self, message: str) -> None:
        master = self.master
        self.send(Event(message, master.snapshot() if master is not None else None))

    def _on_setpoints(self, stamp: float, positions: list[float], torques: list[float]) -> None:
        self._setpoints.append((stamp, positions, torques))

    # --- the reports -----------------------------------------------------------------------------
    def _report_loop(self) -> None:
        period = self.start.report_period
        while not self._stop.wait(period):
            master = self.master
            if master is not None and master.active:
                time.sleep(master.loop.quiet_delay())  # right after a SYNC
            self.send(self._report())

    def _report(self) -> Report:
        master = self.master
        if master is None:
            return Report(None, realtime=self.realtime)
        report = Report(master.snapshot(), configured=master.configured, active=master.active,
                        realtime=self.realtime)
        newest = master.feedback_sample()
        if newest is not None and newest.sync > self._last_feedback:
            first = max(self._last_feedback + 1, newest.sync - MAX_FEEDBACK_PER_REPORT + 1)
            for n in range(first, newest.sync):
                sample = master.feedback_sample(at=n)
                if sample is not None:
                    report.feedback.append(sample)
            report.feedback.append(newest)
            self._last_feedback = newest.sync
        now = time.monotonic()
        if now - self._stats_sent >= STATS_EVERY_S:
            self._stats_sent = now
            report.periods = master.sync_periods(STATS_TAIL).tolist()
            report.lateness = master.sync_lateness(STATS_TAIL).tolist()
        report.setpoints = _drain(self._setpoints)
        report.record = _drain(self._record)
        for run_id, run in list(self._runs.items()):
            done = run.done.is_set()
            report.runs.append(RunStatus(run_id, float(run.progress), float(run.tracking_error),
                                         float(run.max_tracking_error), int(run.samples_sent),
                                         done, bool(run.success), str(run.message),
                                         tuple(run.errors) if done else ()))
            if done:
                del self._runs[run_id]
        return report

    # --- drive_node gone -------------------------------------------------------------------------
    def _orphaned(self) -> None:
        """drive_node's end closed: the master's one stop (a running profile on a planned ramp
        to rest, then disabled: :meth:`.master.DriveMaster.deactivate`), then the bus released
        (serve's ``finally``). Nobody is left to tell: the log says it."""
        master = self.master
        LOG.error("drive_node gone: stopping the drives")
        if master is None or not master.active:
            return
        master.deactivate()


def _drain(items: deque[Any]) -> list[Any]:
    """Everything appended so far, oldest first (what is appended meanwhile stays)."""
    return [items.popleft() for _ in range(len(items))]


def _picklable(error: BaseException | None) -> BaseException | None:
    """The exception itself when it pickles (DriveError, TrajectoryRejected, CanError), else a
    RuntimeError with its text."""
    if error is None:
        return None
    import pickle

    try:
        pickle.loads(pickle.dumps(error))
    except Exception:
        return RuntimeError(f"{type(error).__name__}: {error}")
    return error


def parse_args(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m superb_drivers.drive.cyclic_process",
        description="The drive master's cyclic process (started by drive_node; not for use by "
        "hand): serves a DriveMaster over the socket inherited as file descriptor FD.")
    parser.add_argument("--fd", type=int, required=True, help="inherited socket (the channel)")
    parser.add_argument("--priority", type=int, default=0,
                        help="SCHED_FIFO priority 1-99 (0: the default scheduler)")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    ns = parse_args(sys.argv[1:] if argv is None else argv)
    logging.basicConfig(level=logging.WARNING,
                        format="[cyclic_process] %(levelname)s %(name)s: %(message)s")
    LOG.setLevel(logging.INFO)
    # the terminal's Ctrl-C is drive_node's to handle: it closes this process in order
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # before any thread exists: the master's threads inherit the scheduling
    report = make_realtime(ns.priority)
    conn = Connection(socket.socket(fileno=ns.fd).detach())
    try:
        start = conn.recv()
    except (EOFError, OSError):
        return 1
    if not isinstance(start, Start):
        return 2
    if report.fallbacks:
        LOG.warning("real-time set-up: %s", report.summary())
    server = CyclicServer(conn, start, report.summary())
    t0 = time.monotonic()
    server.serve()
    LOG.info("ended after %.1f s", time.monotonic() - t0)
    return 0


if __name__ == "__main__":
    sys.exit(main())

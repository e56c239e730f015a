"""The sequencer's watch over the rig while a run waits: progress feedback, the fault checks
(drive fault or silent drive_node, load-cell gap or silent DAQ, recorder stopped by itself,
cancel) and the polling waits that make them between and during the steps.

:class:`RigMonitor` is the base of ``core.ExperimentRunner``; every wait polls the
:class:`~superb_experiments.sequencing.rig.Rig` every ``poll_period`` s and raises
:class:`~superb_experiments.sequencing.rig.Aborted` on the first fault.
"""

from __future__ import annotations

from collections.abc import Callable

from superb_experiments.sequencing.rig import (
    MASTER_LOST,
    Aborted,
    DriveSnapshot,
    LoadCellSnapshot,
    Progress,
    Reply,
    Rig,
    SequencerConfig,
    State,
)
from superb_experiments.sequencing.spec import JOINTS

__all__ = ["RigMonitor"]


class RigMonitor:
    """Progress and fault checks of one run on ``rig``: ``feedback`` gets every
    :class:`Progress`, ``cancelled()`` true ends the run at the next check."""

    def __init__(self, rig: Rig, config: SequencerConfig | None = None,
                 feedback: Callable[[Progress], None] | None = None,
                 cancelled: Callable[[], bool] | None = None) -> None:
        self.rig = rig
        self.cfg = config or SequencerConfig()
        self._feedback = feedback or (lambda _p: None)
        self._cancelled = cancelled or (lambda: False)
        self.state = State.IDLE
        self.repetition = 0
        self.repetitions = 1
        self.progress = 0.0  # 0..1, never decreasing
        self.bag_paths: list[str] = []
        self._recording: str | None = None   # bag being recorded
        self._gap_mark = 0                   # load-cell gap samples counted before the run
        self._watch_loadcells = False

    # --- feedback ------------------------------------------------------------------------------
    def _emit(self, state: State | None = None, message: str = "",
              progress: float | None = None) -> None:
        if state is not None:
            self.state = state
        if progress is not None:
            self.progress = max(self.progress, min(1.0, progress))
        self._feedback(Progress(self.state, self.repetition, self.repetitions, self.progress,
                                message))

    # --- checks ----------------------------------------------------------------------------
    def _drive(self) -> DriveSnapshot:
        snap = self.rig.drive_state()
        now = self.rig.now()
        if snap is None:
            raise Aborted("drive_node lost: no drive/state received")
        age = now - snap.received
        if age > self.cfg.drive_timeout:
            raise Aborted(f"drive_node lost: no drive/state for {age:.2f} s")
        lost = [a.fault_reason for a in snap.axes.values()
                if a.fault_reason.startswith(MASTER_LOST)]
        if lost:
            raise Aborted(lost[0])
        for name in JOINTS:
            ax = snap.axes.get(name)
            if ax is None:
                raise Aborted(f"drive/state has no axis {name}")
            if ax.fault:
                why = f": {ax.fault_reason}" if ax.fault_reason else ""
                raise Aborted(f"drive fault on {name} ({ax.state}, EMCY "
                              f"0x{ax.last_emcy_code:04X}){why}")
            if not ax.heartbeat_ok:
                raise Aborted(f"heartbeat of {name} lost")
        return snap

    def _loadcells(self) -> LoadCellSnapshot:
        lc = self.rig.loadcells()
        now = self.rig.now()
        if lc.last_block is None:
            raise Aborted("load cells silent: no loadcell/blocks received")
        age = now - lc.last_block
        if age > self.cfg.loadcell_timeout:
            raise Aborted(f"load cells silent for {age:.2f} s (DAQ disconnected?)")
        if lc.gap_samples > self._gap_mark:
            raise Aborted(f"load-cell gap: {lc.gap_samples - self._gap_mark} samples lost")
        return lc

    def check(self) -> None:
        """Raise :class:`Aborted` on cancel or on any fault of the rig."""
        if self._cancelled():
            raise Aborted("cancelled")
        self._drive()
        if self._watch_loadcells:
            self._loadcells()
        if self._recording is not None:
            reason = self.rig.recorder_stop_reason(self._recording)
            if reason is not None:
                bag, self._recording = self._recording, None  # already closed by the recorder
                self.bag_paths.append(bag)
                raise Aborted(f"recorder stopped the run: {reason}")

    def _wait(self, seconds: float, what: str, p0: float, p1: float) -> None:
        """Wait ``seconds`` while checking; progress goes from p0 to p1."""
        start = self.rig.now()
        while True:
            self.check()
            elapsed = self.rig.now() - start
            if elapsed >= seconds:
                return
            if seconds > 0:
                self._emit(message=what, progress=p0 + (p1 - p0) * elapsed / seconds)
            self.rig.wait(min(self.cfg.poll_period, seconds - elapsed))

    def _await_loadcell_data(self, until: float) -> None:
        """Before the bag is closed: wait (data_catchup_timeout at most) until load-cell samples
        up to ``until`` (rig time) have arrived. The DAQ stream lags its stamps (frames, blocks,
        a busy host: 0.2-0.5 s measured on the simulated rig), and stopping on the clock alone
        cut that much off the end of the settle period."""
        deadline = self.rig.now() + self.cfg.data_catchup_timeout
        while True:
            self.check()
            have = self.rig.loadcells().data_until
            if have is None or have >= until:
                return
            if self.rig.now() >= deadline:
                self._emit(message=f"load-cell data still {until - have:.2f} s behind; "
                           "closing the bag")
                return
            self._emit(message=f"waiting for the load-cell data ({until - have:.2f} s behind)")
            self.rig.wait(self.cfg.poll_period)

    def _wait_for(self, cond: Callable[[DriveSnapshot], bool], timeout: float, what: str) -> None:
        start = self.rig.now()
        while True:
            self.check()
            if cond(self._drive()):
                return
            if self.rig.now() - start > timeout:
                raise Aborted(f"timed out after {timeout:g} s waiting for {what}")
            self.rig.wait(self.cfg.poll_period)

    def _call(self, reply: Reply, what: str) -> Reply:
        if not reply.ok:
            raise Aborted(f"{what} failed: {reply.message}")
        return reply

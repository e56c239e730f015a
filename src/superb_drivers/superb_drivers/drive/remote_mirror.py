"""What the cyclic process' reports tell drive_node's process, kept there (no ROS): the
profile runs and the feedback samples. Not thread-safe: the caller holds its lock.

A run is returned by the ``start_profile`` request and updated by the reports' run statuses; a
status may come before the reply (kept until the run is added). Feedback samples are kept by
SYNC counter, the newest :data:`.history.HIST` of them.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Iterable
from dataclasses import dataclass, field

from superb_drivers.drive.cyclic_messages import RunStatus
from superb_drivers.drive.history import HIST
from superb_drivers.drive.state import FeedbackSample

__all__ = ["FeedbackHistory", "RemoteRun", "RunTable"]

EARLY_KEPT = 16  # statuses of runs whose reply never came (timed out) kept at most


@dataclass
class RemoteRun:
    """A profile run in the cyclic process, as :class:`.front.ProfileHandle` shows it (the
    process' reports update it). Tracking errors in rad."""

    run_id: int
    progress: float = 0.0
    tracking_error: float = 0.0
    max_tracking_error: float = 0.0
    samples_sent: int = 0
    success: bool = False
    message: str = ""
    errors: list[float] = field(default_factory=list)  # every cycle's, once done
    done: threading.Event = field(default_factory=threading.Event)

    def update(self, status: RunStatus) -> None:
        self.progress = status.progress
        self.tracking_error = status.tracking_error
        self.max_tracking_error = status.max_tracking_error
        self.samples_sent = status.samples_sent
        if status.done and not self.done.is_set():
            self.success, self.message = status.success, status.message
            self.errors = list(status.errors)
            self.done.set()


class RunTable:
    """The runs not yet done, by id."""

    def __init__(self) -> None:
        self.runs: dict[int, RemoteRun] = {}
        self._early: dict[int, RunStatus] = {}  # statuses of runs not yet returned

    def add(self, run_id: int) -> RemoteRun:
        """The run ``start_profile`` returned, with any status reported before the reply."""
        run = RemoteRun(run_id)
        early = self._early.pop(run_id, None)
        if early is not None:
            run.update(early)
        if not run.done.is_set():
            self.runs[run_id] = run
        return run

    def update(self, statuses: Iterable[RunStatus]) -> None:
        """A report's run statuses: update the runs, forget the ones done."""
        for status in statuses:
            run = self.runs.get(status.run_id)
            if run is None:
                self._early[status.run_id] = status
                continue
            run.update(status)
            if status.done:
                del self.runs[status.run_id]
        while len(self._early) > EARLY_KEPT:
            self._early.pop(next(iter(self._early)))


class FeedbackHistory:
    """The newest feedback samples, by SYNC counter."""

    def __init__(self) -> None:
        self._samples: OrderedDict[int, FeedbackSample] = OrderedDict()
        self.newest: FeedbackSample | None = None

    def add(self, samples: Iterable[FeedbackSample]) -> None:
        """A report's samples, oldest first."""
        for sample in samples:
            self._samples[sample.sync] = sample
            self.newest = sample
        while len(self._samples) > HIST:
            self._samples.popitem(last=False)

    def get(self, at: int | None) -> FeedbackSample | None:
        """The sample of SYNC ``at`` (None: the newest), None if not kept."""
        return self.newest if at is None else self._samples.get(at)

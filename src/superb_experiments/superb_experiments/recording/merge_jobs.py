"""The recorder's merges after clean stops: one ``merge_bag --background`` child at a time.

In a child process, not a thread, so that a long merge (about 2 s per minute of recording on the
2-core machine) neither holds the recorder's GIL while the next run records nor delays the stop
answer; niced, so that the rig's nodes keep their CPU. No ROS imports.
"""

from __future__ import annotations

import subprocess
import sys
from collections import deque
from collections.abc import Callable
from pathlib import Path

from superb_experiments.recording.merge import load_yaml, record_failure


class BackgroundMerges:
    """The recorder's merges: one ``merge_bag --background`` child at a time, in order.

    A child (niced, ignoring SIGINT so that a Ctrl-C to the process group leaves it to the
    recorder) merges one run; :meth:`poll` (a timer) reaps it and starts the next.
    """

    def __init__(self, log: Callable[[str], None], warn: Callable[[str], None]) -> None:
        self.log, self.warn = log, warn
        self.queue: deque[tuple[Path, list[str]]] = deque()
        self.current: tuple[Path, subprocess.Popen[bytes]] | None = None

    @property
    def busy(self) -> bool:
        return self.current is not None or bool(self.queue)

    def submit(self, run_dir: Path, *, fsync: bool, min_free_mb: float) -> None:
        args = ["--min-free-mb", f"{min_free_mb:g}"] + ([] if fsync else ["--no-fsync"])
        self.queue.append((Path(run_dir), args))
        self.poll()

    def poll(self) -> None:
        if self.current is not None:
            run_dir, proc = self.current
            if proc.poll() is None:
                return
            self.current = None
            try:
                merge = load_yaml(run_dir / "run.yaml").get("merge") or {}
            except Exception as exc:  # the run folder gone or run.yaml unreadable: say so
                merge = {"why": f"run.yaml unreadable: {exc}"}
            if proc.returncode == 0 and merge.get("state") == "done":
                self.log(f"merged {run_dir} into {merge.get('file')}: {merge.get('messages')} "
                         f"messages from {merge.get('segments')} segments in "
                         f"{merge.get('seconds')} s")
            else:
                why = merge.get("why") or f"merge_bag exited with {proc.returncode}"
                self.warn(f"merging {run_dir} failed, its segments stay the bag: {why}")
                if merge.get("state") == "pending":  # the child died before it could say so
                    self._note_failure(run_dir, why)
        while self.queue and self.current is None:
            run_dir, args = self.queue.popleft()
            cmd = [sys.executable, "-m", "superb_experiments.recording.merge", "--background",
                   *args, str(run_dir)]
            try:
                self.current = (run_dir, subprocess.Popen(cmd, stdin=subprocess.DEVNULL))
            except OSError as exc:
                self.warn(f"cannot start the merge of {run_dir}, its segments stay the bag: "
                          f"{exc}")
                self._note_failure(run_dir, f"cannot start merge_bag: {exc}")

    def _note_failure(self, run_dir: Path, why: str) -> None:
        try:
            record_failure(run_dir, why)
        except Exception as exc:  # (a timer callback: never let it stop the recorder)
            self.warn(f"cannot note the failed merge in {run_dir}/run.yaml: {exc}")

    def finish(self, keep_waiting: Callable[[], bool]) -> None:
        """Run the queued merges to the end while ``keep_waiting()``; else stop the child (its
        run keeps its segments; ``merge_bag`` merges it later)."""
        while self.busy and keep_waiting():
            if self.current is not None:
                try:
                    self.current[1].wait(0.1)
                except subprocess.TimeoutExpired:
                    continue
            self.poll()
        if self.current is not None:
            run_dir, proc = self.current
            proc.terminate()
            proc.wait(10)
            self.warn(f"merge of {run_dir} stopped; its segments stay the bag "
                      f"(merge later with: ros2 run superb_experiments merge_bag {run_dir})")
        for run_dir, _ in self.queue:
            self.warn(f"{run_dir} not merged (merge later with: ros2 run superb_experiments "
                      f"merge_bag {run_dir})")
        self.current = None
        self.queue.clear()

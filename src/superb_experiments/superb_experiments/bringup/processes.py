"""The graph's child processes: started in order with their output in a log file each, stopped
in reverse order with bounded waits (SIGINT, then SIGTERM, then SIGKILL)."""

from __future__ import annotations

import os
import signal
import subprocess
from dataclasses import dataclass
from pathlib import Path

from superb_experiments.bringup.graph import Proc

#: s a process gets after SIGINT (its nodes shut down in order), then after SIGTERM
STOP_WAITS_S = (10.0, 5.0)


def executable(package: str, name: str) -> Path:
    """``ros2 run PACKAGE NAME``'s executable, found through the ament index."""
    from ament_index_python.packages import get_package_prefix

    path = Path(get_package_prefix(package)) / "lib" / package / name
    if not path.is_file():
        raise FileNotFoundError(f"no executable {name} in package {package} ({path})")
    return path


@dataclass
class Child:
    proc: Proc
    popen: subprocess.Popen[bytes]
    log: Path

    @property
    def alive(self) -> bool:
        return self.popen.poll() is None

    def tail(self, lines: int = 20) -> str:
        try:
            return "\n".join(self.log.read_text(errors="replace").splitlines()[-lines:])
        except OSError:
            return ""

    def last_line_with(self, text: str, node: str) -> str:
        """The end of the newest log line of ``node`` containing ``text`` ('' if none)."""
        try:
            lines = self.log.read_text(errors="replace").splitlines()
        except OSError:
            return ""
        for line in reversed(lines):
            if text in line and f"[{node}]" in line:
                return line.split(text, 1)[1].strip()
        return ""

    def stop(self) -> int:
        """SIGINT, SIGTERM, SIGKILL with bounded waits; the exit code (negative: a signal)."""
        for sig, wait in ((signal.SIGINT, STOP_WAITS_S[0]), (signal.SIGTERM, STOP_WAITS_S[1]),
                          (signal.SIGKILL, 5.0)):
            if self.popen.poll() is not None:
                break
            try:
                self.popen.send_signal(sig)
            except ProcessLookupError:
                break
            try:
                self.popen.wait(wait)
            except subprocess.TimeoutExpired:
                continue
        return int(self.popen.wait())


def start(proc: Proc, log_dir: Path, env: dict[str, str] | None = None) -> Child:
    """Start ``proc`` in a session of its own (a Ctrl-C of the terminal reaches the bring-up
    only, which stops the graph in order); output to ``log_dir/<name>.log``."""
    cmd = [str(executable(proc.package, proc.executable)), *proc.args]
    if proc.ros_args:
        cmd += ["--ros-args", *proc.ros_args]
    log_dir.mkdir(parents=True, exist_ok=True)
    log = log_dir / f"{proc.name}.log"
    with open(log, "wb") as out:
        popen = subprocess.Popen(
            cmd, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            env=dict(os.environ if env is None else env, PYTHONUNBUFFERED="1"),
            start_new_session=True)
    return Child(proc, popen, log)

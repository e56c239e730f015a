"""The operator at the rig, as the command-line scripts talk to them (no ROS here).

While the sequencer waits for a mechanical lock to be fitted or removed, its feedback carries
:data:`~superb_experiments.sequencing.core.OPERATOR_WAIT`. :class:`OperatorConsole` turns that
into one prompt on the terminal and, once the operator presses Enter, into the confirmation
(``drive/set_lock confirmed=true``, through the ``confirm`` callable). It is polled from the
client's loop, never from a ROS callback: confirming means a service call, and a service call
spins the client's executor, which must not happen inside one of its own callbacks.

A closed standard input (a script, CI, ``< /dev/null``) cannot confirm anything: the console
says so and asks the client to cancel the run, which the sequencer then ends cleanly.
``auto=True`` (``--confirm-locks``) confirms without asking, for scripts and the simulation.
"""

from __future__ import annotations

import select
import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import TextIO

from superb_experiments.sequencing.core import OPERATOR_RE

Confirm = Callable[[str, bool], tuple[bool, str]]


@dataclass(frozen=True)
class LockRequest:
    """What the sequencer waits for: the lock on ``joint`` fitted (``lock``) or removed."""

    joint: str
    lock: bool

    @property
    def instruction(self) -> str:
        return (f"{'Fit' if self.lock else 'Remove'} the mechanical lock on {self.joint}, "
                "then press Enter (Ctrl-C cancels the run)")


def parse_lock_request(message: str) -> LockRequest | None:
    """The lock request in a sequencer feedback message, or None."""
    m = OPERATOR_RE.search(message)
    return None if m is None else LockRequest(m["joint"], m["what"] == "fitted")


class OperatorConsole:
    """Prompts for lock confirmations on ``stdin``/``out`` and confirms them with ``confirm``."""

    def __init__(self, confirm: Confirm, *, auto: bool, stdin: TextIO | None = None,
                 out: TextIO | None = None) -> None:
        self._confirm = confirm
        self.auto = auto
        self._stdin = stdin if stdin is not None else sys.stdin
        self._out = out if out is not None else sys.stdout
        self.pending: LockRequest | None = None
        self._handled: set[LockRequest] = set()

    def on_feedback(self, message: str) -> None:
        """Note a new lock request in a feedback message (safe inside a ROS callback)."""
        request = parse_lock_request(message)
        if request is None:  # the sequencer no longer waits: forget what was asked
            self.pending = None
            self._handled.clear()
            return
        if request in self._handled or request == self.pending:
            return  # (the sequencer repeats its wait message)
        self.pending = request
        if not self.auto:
            self._out.write(f"\n>>> {request.instruction} ")
            self._out.flush()

    def poll(self, timeout: float = 0.0) -> str | None:
        """Handle a pending request if the operator answered (waits up to ``timeout`` s for
        input). Returns a reason to cancel the run, or None."""
        request = self.pending
        if request is None:
            return None
        if not self.auto:
            if not self._input_ready(timeout):
                return None
            if not self._stdin.readline():
                self.pending = None
                self._handled.add(request)
                self._out.write("\nstandard input is closed: nobody can confirm the lock\n")
                self._out.flush()
                return (f"no operator to confirm the lock on {request.joint} "
                        "(standard input closed; --confirm-locks confirms for scripts)")
        self.pending = None
        self._handled.add(request)
        ok, message = self._confirm(request.joint, request.lock)
        if not ok:
            self._out.write(f"\nlock confirmation refused: {message}\n")
            self._out.flush()
            return f"lock confirmation on {request.joint} refused: {message}"
        return None

    def _input_ready(self, timeout: float) -> bool:
        try:
            ready, _, _ = select.select([self._stdin], [], [], timeout)
        except (OSError, ValueError, TypeError):  # not a selectable stream: read blocking
            return True
        return bool(ready)

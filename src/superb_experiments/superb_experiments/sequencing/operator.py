"""The operator at the rig, as the command-line scripts talk to them (no ROS here).

While the sequencer waits for a mechanical lock to be fitted or removed, its feedback carries
:data:`~superb_experiments.sequencing.rig.OPERATOR_WAIT`. :class:`OperatorConsole` turns that
into one prompt on the terminal and, once the operator answers, into the confirmation
(``drive/set_lock confirmed=true``, through the ``confirm`` callable) naming who gave it: the
name the operator typed, or with Enter alone their login (:func:`default_operator`,
``user@host``). It is polled from the
client's loop, never from a ROS callback: confirming means a service call, and a service call
spins the client's executor, which must not happen inside one of its own callbacks.

A closed standard input (a script, CI, ``< /dev/null``) cannot confirm anything: the console
says so and asks the client to cancel the run, which the sequencer then ends cleanly. With
``require_terminal`` (``campaign --yes``: no other prompt) a standard input that is not a
terminal cancels the same way, with that reason. ``auto=True`` (``--confirm-locks``, a simulated
drive bus only: the scripts check drive/state first) confirms without asking, naming
:data:`AUTO_CONFIRMER`; drive_node refuses that name on a real bus.
"""

from __future__ import annotations

import getpass
import select
import socket
import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import TextIO

from superb_experiments.sequencing.rig import OPERATOR_RE

#: ``confirm(joint, lock, confirmed_by)`` -> (accepted, message)
Confirm = Callable[[str, bool, str], tuple[bool, str]]
#: who an automatic confirmation names (SetAxisLock confirmed_by)
AUTO_CONFIRMER = "simulation"


def default_operator() -> str:
    """Who confirms when the operator gives no name: ``user@host`` of this terminal."""
    try:
        user = getpass.getuser()
    except (KeyError, OSError):  # no login name (a container without a passwd entry)
        user = "unknown-user"
    return f"{user}@{socket.gethostname()}"


@dataclass(frozen=True)
class LockRequest:
    """What the sequencer waits for: the lock on ``joint`` fitted (``lock``) or removed."""

    joint: str
    lock: bool

    @property
    def instruction(self) -> str:
        return (f"{'Fit' if self.lock else 'Remove'} the mechanical lock on {self.joint}, "
                f"then type your name and press Enter (Enter alone: {default_operator()}; "
                "Ctrl-C cancels the run)")


def parse_lock_request(message: str) -> LockRequest | None:
    """The lock request in a sequencer feedback message, or None."""
    m = OPERATOR_RE.search(message)
    return None if m is None else LockRequest(m["joint"], m["what"] == "fitted")


class OperatorConsole:
    """Prompts for lock confirmations on ``stdin``/``out`` and confirms them with ``confirm``."""

    def __init__(self, confirm: Confirm, *, auto: bool, stdin: TextIO | None = None,
                 out: TextIO | None = None, require_terminal: str | None = None) -> None:
        """``require_terminal``: why only a terminal may answer (a standard input that is not
        one cancels the run with this reason, kept in :attr:`stop_reason`)."""
        self._confirm = confirm
        self.auto = auto
        self.require_terminal = require_terminal
        #: the reason a lock could not be confirmed by anybody (the client stops for it)
        self.stop_reason: str | None = None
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
        who = AUTO_CONFIRMER
        if not self.auto:
            if self.require_terminal is not None and not self._is_terminal():
                self.pending = None
                self._handled.add(request)
                self.stop_reason = (f"nobody can confirm the lock on {request.joint}: "
                                    f"{self.require_terminal}")
                self._out.write(f"\n{self.stop_reason}\n")
                self._out.flush()
                return self.stop_reason
            if not self._input_ready(timeout):
                return None
            line = self._stdin.readline()
            if not line:
                self.pending = None
                self._handled.add(request)
                self._out.write("\nstandard input is closed: nobody can confirm the lock\n")
                self._out.flush()
                self.stop_reason = (f"no operator to confirm the lock on {request.joint} "
                                    "(standard input closed; the operator confirms at the "
                                    "prompt)")
                return self.stop_reason
            who = line.strip() or default_operator()
        self.pending = None
        self._handled.add(request)
        ok, message = self._confirm(request.joint, request.lock, who)
        if not ok:
            self._out.write(f"\nlock confirmation refused: {message}\n")
            self._out.flush()
            return f"lock confirmation on {request.joint} refused: {message}"
        return None

    def _is_terminal(self) -> bool:
        try:
            return bool(self._stdin.isatty())
        except (OSError, ValueError, AttributeError):
            return False

    def _input_ready(self, timeout: float) -> bool:
        try:
            ready, _, _ = select.select([self._stdin], [], [], timeout)
        except (OSError, ValueError, TypeError):  # not a selectable stream: read blocking
            return True
        return bool(ready)

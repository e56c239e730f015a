"""drive_node's link to the cyclic process (no ROS): starting it, and the requests to it and
their replies.

:func:`spawn_cyclic_process` starts :data:`CYCLIC_MODULE` in a session of its own, linked by a
socket pair. A request carries an id; the reply with that id, read by the caller's reader
thread and handed to :meth:`RequestChannel.on_reply`, wakes the waiting caller. Thread-safe.
"""

from __future__ import annotations

import itertools
import os
import socket
import subprocess
import sys
import threading
from collections.abc import Callable
from multiprocessing.connection import Connection
from typing import Any

from superb_drivers.drive.cyclic_messages import Reply, Request
from superb_drivers.drive.state import DriveError

__all__ = ["CYCLIC_MODULE", "RequestChannel", "spawn_cyclic_process"]

CYCLIC_MODULE = "superb_drivers.drive.cyclic_process"  # what the cyclic process runs


def spawn_cyclic_process(priority: int) -> tuple[subprocess.Popen[bytes], Connection]:
    """Start the cyclic process at SCHED_FIFO ``priority``: the process and this end of its
    channel. A session of its own: a signal to drive_node's process group (a SIGKILL of the
    group, a terminal's Ctrl-C) leaves it to stop the drives in order."""
    ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([p for p in sys.path if p])
    process = subprocess.Popen(
        [sys.executable, "-m", CYCLIC_MODULE, "--fd", str(theirs.fileno()), "--priority",
         str(priority)], pass_fds=(theirs.fileno(),), env=env, start_new_session=True)
    theirs.close()
    return process, Connection(ours.detach())


class RequestChannel:
    """Requests over ``conn``; ``exit_text()`` says how the cyclic process ended (for errors)."""

    def __init__(self, conn: Connection, exit_text: Callable[[], str]) -> None:
        self.conn = conn
        self._exit_text = exit_text
        self._send_lock = threading.Lock()
        self._ids = itertools.count(1)
        self._pending: dict[int, tuple[threading.Event, list[Reply]]] = {}
        self._pending_lock = threading.Lock()

    def call(self, method: str, args: tuple[Any, ...], timeout: float) -> Any:
        """Send ``method(*args)`` and wait at most ``timeout`` s for its reply: its value.
        Raises what the cyclic process raised, or DriveError when it is gone, does not answer
        in time or ends meanwhile."""
        rid = next(self._ids)
        waiter: tuple[threading.Event, list[Reply]] = (threading.Event(), [])
        with self._pending_lock:
            self._pending[rid] = waiter
        try:
            with self._send_lock:
                self.conn.send(Request(rid, method, args))
        except (OSError, ValueError) as exc:
            with self._pending_lock:
                self._pending.pop(rid, None)
            raise DriveError(f"cyclic process gone ({self._exit_text()})") from exc
        if not waiter[0].wait(timeout):
            with self._pending_lock:
                self._pending.pop(rid, None)
            raise DriveError(f"cyclic process did not answer {method} in {timeout:.0f} s")
        if not waiter[1]:
            raise DriveError(f"cyclic process ended ({self._exit_text()}) during {method}")
        reply = waiter[1][0]
        if reply.error is not None:
            raise reply.error
        return reply.value

    def on_reply(self, reply: Reply) -> None:
        """A reply was read: wake its caller (a reply nobody waits for any more is dropped)."""
        with self._pending_lock:
            waiter = self._pending.pop(reply.id, None)
        if waiter is not None:
            waiter[1].append(reply)
            waiter[0].set()

    def fail_all(self) -> None:
        """The process ended: every waiting caller gets DriveError now."""
        with self._pending_lock:
            waiters, self._pending = list(self._pending.values()), {}
        for event, _box in waiters:
            event.set()

    def unread(self) -> bool:
        """Whether data from the cyclic process waits in the channel (read-only poll)."""
        try:
            return bool(self.conn.poll(0))
        except (OSError, ValueError, EOFError):
            return False

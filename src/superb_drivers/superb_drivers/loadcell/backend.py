"""DAQ backends: the small interface loadcell_node reads from, and the CAN FD implementation.

`CanFdDaq` opens a python-can bus with CAN FD enabled and runs one reader thread that does
nothing but `bus.recv` into a queue, so that a slow consumer never makes the kernel/virtual queue
overflow; `read()` drains the queue and validates + decodes all frames in one vectorised pass.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from typing import Any, Protocol

import can

from .frames import DEFAULT_ARBITRATION_ID, FrameBatch, batch_from_messages


def name_os_thread(name: str) -> None:
    """Give the calling thread an OS-visible name (Linux, <= 15 chars), for per-thread CPU
    accounting from outside (/proc/PID/task/TID/comm, psutil); a no-op elsewhere."""
    try:
        import ctypes

        libc = ctypes.CDLL(None)
        libc.prctl(15, name.encode()[:15], 0, 0, 0)  # PR_SET_NAME
    except (OSError, AttributeError):
        pass


class DaqBackend(Protocol):
    """What loadcell_node needs from a DAQ."""

    def start(self) -> None:
        """Open the link and start receiving."""

    def stop(self) -> None:
        """Stop receiving and close the link (idempotent)."""

    def read(self, timeout: float) -> FrameBatch:
        """All frames received since the last call (waits up to `timeout` s for the first)."""

    @property
    def description(self) -> str:
        """Human-readable link description for diagnostics."""

    @property
    def error(self) -> str | None:
        """Last link error (None when the link works)."""


class CanFdDaq:
    """The CAN FD DAQ, read through python-can (any interface that supports CAN FD)."""

    def __init__(
        self,
        interface: str = "socketcan",
        channel: str = "can0",
        fd: bool = True,
        arbitration_id: int = DEFAULT_ARBITRATION_ID,
        bus_kwargs: dict[str, Any] | None = None,
        max_queue_frames: int = 200_000,
    ) -> None:
        self.interface = interface
        self.channel = channel
        self.fd = fd
        self.arbitration_id = arbitration_id
        self.bus_kwargs = dict(bus_kwargs or {})
        self._queue: deque[can.Message] = deque()
        self._max_queue = max_queue_frames
        self._cond = threading.Condition()
        self._bus: can.BusABC | None = None
        self._thread: threading.Thread | None = None
        self._running = False
        self._error: str | None = None
        self.overflowed_frames = 0  # frames dropped because the consumer stalled (reported)

    @property
    def description(self) -> str:
        return f"{self.interface}:{self.channel} fd={self.fd} id=0x{self.arbitration_id:03X}"

    @property
    def error(self) -> str | None:
        return self._error

    def start(self) -> None:
        if self._running:
            return
        # "unix": a BusBridge client (sim_daq --bridge in another process), a python-can
        # interface of this package (drive.bus.UnixSocketBus)
        options = {"connect_timeout": 1.0} if self.interface == "unix" else {}
        self._bus = can.Bus(interface=self.interface, channel=self.channel, fd=self.fd,
                            **{**options, **self.bus_kwargs})
        self._running = True
        self._thread = threading.Thread(target=self._reader, name="loadcell-can-rx", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self._bus is not None:
            self._bus.shutdown()
            self._bus = None

    def _reader(self) -> None:
        name_os_thread("lc-can-rx")
        bus = self._bus
        assert bus is not None
        while self._running:
            try:
                msg = bus.recv(timeout=0.1)
            except (can.CanError, OSError, ValueError) as exc:
                self._error = f"CAN receive failed: {exc}"
                time.sleep(0.1)  # bounded retry cadence while the link is broken
                continue
            if msg is None:
                continue
            self._error = None
            with self._cond:
                if len(self._queue) >= self._max_queue:
                    self._queue.popleft()
                    self.overflowed_frames += 1
                self._queue.append(msg)
                if len(self._queue) == 1:
                    self._cond.notify()

    def read(self, timeout: float) -> FrameBatch:
        with self._cond:
            if not self._queue and timeout > 0:
                self._cond.wait(timeout)
            msgs = list(self._queue)
            self._queue.clear()
        return batch_from_messages(msgs, self.arbitration_id)

"""SIGINT/SIGTERM -> a flag, so that a node's main() can shut down in order (no ROS here).

rclpy's own signal handler shuts the ROS context down the moment SIGINT arrives, while the node's
threads (SYNC loop, publishers, DAQ workers) still run: they then fail with "publisher's context
is invalid" or "failed to initialize wait set". Instead, ``rclpy.init(...,
signal_handler_options=SignalHandlerOptions.NO)`` and :class:`StopSignal`: the main loop spins
with a timeout until :attr:`StopSignal.event` is set, then stops threads and devices, destroys
the nodes, and only then shuts the context down.
"""

from __future__ import annotations

import signal
import threading
from types import FrameType
from typing import Any


class StopSignal:
    """Context manager: SIGINT and SIGTERM set :attr:`event` (the previous handlers come back
    on exit). A second SIGINT while stopping raises KeyboardInterrupt (an impatient operator)."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.event = threading.Event()
        self._previous: dict[int, Any] = {}

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        if self.event.is_set() and signum == signal.SIGINT:
            raise KeyboardInterrupt
        self.event.set()

    def __enter__(self) -> StopSignal:
        if threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                self._previous[sig] = signal.signal(sig, self._handler)
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()

    def is_set(self) -> bool:
        return self.event.is_set()

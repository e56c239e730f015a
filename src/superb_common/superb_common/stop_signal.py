"""SIGINT/SIGTERM -> a flag, so that a main() can shut down in order (no ROS here).

rclpy's own signal handler shuts the ROS context down the moment SIGINT arrives, while the node's
threads (SYNC loop, publishers, DAQ workers) still run: they then fail with "publisher's context
is invalid" or "failed to initialize wait set". Instead the node runner initialises rclpy with
``SignalHandlerOptions.NO`` and installs a :class:`StopSignal`: the main loop spins with a
timeout until the flag is set, then stops threads and devices, destroys the nodes, and only then
shuts the context down.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable
from types import FrameType
from typing import Any


class StopSignal:
    """Context manager: SIGINT and SIGTERM set :attr:`event` (the previous handlers come back on
    exit).

    ``names`` lists the signals received, in order (``"SIGINT"``, ``"SIGTERM"``). With
    ``raise_on_second_sigint`` a second SIGINT raises KeyboardInterrupt (an impatient operator
    leaves at once); without it the caller decides what a second signal means (the recorder
    closes its bag without the drain). ``on_first`` runs in the handler on the first signal (a
    short message to the operator, for example).
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self, *, raise_on_second_sigint: bool = True,
                 on_first: Callable[[str], None] | None = None) -> None:
        self.event = threading.Event()
        self.names: list[str] = []
        self._raise_on_second = raise_on_second_sigint
        self._on_first = on_first
        self._previous: dict[int, Any] = {}

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        name = signal.Signals(signum).name
        self.names.append(name)
        if self.event.is_set():
            if self._raise_on_second and signum == signal.SIGINT:
                raise KeyboardInterrupt
            return
        self.event.set()
        if self._on_first is not None:
            self._on_first(name)

    def __enter__(self) -> StopSignal:
        if threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                self._previous[sig] = signal.signal(sig, self._handler)
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()

    def set(self) -> None:
        """Ask for a stop from code (as a signal would)."""
        self.event.set()

    def is_set(self) -> bool:
        return self.event.is_set()

    @property
    def count(self) -> int:
        """How many signals arrived."""
        return len(self.names)

"""The tools of a commissioning check that drives one drive over SDO and times its EMCY: SDO
access that turns every failure into :class:`WatchdogAbort` with the object named, CiA 402 state
waits, a periodic frame sender on its own thread, a log of the drive's EMCY with their host
receive times, and :class:`Phase`, what one timed silence made the drive do.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TypeVar

import canopen

from superb_drivers.commissioning.sdo import object_name
from superb_drivers.drive import cia402 as c
from superb_drivers.drive.cia402 import State

T = TypeVar("T")

__all__ = ["EmcyLog", "Periodic", "Phase", "WatchdogAbort", "read", "state_of",
           "wait_state", "write"]


class WatchdogAbort(RuntimeError):
    """The check cannot go on with this drive (the message says why)."""


def _sdo(what: str, fn: Callable[[], T]) -> T:
    try:
        return fn()
    except canopen.SdoAbortedError as exc:
        raise WatchdogAbort(f"SDO {what} aborted: {exc}") from exc
    except canopen.SdoCommunicationError as exc:
        raise WatchdogAbort(f"no SDO response to {what} ({exc})") from exc
    except KeyError as exc:
        raise WatchdogAbort(f"{what}: not in the EDS") from exc


def read(node: canopen.RemoteNode, index: int, sub: int | None = None) -> int:
    var = node.sdo[index] if sub is None else node.sdo[index][sub]

    def fn() -> int:
        value = var.raw
        if not isinstance(value, int):
            raise WatchdogAbort(f"{object_name(index, sub)} is not an integer ({value!r})")
        return value
    return _sdo(f"read {object_name(index, sub)}", fn)


def write(node: canopen.RemoteNode, index: int, sub: int | None, value: int) -> None:
    var = node.sdo[index] if sub is None else node.sdo[index][sub]

    def fn() -> None:
        var.raw = value
    _sdo(f"write {object_name(index, sub)} = {value}", fn)


def state_of(node: canopen.RemoteNode) -> State:
    return c.decode_statusword(read(node, c.STATUSWORD))


def wait_state(node: canopen.RemoteNode, accept: Callable[[State], bool], timeout: float
               ) -> State:
    """Poll the statusword (SDO) until ``accept(state)`` or ``timeout`` s; the last state."""
    end = time.monotonic() + timeout
    while True:
        state = state_of(node)
        if accept(state) or time.monotonic() > end:
            return state
        time.sleep(0.01)


class Periodic:
    """A thread calling ``send`` every ``period`` s; ``cycles`` counts the calls, ``sent`` the
    ones that returned True (a frame of interest sent), ``last`` is the host time (time.time())
    right after the last of those."""

    def __init__(self, period: float, send: Callable[[], bool], name: str) -> None:
        self.period = period
        self._send = send
        self._stop = threading.Event()
        self._cond = threading.Condition()
        self.last: float | None = None
        self.sent = 0
        self.cycles = 0
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def _run(self) -> None:
        next_due = time.monotonic()
        while not self._stop.is_set():
            sent = self._send()
            with self._cond:
                if sent:
                    self.last = time.time()
                    self.sent += 1
                self.cycles += 1
                self._cond.notify_all()
            next_due += self.period
            self._stop.wait(max(0.0, next_due - time.monotonic()))

    def wait_cycles(self, n: int, timeout: float) -> bool:
        """Wait until ``n`` more calls have been made (False after ``timeout`` s)."""
        with self._cond:
            goal = self.cycles + n
            return self._cond.wait_for(lambda: self.cycles >= goal, timeout)

    def start(self) -> Periodic:
        self._thread.start()
        return self

    def stop(self) -> float | None:
        """Stop sending (returns once no frame can follow); the time of the last frame."""
        self._stop.set()
        self._thread.join(timeout=2.0)
        return self.last


@dataclass
class EmcyLog:
    """The EMCY frames (0x080 + node id) of one drive: (error code, host time received)."""

    frames: list[tuple[int, float]] = field(default_factory=list)
    _cond: threading.Condition = field(default_factory=threading.Condition)

    def on_frame(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if len(data) < 2:
            return
        now = time.time()
        # the frame's own stamp when it is on this host's clock (socketcan, virtual bus)
        when = timestamp if timestamp and abs(timestamp - now) < 1.0 else now
        with self._cond:
            self.frames.append((int.from_bytes(data[:2], "little"), when))
            self._cond.notify_all()

    def wait_for(self, code: int, after: float, timeout: float) -> float | None:
        """The time of the first EMCY ``code`` received after ``after``, waiting up to
        ``timeout`` s for it; None when none came."""
        end = time.monotonic() + timeout
        with self._cond:
            while True:
                hit = next((t for k, t in self.frames if k == code and t >= after), None)
                left = end - time.monotonic()
                if hit is not None or left <= 0:
                    return hit
                self._cond.wait(left)

    def codes_since(self, after: float) -> list[int]:
        with self._cond:
            return [k for k, t in self.frames if t >= after]


@dataclass
class Phase:
    """What one half of the check saw."""

    name: str  # "Heartbeat" / "RPDO1": what stops
    frame: str  # the frame whose silence is timed, in a sentence
    code: int
    bound: float  # s allowed from the last frame to the EMCY
    delay: float | None = None  # s from the last frame to the EMCY (None: no EMCY)
    state: State = State.UNKNOWN  # after the EMCY (or at the end of the wait)
    other: list[int] = field(default_factory=list)  # other EMCY codes seen meanwhile

    @property
    def passed(self) -> bool:
        return self.delay is not None and self.delay <= self.bound and c.is_fault(self.state)

    def value(self) -> str:
        if self.delay is None:
            return f"no 0x{self.code:04X}"
        return f"0x{self.code:04X} after {self.delay * 1000:.0f} ms"

    def problem(self) -> str:
        if self.passed:
            return ""
        if self.delay is None:
            seen = ", ".join(f"0x{k:04X}" for k in self.other) or "none"
            return (f"no EMCY 0x{self.code:04X} ({c.emcy_name(self.code)}) within "
                    f"{self.bound * 1000:.0f} ms of the last {self.frame} sent (other "
                    f"EMCY: {seen}); the drive is {self.state.value}")
        if self.delay > self.bound:
            return (f"EMCY 0x{self.code:04X} only {self.delay * 1000:.0f} ms after the last "
                    f"{self.frame}, more than {self.bound * 1000:.0f} ms")
        return (f"EMCY 0x{self.code:04X} came but the drive is {self.state.value}, not in "
                "FAULT: it does not stop")

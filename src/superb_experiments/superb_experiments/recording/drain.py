"""The stop drain: after a stop request, wait until every live topic has delivered a message
from after the stop, so that nothing published before it is lost (docs/recording.md)."""

from __future__ import annotations

import struct
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from rosbags.typesys.store import Typestore

#: A topic whose last header stamp is further than this from its receive time has stamps on
#: another clock (e.g. a device clock): the stop drain judges it by receive time instead.
STAMP_CLOCK_TOLERANCE_NS = 10 * 10**9


def message_has_header(typestore: Typestore, msgtype: str) -> bool:
    """Whether ``msgtype`` starts with a ``std_msgs/Header`` (its stamp is then readable raw)."""
    try:
        fields = typestore.fielddefs[msgtype][1]
    except KeyError:
        return False
    return bool(fields) and fields[0][1][1] == "std_msgs/msg/Header"


def header_stamp_ns(data: bytes | memoryview) -> int | None:
    """The header stamp of a serialized message that starts with a std_msgs/Header, in ns.

    CDR: a 4-byte encapsulation header (byte 1 odd: little endian), then ``stamp.sec`` (int32)
    and ``stamp.nanosec`` (uint32). None if the data is too short.
    """
    if len(data) < 12:
        return None
    sec, nsec = struct.unpack_from("<iI" if data[1] & 1 else ">iI", data, 4)
    return sec * 1_000_000_000 + nsec


@dataclass
class DrainTopic:
    """A topic the stop waits for: how its messages are dated."""

    topic: str
    by_stamp: bool  # header stamp (else receive time)


class StopDrain:
    """After a stop request: has every live topic delivered a message from after the stop?

    Messages published before the stop may still be in the middleware (a loaded machine delayed
    ``joint_states`` by ~0.8 s). A topic is drained once a message dated at or after the stop
    time arrives: then, with reliable in-order delivery per publisher, nothing older is still on
    its way. Dated by header stamp when the type has one (and its stamps are on the recorder's
    clock), else by receive time. Bounded by ``timeout_s``; what timed out is reported.
    """

    def __init__(self, stop_ns: int, timeout_s: float,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.stop_ns = int(stop_ns)
        self.clock = clock
        self.started = clock()
        self.deadline = self.started + max(0.0, timeout_s)
        self.waiting: dict[str, DrainTopic] = {}
        self.drained: dict[str, float] = {}   # topic -> s after the request
        self.skipped: dict[str, str] = {}     # topic -> why it was not waited for
        self.by_receive_time: list[str] = []
        self.finished_at: float | None = None

    def wait_for(self, topic: str, by_stamp: bool) -> None:
        self.waiting[topic] = DrainTopic(topic, by_stamp)
        if not by_stamp:
            self.by_receive_time.append(topic)

    def skip(self, topic: str, why: str) -> None:
        self.skipped[topic] = why

    def observe(self, topic: str, data: bytes | memoryview, receive_ns: int) -> None:
        """A message of ``topic`` was written: is the topic drained now?"""
        spec = self.waiting.get(topic)
        if spec is None:
            return
        t = header_stamp_ns(data) if spec.by_stamp else None
        if (receive_ns if t is None else t) >= self.stop_ns:
            del self.waiting[topic]
            self.drained[topic] = round(self.clock() - self.started, 4)

    @property
    def complete(self) -> bool:
        return not self.waiting

    def expired(self) -> bool:
        return self.clock() >= self.deadline

    def finish(self) -> dict[str, Any]:
        """Stop waiting; the report stored in run.yaml (``stop_drain``)."""
        if self.finished_at is None:
            self.finished_at = self.clock()
        return {
            "stop_time_ns": self.stop_ns,
            "duration_s": round(self.finished_at - self.started, 4),
            "timeout_s": round(self.deadline - self.started, 4),
            "drained": dict(sorted(self.drained.items())),
            "timed_out": sorted(self.waiting),
            "skipped": dict(sorted(self.skipped.items())),
            "by_receive_time": sorted(self.by_receive_time),
        }

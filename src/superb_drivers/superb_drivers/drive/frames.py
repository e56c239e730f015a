"""Counting malformed and unexpected CAN frames on the drive bus (a python-can Listener).

The canopen library drops frames it cannot use; this listener sits on the same bus and says what
was wrong with each frame, so the counts can be reported (``drive/state``, ``diagnostics``):

- *unexpected*: a COB-ID no device of this bus should send (not one of the drives' TPDOs, EMCY,
  SDO responses, heartbeats, nor SYNC/NMT/RPDO/SDO requests of another master), extended ids,
  remote frames;
- *malformed*: an expected COB-ID with the wrong length (TPDO size differs from its mapping,
  heartbeat not 1 byte, EMCY or SDO not 8 bytes), and error frames.
"""

from __future__ import annotations

import threading
from collections import Counter
from collections.abc import Iterable

import can


class FrameMonitor(can.Listener):
    """Classifies every received frame (thread-safe counters)."""

    def __init__(self, node_ids: Iterable[int]) -> None:
        self._lock = threading.Lock()
        self.malformed = 0
        self.unexpected = 0
        self.total = 0
        self.reasons: Counter[str] = Counter()
        self._expected_len: dict[int, int | None] = {0x80: None, 0x000: 2}
        for nid in node_ids:
            self._expected_len.update({
                0x080 + nid: 8,  # EMCY
                0x580 + nid: 8,  # SDO response
                0x600 + nid: 8,  # SDO request (another client)
                0x700 + nid: 1,  # heartbeat / boot-up
                0x200 + nid: None, 0x300 + nid: None,  # RPDOs (another master)
            })

    def expect_pdo(self, cob_id: int, length: int) -> None:
        """Declare a TPDO the drives send and its mapped length in bytes."""
        with self._lock:
            self._expected_len[cob_id] = length

    def expect(self, cob_id: int, length: int | None = None) -> None:
        with self._lock:
            self._expected_len[cob_id] = length

    def _count(self, kind: str, reason: str) -> None:
        if kind == "malformed":
            self.malformed += 1
        else:
            self.unexpected += 1
        self.reasons[reason] += 1

    def on_message_received(self, msg: can.Message) -> None:
        with self._lock:
            self.total += 1
            if msg.is_error_frame:
                self._count("malformed", "error frame")
                return
            if msg.is_extended_id:
                self._count("unexpected", "extended id")
                return
            if msg.is_remote_frame:
                self._count("unexpected", f"remote frame 0x{msg.arbitration_id:03X}")
                return
            cob = msg.arbitration_id
            if cob not in self._expected_len:
                self._count("unexpected", f"cob-id 0x{cob:03X}")
                return
            want = self._expected_len[cob]
            if want is not None and len(msg.data) != want:
                self._count("malformed", f"cob-id 0x{cob:03X} length {len(msg.data)} != {want}")

    def counts(self) -> tuple[int, int]:
        with self._lock:
            return self.malformed, self.unexpected

    def stop(self) -> None:  # can.Listener API
        pass

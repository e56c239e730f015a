"""The DAQ behind a UNIX-socket CAN bridge, read in blocks: loadcell_node's ``interface="unix"``.

The simulated devices (``sim_devices``, ``sim_daq --bridge``) serve the DAQ's CAN FD frames on a
UNIX stream socket, 72-byte wire records one after the other (``superb_drivers.drive.wire``;
:mod:`.wire_block`). :class:`StreamDaq` reads that stream in large chunks (one ``recv_into``
for whatever has arrived, up to 64 KiB: about 900 frames) in a reader thread, and ``read()``
turns everything received since the last call into one numpy array of records, validated and
decoded in one pass (:func:`.wire_block.batch_from_records`), where :class:`.backend.CanFdDaq`
made a python-can message per frame (1667 a second) and handed each through a queue.

Each record is stamped with the time the chunk that completed it was received, as a CAN
adapter stamps a frame when it has it. Records are never reordered; a consumer that stalls for
longer than the queue (``max_queue_frames``) loses the oldest whole chunks, counted in
:attr:`StreamDaq.overflowed_frames` (as CanFdDaq counts its queue's). When the bridge closes the
connection (the simulated devices restarted) the reader reports it as :attr:`StreamDaq.error`
and connects again.
"""

from __future__ import annotations

import contextlib
import select
import socket
import threading
import time
from collections import deque

import can
import numpy as np

from superb_drivers.drive.wire import connect_unix

from .backend import name_os_thread
from .frames import DEFAULT_ARBITRATION_ID, FrameBatch
from .wire_block import RECORD_BYTES, WIRE_DTYPE, batch_from_records

__all__ = ["StreamDaq"]

CHUNK_BYTES = 64 * 1024
RECONNECT_PERIOD_S = 0.1


class StreamDaq:
    """A :class:`.backend.DaqBackend` for a DAQ behind a UNIX-socket bridge (``channel``: the
    socket's path), read in blocks (module docstring)."""

    def __init__(self, channel: str, arbitration_id: int = DEFAULT_ARBITRATION_ID,
                 connect_timeout: float = 1.0, max_queue_frames: int = 200_000) -> None:
        self.channel = channel
        self.arbitration_id = arbitration_id
        self.connect_timeout = connect_timeout
        self._max_bytes = max_queue_frames * RECORD_BYTES
        self._chunks: deque[tuple[bytes, float]] = deque()  # whole records, receive time
        self._queued = 0  # bytes in _chunks
        self._cond = threading.Condition()
        self._sock: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._running = False
        self._error: str | None = None
        self.overflowed_frames = 0  # frames dropped because the consumer stalled (reported)

    @property
    def description(self) -> str:
        return f"unix:{self.channel} fd=True id=0x{self.arbitration_id:03X} (blocks)"

    @property
    def error(self) -> str | None:
        return self._error

    def _connect(self, timeout: float) -> socket.socket:
        return connect_unix(self.channel, socket.SOCK_STREAM, timeout, "bridge")

    def start(self) -> None:
        """Connect (waits up to ``connect_timeout`` s for the bridge; CanInitializationError
        after it) and start the reader thread."""
        if self._running:
            return
        self._sock = self._connect(self.connect_timeout)
        self._running = True
        self._thread = threading.Thread(target=self._reader, name="loadcell-unix-rx",
                                        daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self._sock is not None:
            with contextlib.suppress(OSError):
                self._sock.close()
            self._sock = None

    def _reader(self) -> None:
        name_os_thread("lc-unix-rx")
        buf = bytearray(CHUNK_BYTES)
        view = memoryview(buf)
        rest = b""  # the start of a record whose end has not arrived
        while self._running:
            sock = self._sock
            if sock is None:
                try:
                    self._sock = self._connect(0.0)
                    rest = b""
                except can.CanInitializationError:
                    time.sleep(RECONNECT_PERIOD_S)
                continue
            try:
                ready, _, _ = select.select([sock], [], [], 0.1)
                n = sock.recv_into(buf) if ready else -1
            except (OSError, ValueError) as exc:
                n, self._error = 0, f"CAN receive failed: {exc}"
            if n < 0:
                continue
            if n == 0:  # the bridge closed the connection: connect again
                self._error = self._error or "CAN bridge closed the connection"
                with contextlib.suppress(OSError):
                    sock.close()
                self._sock = None
                continue
            stamp = time.time()
            self._error = None
            data = rest + view[:n] if rest else bytes(view[:n])
            whole = len(data) - len(data) % RECORD_BYTES
            rest = data[whole:]
            if whole:
                self._queue(data[:whole], stamp)

    def _queue(self, records: bytes, stamp: float) -> None:
        with self._cond:
            self._chunks.append((records, stamp))
            self._queued += len(records)
            while self._queued > self._max_bytes and len(self._chunks) > 1:
                old, _t = self._chunks.popleft()
                self._queued -= len(old)
                self.overflowed_frames += len(old) // RECORD_BYTES
            if len(self._chunks) == 1:
                self._cond.notify()

    def read(self, timeout: float) -> FrameBatch:
        """Every frame received since the last call, validated and decoded in one pass
        (waits up to ``timeout`` s for the first)."""
        with self._cond:
            if not self._chunks and timeout > 0:
                self._cond.wait(timeout)
            chunks = list(self._chunks)
            self._chunks.clear()
            self._queued = 0
        if not chunks:
            return batch_from_records(np.zeros(0, dtype=WIRE_DTYPE), np.zeros(0),
                                      self.arbitration_id)
        records = np.frombuffer(b"".join(c for c, _t in chunks), dtype=WIRE_DTYPE)
        stamps = np.repeat([t for _c, t in chunks], [len(c) // RECORD_BYTES for c, _t in chunks])
        return batch_from_records(records, stamps, self.arbitration_id)

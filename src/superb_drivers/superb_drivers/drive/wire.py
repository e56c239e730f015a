"""The wire format of the project's CAN links between processes: one CAN frame, 72 bytes.

``FRAME``: arbitration id (uint32), flags (``F_*``: extended, remote, error, CAN FD, bit rate
switch), data length (bytes, <= 8 classic, <= 64 FD), two pad bytes, 64 data bytes (zero
padded). :class:`.bus.UnixSocketBus` and :class:`.bus.BusBridge` send it on a stream socket,
:class:`.peer_bus.PeerSocketBus` one per datagram after its send stamp. The receiver stamps each
frame when it reads it (unix time, :func:`unpack_frame`), as a CAN adapter does.

This module imports nothing else of the package: both links share it.
"""

from __future__ import annotations

import socket
import struct
import time

import can

__all__ = ["FRAME", "F_BRS", "F_ERROR", "F_EXTENDED", "F_FD", "F_REMOTE", "connect_unix",
           "pack_frame", "unpack_frame"]

RETRY_S = 0.05  # s between connection attempts while the other side is not listening yet


def connect_unix(path: str, kind: int, timeout: float, what: str) -> socket.socket:
    """A UNIX socket of ``kind`` (``socket.SOCK_STREAM``, ``SOCK_SEQPACKET``) connected to
    ``path``, retried every ``RETRY_S`` for up to ``timeout`` s while nothing listens there
    (``can.CanInitializationError`` "no CAN ``what`` listening on ``path``" after it)."""
    deadline = time.monotonic() + timeout
    while True:
        sock = socket.socket(socket.AF_UNIX, kind)
        try:
            sock.connect(path)
            return sock
        except (FileNotFoundError, ConnectionRefusedError):
            sock.close()
            if time.monotonic() > deadline:
                raise can.CanInitializationError(
                    f"no CAN {what} listening on {path}") from None
            time.sleep(RETRY_S)

FRAME = struct.Struct("<IBB2x64s")  # id, flags, length, data -> 72 bytes
F_EXTENDED, F_REMOTE, F_ERROR, F_FD, F_BRS = 1, 2, 4, 8, 16


def pack_frame(msg: can.Message) -> bytes:
    """``msg`` as one 72-byte record (data beyond 8 bytes classic / 64 FD is cut)."""
    flags = ((F_EXTENDED if msg.is_extended_id else 0) | (F_REMOTE if msg.is_remote_frame else 0)
             | (F_ERROR if msg.is_error_frame else 0) | (F_FD if msg.is_fd else 0)
             | (F_BRS if msg.bitrate_switch else 0))
    data = bytes(msg.data or b"")[:64]
    length = min(msg.dlc, 64) if msg.is_fd else min(msg.dlc, 8)
    return FRAME.pack(msg.arbitration_id, flags, length, data.ljust(64, b"\0"))


def unpack_frame(raw: bytes) -> can.Message:
    """The frame of a 72-byte record, stamped now (``time.time()``); raises ``struct.error``
    if ``raw`` is not ``FRAME.size`` bytes."""
    arb, flags, length, data = FRAME.unpack(raw)
    fd = bool(flags & F_FD)
    return can.Message(arbitration_id=arb, is_extended_id=bool(flags & F_EXTENDED),
                       is_remote_frame=bool(flags & F_REMOTE),
                       is_error_frame=bool(flags & F_ERROR), is_fd=fd,
                       bitrate_switch=bool(flags & F_BRS), dlc=length,
                       data=data[:length] if not flags & F_REMOTE else None,
                       timestamp=time.time())

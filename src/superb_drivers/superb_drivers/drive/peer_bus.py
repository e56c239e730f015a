"""A point-to-point CAN link between two processes as a python-can bus (no relay in between).

``PeerSocketBus(path, listen=True)`` is one end (the simulated devices': ``sim_drives --p2p``),
``PeerSocketBus(path)`` the other (the drive master's cyclic process: ``interface="unix-p2p"``).
Each frame is one message of a ``SOCK_SEQPACKET`` UNIX socket in the wire format of
:mod:`.wire` (72 bytes), sent by the sender's thread straight into the receiver's socket: no
Python thread relays it, unlike :class:`.bus.BusBridge`, whose relay thread had to win the GIL
of the device process for every frame.

Receive stamps come from the kernel (``SO_TIMESTAMPNS``): the time the frame entered the
socket, as a CAN adapter stamps a frame when it is on the wire, so a receiving thread that runs
late does not make a TPDO look like the answer to a later SYNC (the master attributes TPDOs to
SYNCs by these stamps, :mod:`.history`). A frame sent with a timestamp (> 0) carries it instead
(80 bytes a message: the stamp, then the bridge's 72-byte record): the simulated drives stamp
their TPDOs with the time their hardware would have sent them, right after the SYNC, whatever
the Python process answering it was doing (``SimulatedDriveSet(stamp_tpdos=True)``).

Sending never blocks, as on a bus, where a slow receiver loses frames in its own RX FIFO
instead of holding up the sender: the socket buffer holds about 0.1 s of traffic
(``SEND_BUFFER_BYTES``) and a frame that does not fit is dropped and counted
(:attr:`PeerSocketBus.overruns`); why: docs/drives.md, "Process layout and timing".

Like a CAN bus with two nodes: the listening end serves one peer at a time (a second one waits
in the backlog until the first is gone: a restarted drive_node finds the drives once its
predecessor's process has ended); while it has no peer, what it sends reaches nobody and is
dropped, as a frame nobody acknowledges; the connecting end whose peer has gone receives
silence and fails to send (a bus-off, ``CanOperationError``).
"""

from __future__ import annotations

import contextlib
import os
import select
import socket
import struct
import threading
import time
from typing import Any

import can

from superb_drivers.drive.bus_load import BusLoadMeter
from superb_drivers.drive.bus_timing import DEFAULT_BITRATE
from superb_drivers.drive.wire import FRAME, connect_unix, pack_frame, unpack_frame

#: a frame on the link: the sender's transmit time (unix s; 0: none) and the bridge's record
STAMP = struct.Struct("<d")
MESSAGE_SIZE = STAMP.size + FRAME.size
SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)  # Linux value; Python 3.11 lacks it
_TIMESPEC = struct.Struct("qq")
# what a slow receiver may leave queued: about 0.1 s of the link's traffic (3 messages a ms;
# the buffer counts each message's kernel overhead, ~380 bytes: 340 messages). A receiver
# further behind loses frames, as a CAN controller's RX FIFO does, instead of answering an SDO
# request seconds late (8 MB queued 7 s: the simulated drives' SDO answers timed out)
SEND_BUFFER_BYTES = 128 * 1024
SO_SNDBUFFORCE = getattr(socket, "SO_SNDBUFFORCE", 32)


def _open(sock: socket.socket) -> socket.socket:
    """Receive stamps on, a send buffer of SEND_BUFFER_BYTES (forced where permitted)."""
    sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
    try:
        sock.setsockopt(socket.SOL_SOCKET, SO_SNDBUFFORCE, SEND_BUFFER_BYTES)
    except OSError:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SEND_BUFFER_BYTES)
    return sock
_ANCILLARY = socket.CMSG_SPACE(_TIMESPEC.size)


def _stamp(ancillary: list[tuple[int, int, bytes]]) -> float | None:
    for level, kind, data in ancillary:
        if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS and len(data) >= 16:
            sec, nsec = _TIMESPEC.unpack(data[:16])
            return sec + nsec * 1e-9
    return None


class PeerSocketBus(can.BusABC):
    """One end of a point-to-point CAN link over a UNIX socket (see module docstring)."""

    def __init__(self, channel: str, listen: bool = False, connect_timeout: float = 5.0,
                 bitrate: float = DEFAULT_BITRATE, **kwargs: Any) -> None:
        """``bitrate`` (bit/s): of the CAN bus this link stands for, for :attr:`load_meter`."""
        self.channel_info = f"point-to-point {'listening on' if listen else 'to'} {channel}"
        #: every frame sent or received through this end: on a link of two ends, the whole bus
        self.load_meter = BusLoadMeter(bitrate)
        self.path = channel
        self._listen = listen
        self._lock = threading.Lock()  # guards _peer (send from any thread, recv from one)
        self._peer: socket.socket | None = None
        self._server: socket.socket | None = None
        #: frames the other end could not take (its socket full: it has not read for seconds)
        self.overruns = 0
        if listen:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(channel)
            self._server = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
            self._server.bind(channel)
            self._server.listen(4)
        else:
            self._peer = self._connect(channel, connect_timeout)
        super().__init__(channel=channel, **kwargs)

    @staticmethod
    def _connect(path: str, timeout: float) -> socket.socket:
        return _open(connect_unix(path, socket.SOCK_SEQPACKET, timeout, "peer"))

    @property
    def connected(self) -> bool:
        """Whether a peer is on the other end now."""
        return self._peer is not None

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        peer = self._peer
        if peer is None:
            if self._listen:
                return  # nobody on the bus: the frame reaches nobody
            raise can.CanOperationError(f"CAN peer on {self.path} gone")
        try:
            # never blocks: a receiver that does not read is its own RX overrun, as on a bus
            peer.send(STAMP.pack(msg.timestamp if msg.timestamp > 0 else 0.0)
                      + pack_frame(msg), socket.MSG_DONTWAIT)
        except BlockingIOError:
            self.overruns += 1  # (on the wire all the same: lost in the receiver's FIFO)
            self.load_meter.count_sent(msg)
            return
        except OSError as exc:
            self._drop(peer)
            if self._listen:
                return
            raise can.CanOperationError(f"CAN peer on {self.path} gone ({exc})") from exc
        self.load_meter.count_sent(msg)

    def _drop(self, peer: socket.socket) -> None:
        with self._lock:
            if self._peer is peer:
                self._peer = None
        with contextlib.suppress(OSError):
            peer.close()

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            peer = self._peer
            # the listening end takes the next peer only once the current one is gone
            wait = [peer] if peer is not None else [s for s in (self._server,) if s is not None]
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            if not wait:  # the connecting end, peer gone: silence
                time.sleep(left if left is not None else 0.1)
                return None, False
            try:
                ready, _, _ = select.select(wait, [], [], left)
            except (OSError, ValueError):  # closed while waiting (shutdown)
                return None, False
            if not ready:
                return None, False
            if peer is None:
                if self._server is not None:
                    try:
                        conn, _ = self._server.accept()
                    except OSError:  # closed meanwhile (shutdown)
                        return None, False
                    with self._lock:
                        self._peer = _open(conn)
                continue
            try:
                raw, ancillary, _flags, _addr = peer.recvmsg(MESSAGE_SIZE, _ANCILLARY)
            except OSError:
                raw = b""
            if len(raw) != MESSAGE_SIZE:  # end of file (peer gone) or a foreign message
                if not raw:
                    self._drop(peer)
                continue
            (sent,) = STAMP.unpack_from(raw)
            msg = unpack_frame(raw[STAMP.size:])
            stamp = sent or _stamp(ancillary)
            if stamp is not None:
                msg.timestamp = stamp
            self.load_meter.on_message_received(msg)
            return msg, False

    def shutdown(self) -> None:
        with self._lock:
            peer, self._peer = self._peer, None
        for sock in (peer, self._server):
            if sock is not None:
                with contextlib.suppress(OSError):
                    sock.close()
        if self._server is not None:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.path)
            self._server = None
        super().shutdown()

"""The simulated DAQ's CAN FD link to loadcell_node in another process, taking frames in blocks.

:class:`DaqLink` serves the DAQ's frames on a UNIX stream socket in the wire format of the
project's bridge (``superb_drivers.drive.wire``: 72-byte records; what ``drive.bus.BusBridge``
serves, so a ``UnixSocketBus`` client reads it as well as loadcell_node's block reader,
``superb_drivers.loadcell.stream``). The DAQ hands it a whole chunk of frames at once
(``SimulatedDaq(link=...)``): one numpy array of records (``loadcell.wire_block``) and one
``sendall`` per client, where the bridge took each frame as a python-can message from a virtual
bus, in a thread of its own, and sent it by itself (1667 a second).

Nothing is relayed from the clients (the DAQ receives nothing). A client that has not taken
its frames for ``SEND_TIMEOUT_S`` is dropped, as the bridge drops one whose socket fails; what
it missed it sees as a gap in the DAQ's sample counter.
"""

from __future__ import annotations

import contextlib
import logging
import os
import socket
import threading

import can
import numpy as np

from superb_drivers.drive.wire import pack_frame
from superb_drivers.loadcell.wire_block import records_of_payloads

__all__ = ["DaqLink"]

LOG = logging.getLogger(__name__)
SEND_TIMEOUT_S = 2.0


class DaqLink:
    """The DAQ's end of a UNIX-socket CAN FD link at ``path`` (module docstring)."""

    def __init__(self, path: str) -> None:
        self.path = path
        with contextlib.suppress(FileNotFoundError):
            os.unlink(path)
        self._server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self._server.bind(path)
        self._server.listen(8)
        self._server.settimeout(0.2)
        self._clients: list[socket.socket] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._accepting = threading.Thread(target=self._accept, daemon=True,
                                           name="daq-link-accept")
        self._accepting.start()

    @property
    def client_count(self) -> int:
        with self._lock:
            return len(self._clients)

    def _accept(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self._server.accept()
            except (TimeoutError, OSError):
                continue
            conn.settimeout(SEND_TIMEOUT_S)
            with self._lock:
                self._clients.append(conn)

    def send_block(self, payloads: np.ndarray, arbitration_id: int) -> int:
        """Send M CAN FD frames with the (M, 64) uint8 ``payloads`` to every client, in one
        write each; returns M (sent, as on a bus, whether anyone listens or not)."""
        records = records_of_payloads(payloads, arbitration_id)
        self._broadcast(records.tobytes())
        return int(records.shape[0])

    def send(self, msg: can.Message) -> None:
        """Send one frame (the malformed frames of the DAQ's test hook)."""
        self._broadcast(pack_frame(msg))

    def _broadcast(self, raw: bytes) -> None:
        with self._lock:
            clients = list(self._clients)
        for c in clients:
            try:
                c.sendall(raw)
            except OSError as exc:  # (a timeout included: the client stopped reading)
                LOG.warning("DAQ link: client dropped (%s)", exc)
                self._drop(c)

    def _drop(self, conn: socket.socket) -> None:
        with self._lock:
            if conn in self._clients:
                self._clients.remove(conn)
        with contextlib.suppress(OSError):
            conn.close()

    def close(self) -> None:
        self._stop.set()
        self._accepting.join(timeout=1.0)
        with self._lock:
            clients, self._clients = self._clients, []
        for c in clients:
            with contextlib.suppress(OSError):
                c.close()
        with contextlib.suppress(OSError):
            self._server.close()
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.path)

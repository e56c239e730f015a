"""Creating the python-can bus, and a loopback bridge that lets a CAN bus cross processes.

``make_bus(interface, channel, bitrate)`` gives a python-can bus for any python-can interface
(``socketcan``, ``pcan``, ``kvaser``, ... on real hardware; ``virtual`` inside one process) plus
the two this package registers with python-can (entry-point group ``can.interface``, setup.py),
which ``can.Bus(interface=...)`` finds in any process: ``unix``, :class:`UnixSocketBus`, a
client of a :class:`BusBridge`, where ``channel`` is the path of a UNIX socket, and
``unix-p2p``, the master's end of a point-to-point link (:class:`.peer_bus.PeerSocketBus`).

python-can's virtual bus only works inside one process; the bridge joins a virtual bus of one
process (e.g. ``sim_drives`` hosting the simulated drives) with clients in other processes
(e.g. ``drive_node``), so that killing a client really cuts its CAN traffic. It is a plain byte
relay of whole CAN frames, no protocol logic, loopback only (a filesystem socket).

Wire format: 72 bytes per frame (:mod:`.wire`): arbitration id, flags (extended, remote, error,
CAN FD, bit rate switch), data length and up to 64 data bytes; the receiver stamps each frame
when it reads it, as a CAN adapter does (the drive master attributes TPDOs to SYNCs by these
host times), so that CAN FD frames (the load-cell DAQ's: ``sim_daq --bridge``, the
load-cell backend's ``interface="unix"``) cross it as well as classic ones.
"""

from __future__ import annotations

import contextlib
import logging
import os
import queue
import select
import socket
import threading
import time
from typing import Any

import can
from can.interfaces.virtual import VirtualBus

from superb_drivers.drive.bus_load import BusLoadMeter
from superb_drivers.drive.bus_timing import DEFAULT_BITRATE
from superb_drivers.drive.wire import FRAME, connect_unix, pack_frame, unpack_frame

LOG = logging.getLogger(__name__)

def _recv_exact(sock: socket.socket, n: int) -> bytes | None:
    buf = b""
    while len(buf) < n:
        chunk = sock.recv(n - len(buf))
        if not chunk:
            return None
        buf += chunk
    return buf


class UnixSocketBus(can.BusABC):
    """A python-can bus that is a client of a :class:`BusBridge` (``channel`` = socket path)."""

    def __init__(self, channel: str, connect_timeout: float = 5.0, **kwargs: Any) -> None:
        self.channel_info = f"unix bridge {channel}"
        self._sock = connect_unix(channel, socket.SOCK_STREAM, connect_timeout, "bridge")
        self._send_lock = threading.Lock()
        self._rx = b""
        super().__init__(channel=channel, **kwargs)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        try:
            with self._send_lock:
                self._sock.sendall(pack_frame(msg))
        except OSError as exc:
            raise can.CanOperationError(f"bridge send failed: {exc}") from exc

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        while len(self._rx) < FRAME.size:
            ready, _, _ = select.select([self._sock], [], [], timeout)
            if not ready:
                return None, False
            try:
                chunk = self._sock.recv(4096)
            except OSError as exc:
                raise can.CanOperationError(f"bridge receive failed: {exc}") from exc
            if not chunk:
                raise can.CanOperationError("CAN bridge closed the connection")
            self._rx += chunk
        raw, self._rx = self._rx[:FRAME.size], self._rx[FRAME.size:]
        return unpack_frame(raw), False

    def shutdown(self) -> None:
        with contextlib.suppress(OSError):
            self._sock.close()
        super().shutdown()


class BusBridge:
    """Relays frames between a local python-can bus and UNIX-socket clients (see module doc).

    Every frame from a client goes to the local bus and to the other clients; every frame seen on
    the local bus goes to all clients.
    """

    def __init__(self, path: str, local_bus: can.BusABC) -> None:
        self.path = path
        self.bus = local_bus
        with contextlib.suppress(FileNotFoundError):
            os.unlink(path)
        self._server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self._server.bind(path)
        self._server.listen(8)
        self._clients: list[socket.socket] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=self._accept, daemon=True, name="bridge-accept"),
                         threading.Thread(target=self._from_bus, daemon=True, name="bridge-bus")]
        for t in self._threads:
            t.start()

    @property
    def client_count(self) -> int:
        with self._lock:
            return len(self._clients)

    def _accept(self) -> None:
        self._server.settimeout(0.2)
        while not self._stop.is_set():
            try:
                conn, _ = self._server.accept()
            except (TimeoutError, OSError):
                continue
            with self._lock:
                self._clients.append(conn)
            threading.Thread(target=self._from_client, args=(conn,), daemon=True,
                             name="bridge-client").start()

    def _broadcast(self, raw: bytes, skip: socket.socket | None) -> None:
        with self._lock:
            clients = list(self._clients)
        for c in clients:
            if c is skip:
                continue
            try:
                c.sendall(raw)
            except OSError:
                self._drop(c)

    def _drop(self, conn: socket.socket) -> None:
        with self._lock:
            if conn in self._clients:
                self._clients.remove(conn)
        with contextlib.suppress(OSError):
            conn.close()

    def _from_client(self, conn: socket.socket) -> None:
        while not self._stop.is_set():
            try:
                raw = _recv_exact(conn, FRAME.size)
            except OSError:
                raw = None
            if raw is None:
                break
            try:
                self.bus.send(unpack_frame(raw))
            except (can.CanError, ValueError) as exc:
                LOG.warning("bridge: frame not relayed: %s", exc)
            self._broadcast(raw, conn)
        self._drop(conn)

    def _from_bus(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self.bus.recv(0.2)
            except can.CanError:
                continue
            if msg is not None:
                self._broadcast(pack_frame(msg), None)

    def close(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(timeout=1.0)
        with self._lock:
            clients, self._clients = self._clients, []
        for c in clients:
            with contextlib.suppress(OSError):
                c.close()
        with contextlib.suppress(OSError):
            self._server.close()
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.path)


def clone_message(msg: can.Message) -> can.Message:
    """A copy of ``msg`` (own data buffer) without ``copy.deepcopy``'s generic machinery."""
    m = can.Message.__new__(can.Message)
    m.timestamp = msg.timestamp
    m.arbitration_id = msg.arbitration_id
    m.is_extended_id = msg.is_extended_id
    m.is_remote_frame = msg.is_remote_frame
    m.is_error_frame = msg.is_error_frame
    m.channel = msg.channel
    m.dlc = msg.dlc
    m.data = bytearray(msg.data)
    m.is_fd = msg.is_fd
    m.is_rx = msg.is_rx
    m.bitrate_switch = msg.bitrate_switch
    m.error_state_indicator = msg.error_state_indicator
    return m


_RX_OVERRUNS: dict[int, int] = {}  # id(receive queue) -> frames dropped by a full RX FIFO
_RX_DEPTH: dict[int, int] = {}  # id(receive queue) -> its bound (absent: unbounded)
MASTER_RX_DEPTH = 256  # frames: ~0.1 s of the master's receive traffic at 500-1000 Hz SYNC


class CheapCopyVirtualBus(VirtualBus):
    """python-can's virtual bus, sending with :func:`clone_message` instead of ``deepcopy``, and
    with a bounded receive FIFO per receiver like a real CAN controller.

    Same channel registry, same queues, same delivery semantics: it talks to plain virtual buses
    on the same channel. The stock ``send`` deep-copies every frame for every receiver, which at
    ~12 us a frame was a third of the master's SYNC-cycle cost (7 frames per ms on the rig).

    The stock receive queue is unbounded: a receiver that falls behind (a starved thread on a
    loaded machine) then reads frames seconds old, and the drive master published seconds-old
    positions as current. With ``rx_depth`` a receiver holds at most that many frames; when it
    is full the oldest frame is dropped and counted (:attr:`rx_overruns`), as a CAN controller's
    RX FIFO overrun is, so its feedback is never older than the FIFO. The master's bus gets a
    bound; the simulated drives' bus stays unbounded (a real drive never misses a SYNC because
    our host is busy: dropping SYNCs would stall the lock-stepped plant).

    A frame sent with a timestamp (> 0) keeps it as its simulated transmit time: the drive
    master's catch-up mode (``MasterConfig.sync_catch_up``) stamps each SYNC with the time it was
    due. Every other frame (timestamp 0) is stamped with the time it is sent.

    :attr:`load_meter` sees every frame this bus sends and receives (the whole bus for the
    drive master's end: the others' frames all reach it), at ``bitrate`` bit/s.
    """

    def __init__(self, *args: Any, rx_depth: int | None = None,
                 bitrate: float = DEFAULT_BITRATE, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.load_meter = BusLoadMeter(bitrate)
        if rx_depth is not None:
            _RX_DEPTH[id(self.queue)] = int(rx_depth)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        msg, filtered = super()._recv_internal(timeout)
        if msg is not None:
            self.load_meter.on_message_received(msg)
        return msg, filtered

    @property
    def rx_overruns(self) -> int:
        """Frames this bus lost because its receive FIFO was full (since it was opened)."""
        return _RX_OVERRUNS.get(id(self.queue), 0)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._check_if_open()
        timestamp = msg.timestamp if self.preserve_timestamps or msg.timestamp > 0 \
            else time.time()
        all_sent = True
        for bus_queue in self.channel:
            if bus_queue is self.queue and not self.receive_own_messages:
                continue
            depth = _RX_DEPTH.get(id(bus_queue))
            if depth is not None and bus_queue.qsize() >= depth:
                with contextlib.suppress(queue.Empty):
                    bus_queue.get_nowait()
                    _RX_OVERRUNS[id(bus_queue)] = _RX_OVERRUNS.get(id(bus_queue), 0) + 1
            msg_copy = clone_message(msg)
            msg_copy.timestamp = timestamp
            msg_copy.channel = self.channel_id
            msg_copy.is_rx = bus_queue is not self.queue
            try:
                bus_queue.put(msg_copy, block=True, timeout=timeout)
            except queue.Full:
                all_sent = False
        self.load_meter.count_sent(msg)
        if not all_sent:
            raise can.CanOperationError("Could not send message to one or more recipients")


def virtual_bus(channel: str, rx_depth: int | None = None,
                bitrate: float = DEFAULT_BITRATE) -> can.BusABC:
    """python-can's in-process ``virtual`` bus on ``channel`` as :class:`CheapCopyVirtualBus`
    (``rx_depth`` frames of receive FIFO, None: unbounded; frames counted at ``bitrate`` bit/s);
    python-can's own :class:`VirtualBus` if this python-can release lacks what it overrides."""
    bus = CheapCopyVirtualBus(channel=channel, receive_own_messages=False, rx_depth=rx_depth,
                              bitrate=bitrate)
    missing = [a for a in ("channel", "queue", "channel_id", "preserve_timestamps",
                           "receive_own_messages") if not hasattr(bus, a)]
    if missing:  # another python-can release: keep its own send
        bus.shutdown()
        return can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    return bus


#: the python-can interfaces this package registers (setup.py, entry-point group
#: ``can.interface``): ``can.Bus(interface=name, channel=...)`` builds them in any process
PROJECT_INTERFACES = ("unix", "unix-p2p")

#: interfaces whose other end is the project's simulated drives, never a real drive: python-can's
#: in-process ``virtual`` bus (sim_rig) and our links to ``sim_drives`` / ``sim_devices``; every
#: other interface (socketcan, pcan, kvaser, udp_multicast, ...) counts as a real bus, where
#: only an operator confirms a mechanical lock (docs/experiments.md, "The operator's locks")
SIMULATED_INTERFACES = tuple(sorted(("virtual", *PROJECT_INTERFACES)))


def is_simulated_bus(interface: str) -> bool:
    """Whether a bus of ``interface`` leads to simulated drives only."""
    return interface in SIMULATED_INTERFACES


def make_bus(interface: str, channel: str, bitrate: int = 1_000_000,
             rx_depth: int | None = None, connect_timeout: float = 5.0) -> can.BusABC:
    """``can.Bus(interface=interface, channel=channel, bitrate=bitrate)`` with the options of
    the project's buses: ``unix`` (a client of a :class:`BusBridge` at ``channel``) and
    ``unix-p2p`` (the master's end of a point-to-point link, :mod:`.peer_bus`) wait up to
    ``connect_timeout`` s for the other side (``can.CanInitializationError`` after it);
    ``virtual`` is :func:`virtual_bus` (``rx_depth`` bounds its receive FIFO). The buses of
    ``unix-p2p`` and ``virtual`` count their frames at ``bitrate`` (``load_meter``,
    :mod:`.bus_load`); for the others :func:`.bus_load.meter_bus` installs one. Any other
    interface is python-can's (``socketcan``, ``pcan``, ...), with ``bitrate`` only."""
    if interface == "virtual":
        return virtual_bus(channel, rx_depth=rx_depth, bitrate=bitrate)
    options: dict[str, Any] = (
        {"connect_timeout": connect_timeout} if interface in PROJECT_INTERFACES else {})
    return can.Bus(interface=interface, channel=channel, bitrate=bitrate, **options)

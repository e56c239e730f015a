"""The load of a CAN bus per SYNC cycle, measured from the frames one end of it sees.

:class:`BusLoadMeter` is a python-can ``Listener``: it keeps every frame it is given (the time
it was on the bus, its identifier and data) in a bounded FIFO, cheaply (the 1 kHz paths only
append), and computes the modelled load when asked (:func:`.bus_timing.cycle_load`: exact bit
stuffing, arbitration, the busy fraction of each SYNC cycle, exact and worst case).

A node's own frames are not received back on most buses (python-can's ``receive_own_messages``
is off: socketcan, the virtual bus), so a meter that only listened would miss every frame the
master sends (SYNC, RPDOs, its heartbeat). Both directions are counted where the frames pass:

- the project's simulated links count at the link: :class:`.peer_bus.PeerSocketBus` and
  :class:`.bus.CheapCopyVirtualBus` each have a ``load_meter`` that every frame sent or
  received through that end goes to;
- any other python-can bus (socketcan, pcan, ...): :func:`meter_bus` wraps the bus object's
  ``send`` and ``recv`` (what canopen's notifier and python-can's periodic tasks call).

Times: a received frame's timestamp when it is on the host's clock (within 1 s of it), else the
host time it was read; a sent frame's host time at the send. Only classic 11-bit data frames
are timed; error, remote and extended frames are counted in :attr:`BusLoadMeter.skipped`.
"""

from __future__ import annotations

import functools
import time
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any

import can

from superb_drivers.drive.bus_timing import DEFAULT_BITRATE, CycleLoad, cycle_load

FRAMES_KEPT = 1 << 15  # about 6 s of the 1 kHz cycle's frames
Frame = tuple[float, int, bytes]  # (unix time s, 11-bit identifier, data)


class BusLoadMeter(can.Listener):
    """Every frame of one bus as seen from one end; the load per SYNC cycle on request."""

    def __init__(self, bitrate: float = DEFAULT_BITRATE, depth: int = FRAMES_KEPT) -> None:
        """``bitrate``: bit/s of the bus; ``depth``: frames kept (the oldest go first)."""
        self.bitrate = float(bitrate)
        self._frames: deque[Frame] = deque(maxlen=depth)
        self.skipped = 0  # error, remote and extended frames (not timed)

    def on_message_received(self, msg: can.Message) -> None:
        """A frame received from the bus (a notifier's listener). A frame the bus marks as
        this node's own (``is_rx`` false) is left out: it was counted when sent."""
        if msg.is_rx:
            now = time.time()
            t = msg.timestamp
            self._add(msg, t if abs(t - now) < 1.0 else now)

    def count_sent(self, msg: can.Message) -> None:
        """A frame this end has just put on the bus."""
        self._add(msg, time.time())

    def _add(self, msg: can.Message, t: float) -> None:
        if msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id or msg.is_fd:
            self.skipped += 1
            return
        self._frames.append((t, msg.arbitration_id, bytes(msg.data)))

    def frames(self, since: float = 0.0) -> list[Frame]:
        """The frames kept, oldest first; only those at or after ``since`` (unix s)."""
        snapshot = self._frames.copy()  # one C call: the bus threads go on appending
        return [f for f in snapshot if f[0] >= since]

    def clear(self) -> None:
        self._frames.clear()

    def cycle_load(self, period: float | None = None, since: float = 0.0) -> CycleLoad:
        """The modelled load of every complete SYNC cycle among the frames kept (at or after
        ``since``); ``period``: the nominal cycle (s) the mean is taken over, None: the cycles'
        own lengths. Costs about 20 us a frame: not for the cyclic threads."""
        return load_of(self.frames(since), self.bitrate, period)

    def stop(self) -> None:  # can.Listener API
        pass


def load_of(frames: Sequence[Frame], bitrate: float = DEFAULT_BITRATE,
            period: float | None = None) -> CycleLoad:
    """:func:`.bus_timing.cycle_load` of frames a meter kept (see :meth:`BusLoadMeter.frames`)."""
    return cycle_load(frames, bitrate, period)


def meter_bus(bus: can.BusABC, bitrate: float = DEFAULT_BITRATE) -> BusLoadMeter:
    """The meter of ``bus``: its own when it counts at the link (``load_meter``), else a new
    one that sees every frame sent through ``bus.send`` and received through ``bus.recv``
    (installed on this bus object; idempotent)."""
    own = getattr(bus, "load_meter", None)
    if isinstance(own, BusLoadMeter):
        return own
    meter = BusLoadMeter(bitrate)
    send: Callable[..., None] = bus.send
    recv: Callable[..., can.Message | None] = bus.recv

    @functools.wraps(send)
    def metered_send(msg: can.Message, timeout: float | None = None) -> None:
        send(msg, timeout)
        meter.count_sent(msg)

    @functools.wraps(recv)
    def metered_recv(timeout: float | None = None) -> can.Message | None:
        msg = recv(timeout)
        if msg is not None:
            meter.on_message_received(msg)
        return msg

    attrs: dict[str, Any] = {"send": metered_send, "recv": metered_recv, "load_meter": meter}
    for name, value in attrs.items():
        setattr(bus, name, value)
    return meter

"""Classic CAN timing: frame lengths with bit stuffing, arbitration, the bus load per SYNC cycle.

Pure Python and numpy (no python-can, no canopen, no ROS). Covers CAN 2.0A data frames (11-bit
identifier, 0-8 data bytes), the frames of a CANopen bus.

- :func:`frame_bits`: the exact length in bits of one frame on the wire, from its identifier and
  data: the real bit sequence from the start of frame through the CRC-15 is built and stuffed
  (a complementary bit after every five equal bits, stuff bits counting towards the next run),
  then the fixed-form tail is added (CRC delimiter, ACK slot and delimiter, 7 bits end of
  frame) and the 3 bits of intermission before the next frame may start.
- :func:`worst_case_bits`: the most a frame of ``n`` data bytes can take,
  ``8n + 47 + floor((34 + 8n - 1) / 4)`` bits.
- :func:`frame_time`: bits at a bit rate, in seconds.
- :func:`arbitrate`: frames offered at given times go out one after another; an idle bus starts
  a frame at once, and of the frames waiting when the bus becomes free the lowest identifier
  wins.
- :func:`cycle_load`: which fraction of each SYNC cycle (from the start of one SYNC frame,
  COB-ID 0x80, to the start of the next) the bus was busy, as percentiles, and the time
  average, with the exact and the worst-case frame lengths.
"""

from __future__ import annotations

import heapq
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

DEFAULT_BITRATE = 1_000_000  # bit/s, classic CAN at its highest rate
SYNC_COB_ID = 0x080  # CANopen SYNC: the frame that delimits the cycles
CRC15_POLY = 0x4599  # x^15 + x^14 + x^10 + x^8 + x^7 + x^4 + x^3 + 1 (without the x^15 term)
# after the CRC sequence: CRC delimiter 1, ACK slot 1, ACK delimiter 1, end of frame 7,
# intermission 3 (never stuffed)
TAIL_BITS = 1 + 1 + 1 + 7 + 3
STUFF_RUN = 5  # equal bits after which a complementary one is inserted


def _check(can_id: int, n_bytes: int) -> None:
    if not 0 <= can_id <= 0x7FF:
        raise ValueError(f"identifier 0x{can_id:X} is not an 11-bit identifier")
    if not 0 <= n_bytes <= 8:
        raise ValueError(f"{n_bytes} data bytes: a classic CAN frame carries 0 to 8")


def crc15(bits: Sequence[int]) -> int:
    """The CAN CRC-15 of ``bits`` (0/1, most significant first; SOF through the data field)."""
    crc = 0
    for bit in bits:
        feedback = bit ^ (crc >> 14)
        crc = (crc << 1) & 0x7FFF
        if feedback:
            crc ^= CRC15_POLY
    return crc


def unstuffed_bits(can_id: int, data: bytes) -> list[int]:
    """The bits of a data frame from the start of frame through the CRC sequence, before
    stuffing: SOF (0), identifier (11), RTR (0), IDE (0), r0 (0), DLC (4), data (8 per byte),
    CRC (15); 0 is dominant. ValueError for an identifier over 11 bits or over 8 bytes."""
    _check(can_id, len(data))
    bits = [0]
    bits += [(can_id >> k) & 1 for k in range(10, -1, -1)]
    bits += [0, 0, 0]
    bits += [(len(data) >> k) & 1 for k in range(3, -1, -1)]
    for byte in data:
        bits += [(byte >> k) & 1 for k in range(7, -1, -1)]
    crc = crc15(bits)
    bits += [(crc >> k) & 1 for k in range(14, -1, -1)]
    return bits


def stuff(bits: Sequence[int]) -> list[int]:
    """``bits`` as transmitted: after every run of five equal bits (stuff bits included) the
    complementary bit is inserted, also after the last bit when the run ends there."""
    out: list[int] = []
    run, last = 0, -1
    for bit in bits:
        out.append(bit)
        if bit == last:
            run += 1
        else:
            run, last = 1, bit
        if run == STUFF_RUN:
            last = 1 - bit
            out.append(last)
            run = 1
    return out


def frame_bits(can_id: int, data: bytes) -> int:
    """Bits a data frame with this 11-bit identifier and data occupies the bus, stuff bits,
    the fixed-form tail and the 3-bit intermission included. ValueError as
    :func:`unstuffed_bits`."""
    return len(stuff(unstuffed_bits(can_id, data))) + TAIL_BITS


def worst_case_bits(n_bytes: int) -> int:
    """The most bits a data frame of ``n_bytes`` (0-8) can take with the worst stuffing."""
    _check(0, n_bytes)
    stuffed_region = 34 + 8 * n_bytes
    return 8 * n_bytes + 47 + (stuffed_region - 1) // 4


def frame_time(bits: int | float, bitrate: float = DEFAULT_BITRATE) -> float:
    """Seconds ``bits`` take at ``bitrate`` bit/s."""
    if bitrate <= 0:
        raise ValueError(f"bit rate {bitrate} must be positive")
    return bits / bitrate


def arbitrate(offered: Sequence[float], ids: Sequence[int], durations: Sequence[float]
              ) -> tuple[np.ndarray, np.ndarray]:
    """Start and end times (s, same clock as ``offered``) of frames offered for transmission at
    ``offered`` with identifiers ``ids`` that take ``durations`` s each: on an idle bus a frame
    starts when it is offered; when the bus becomes free, the lowest identifier of the frames
    waiting wins (equal identifiers: the first offered). Arrays in the order of the input."""
    n = len(offered)
    if not len(ids) == len(durations) == n:
        raise ValueError("offered, ids and durations differ in length")
    start = np.empty(n)
    end = np.empty(n)
    order = sorted(range(n), key=lambda k: offered[k])
    waiting: list[tuple[int, int, int]] = []
    now = -np.inf
    i = 0
    while i < n or waiting:
        if not waiting:
            now = max(now, float(offered[order[i]]))
        while i < n and offered[order[i]] <= now:
            k = order[i]
            heapq.heappush(waiting, (int(ids[k]), i, k))
            i += 1
        _id, _seq, k = heapq.heappop(waiting)
        start[k] = now
        now += float(durations[k])
        end[k] = now
    return start, end


@dataclass(frozen=True)
class LoadFigures:
    """The busy fraction of the SYNC cycles: ``p50``, ``p99`` and ``max`` over the cycles, each
    cycle's busy time over its own length (SYNC to SYNC: 0..1); ``mean`` the load as a time
    average, all the busy time over the cycles' total length, or over cycles x the nominal
    period when one was given (the bits of a cycle at the nominal rate, whatever the jitter
    of the SYNCs); and how many cycles."""

    p50: float
    p99: float
    max: float
    mean: float
    cycles: int

    def as_dict(self) -> dict[str, float]:
        return {"p50": self.p50, "p99": self.p99, "max": self.max, "mean": self.mean,
                "cycles": self.cycles}


@dataclass(frozen=True)
class CycleLoad:
    """:func:`cycle_load`'s result: with the exact frame lengths and with the worst-case
    stuffing of every frame; ``bitrate`` bit/s, ``period`` the nominal cycle the means are
    taken over (s; None: the cycles' own lengths)."""

    exact: LoadFigures
    worst_case: LoadFigures
    bitrate: float
    period: float | None

    def as_dict(self) -> dict[str, object]:
        return {**self.exact.as_dict(), "worst_case": self.worst_case.as_dict(),
                "bitrate": self.bitrate, "period_s": self.period}


def _busy_before(t: np.ndarray, start: np.ndarray, end: np.ndarray, cum: np.ndarray
                 ) -> np.ndarray:
    """Busy time before each of ``t`` of non-overlapping frames sorted by ``start`` (``cum``:
    cumulative durations, with a leading 0)."""
    j = np.searchsorted(start, t, side="right")  # frames begun by t
    over = np.where(j > 0, np.maximum(0.0, end[np.maximum(j - 1, 0)] - t), 0.0)
    return cum[j] - over


def _figures(start: np.ndarray, end: np.ndarray, bounds: np.ndarray, period: float | None
             ) -> LoadFigures:
    order = np.argsort(start, kind="stable")
    start, end = start[order], end[order]
    cum = np.concatenate(([0.0], np.cumsum(end - start)))
    busy = np.diff(_busy_before(bounds, start, end, cum))
    length = np.diff(bounds)
    if len(busy) == 0:
        return LoadFigures(float("nan"), float("nan"), float("nan"), float("nan"), 0)
    frac = busy / length
    total = length.sum() if period is None else len(busy) * period
    return LoadFigures(float(np.percentile(frac, 50)), float(np.percentile(frac, 99)),
                       float(frac.max()), float(busy.sum() / total), len(frac))


def cycle_load(frames: Sequence[tuple[float, int, bytes]], bitrate: float = DEFAULT_BITRATE,
               period: float | None = None, sync_id: int = SYNC_COB_ID) -> CycleLoad:
    """The busy fraction of every complete SYNC cycle among ``frames`` ((time offered s,
    11-bit identifier, data) each, any order, every frame seen on the bus). The frames go
    through :func:`arbitrate` twice, with their exact lengths and with the worst-case ones; a
    cycle runs from the start of one SYNC frame (``sync_id``) to the start of the next, and its
    busy time is the time inside it the bus carried frames, divided by its length; the mean
    is the time average, with ``period`` (s) over that nominal cycle (:class:`LoadFigures`).
    No two SYNCs: no cycles (NaN figures). ValueError for a frame that is not a classic 11-bit
    data frame."""
    offered = [f[0] for f in frames]
    ids = [f[1] for f in frames]
    exact = [frame_time(frame_bits(f[1], f[2]), bitrate) for f in frames]
    worst = [frame_time(worst_case_bits(len(f[2])), bitrate) for f in frames]
    is_sync = np.array([i == sync_id for i in ids], dtype=bool)
    out = []
    for durations in (exact, worst):
        start, end = arbitrate(offered, ids, durations)
        bounds = np.sort(start[is_sync])
        out.append(_figures(start, end, bounds, period))
    return CycleLoad(out[0], out[1], float(bitrate), period)

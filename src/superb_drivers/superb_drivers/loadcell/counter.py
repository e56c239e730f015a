"""Sample-counter unwrapping and gap detection (numpy, no ROS).

The DAQ counter is 32-bit and wraps (every 4.97 days at 10 kHz). The tracker turns it into a
monotonic 64-bit sample index. A forward jump is a gap: it is counted and reported on the
segment that follows it, never papered over. A backward jump is a stale or duplicated frame and is
dropped (counted); `resync_after` consecutive, mutually contiguous backward frames mean the DAQ
restarted its counter: the tracker re-bases (keeping the index monotonic), reports the missing
samples as estimated by the caller's clock model, and counts a resync.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .frames import COUNTER_MODULUS, DecodedFrames

HALF = COUNTER_MODULUS // 2


@dataclass
class Segment:
    """Contiguous samples: first unwrapped index, samples missing before it, raw counts."""

    first_index: int
    gap_before: int
    raw: np.ndarray  # (K, 3) int32
    status: int  # OR of the frame status bytes
    end_rx_time: float  # host receive time of the frame carrying the last sample
    frame_end_index: np.ndarray  # (F,) unwrapped index one past each frame's last sample
    frame_rx_time: np.ndarray  # (F,) receive time of each frame


@dataclass
class CounterStats:
    gaps: int = 0
    missing_samples: int = 0
    stale_frames: int = 0
    resyncs: int = 0


class CounterTracker:
    """Unwraps the DAQ counter of successive frames and splits them into contiguous segments."""

    def __init__(self, resync_after: int = 5) -> None:
        self.resync_after = resync_after
        self.next_index: int | None = None  # unwrapped index expected next
        self.stats = CounterStats()
        self._backward: list[tuple[int, int, np.ndarray, int, float]] = []
        self._offset = 0  # unwrapped index - DAQ counter (changes only on a resync)

    def _expected_mod(self) -> int:
        assert self.next_index is not None
        return (self.next_index - self._offset) % COUNTER_MODULUS

    def process(
        self, frames: DecodedFrames, predict_index: Callable[[float], int | None] | None = None
    ) -> list[Segment]:
        """Feed frames in arrival order; returns contiguous segments (gap flagged on each)."""
        if len(frames) == 0:
            return []
        if self.next_index is None:
            self.next_index = int(frames.counter[0])
        ctr = frames.counter
        cnt = frames.count
        ends = (ctr + cnt) % COUNTER_MODULUS
        prev = np.empty_like(ctr)
        prev[0] = self._expected_mod()
        prev[1:] = ends[:-1]
        delta = (ctr - prev) % COUNTER_MODULUS
        if np.any(delta >= HALF) or self._backward:
            return self._process_slow(frames, predict_index)
        # fast path: all frames in order (possibly with forward gaps)
        starts = self.next_index + np.cumsum(delta) + np.concatenate(([0], np.cumsum(cnt[:-1])))
        segments: list[Segment] = []
        breaks = np.flatnonzero(delta > 0)
        bounds = [0, *[int(b) for b in breaks if b > 0], len(frames)]
        for a, b in itertools.pairwise(bounds):
            gap = int(delta[a])
            segments.append(self._make_segment(frames, a, b, int(starts[a]), gap))
        self.next_index = int(starts[-1] + cnt[-1])
        return segments

    def _make_segment(self, f: DecodedFrames, a: int, b: int, first: int, gap: int) -> Segment:
        if gap:
            self.stats.gaps += 1
            self.stats.missing_samples += gap
        cnt = f.count[a:b]
        raw = f.raw[a:b]
        if np.all(cnt == raw.shape[1]):
            samples = raw.reshape(-1, raw.shape[2])
        else:
            mask = np.arange(raw.shape[1])[None, :] < cnt[:, None]
            samples = raw[mask]
        ends = first + np.cumsum(cnt)
        return Segment(
            first_index=first,
            gap_before=gap,
            raw=samples,
            status=int(np.bitwise_or.reduce(f.status[a:b])),
            end_rx_time=float(f.rx_time[b - 1]),
            frame_end_index=ends,
            frame_rx_time=f.rx_time[a:b].copy(),
        )

    def _process_slow(
        self, frames: DecodedFrames, predict_index: Callable[[float], int | None] | None
    ) -> list[Segment]:
        """Frame-by-frame path for batches with backward jumps (rare)."""
        segments: list[Segment] = []
        for i in range(len(frames)):
            assert self.next_index is not None
            ctr, cnt = int(frames.counter[i]), int(frames.count[i])
            raw = frames.raw[i, :cnt]
            status, rx = int(frames.status[i]), float(frames.rx_time[i])
            delta = (ctr - self._expected_mod()) % COUNTER_MODULUS
            if delta < HALF:
                self._backward.clear()
                segments.append(self._single(ctr, cnt, raw, status, rx, delta))
                continue
            # backward: stale/duplicate, or the start of a counter restart
            if self._backward:
                pc, pn = self._backward[-1][0], self._backward[-1][1]
                if (pc + pn) % COUNTER_MODULUS != ctr:
                    self.stats.stale_frames += len(self._backward)
                    self._backward.clear()
            self._backward.append((ctr, cnt, raw, status, rx))
            if len(self._backward) >= self.resync_after:
                segments.extend(self._resync(predict_index))
        return segments

    def _single(self, ctr: int, cnt: int, raw: np.ndarray, status: int, rx: float,
                delta: int) -> Segment:
        assert self.next_index is not None
        first = self.next_index + delta
        if delta:
            self.stats.gaps += 1
            self.stats.missing_samples += delta
        self.next_index = first + cnt
        return Segment(first, delta, raw.copy(), status, rx, np.array([first + cnt]),
                       np.array([rx]))

    def _resync(self, predict_index: Callable[[float], int | None] | None) -> list[Segment]:
        """The DAQ restarted its counter: continue the unwrapped index after an estimated gap.

        The gap is the clock model's estimate of the first restarted sample's index minus the
        index we expected, at least 1 (a restart is never reported as contiguous).
        """
        assert self.next_index is not None
        self.stats.resyncs += 1
        pending, self._backward = self._backward, []
        estimate = predict_index(pending[0][4]) if predict_index is not None else None
        first = max(self.next_index + 1, estimate if estimate is not None else 0)
        gap = first - self.next_index
        self._offset = first - pending[0][0]
        self.stats.gaps += 1
        self.stats.missing_samples += gap
        out: list[Segment] = []
        for k, (_ctr, cnt, raw, status, rx) in enumerate(pending):
            out.append(Segment(first, gap if k == 0 else 0, raw.copy(), status, rx,
                               np.array([first + cnt]), np.array([rx])))
            first += cnt
        self.next_index = first
        return out

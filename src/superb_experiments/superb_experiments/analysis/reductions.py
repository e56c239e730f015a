"""Bounded-memory reductions of a stream (numpy and scipy only):

- :class:`BinnedSeries`: per-time-bin reductions (sum, max, min) of a stream, on a grid that
  doubles its bin width when full, so memory is fixed whatever the length of the bag.
- :class:`SegmentedFiltFilt`: a zero-phase low-pass (``scipy.signal.sosfiltfilt``) applied to a
  stream in overlapping segments. Each output segment is filtered with ``overlap`` samples of
  true data on both sides, so it equals a whole-signal ``sosfiltfilt`` up to the filter's impulse
  response tail beyond ``overlap`` samples (below 1e-9 of the input for the defaults).
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
from scipy import signal

__all__ = ["BinnedSeries", "SegmentedFiltFilt"]

_INIT = {"sum": 0.0, "max": -np.inf, "min": np.inf}


class BinnedSeries:
    """Reductions of a time-ordered stream per bin ``[t0 + i dt, t0 + (i + 1) dt)``.

    ``fields`` maps a name to "sum", "max" or "min"; a "count" field (samples per bin) is always
    kept. When a sample falls beyond ``capacity`` bins, pairs of bins are merged (dt doubles).
    """

    def __init__(self, dt: float, fields: dict[str, str], capacity: int = 1 << 18) -> None:
        if dt <= 0 or capacity < 2:
            raise ValueError("BinnedSeries: dt must be > 0 and capacity >= 2")
        self.dt = float(dt)
        self.capacity = int(capacity)
        self.kinds = {"count": "sum", **fields}
        self.data = {k: np.full(self.capacity, _INIT[v]) for k, v in self.kinds.items()}
        self.t0: float | None = None
        self.used = 0  # number of bins touched (highest index + 1)

    def _coarsen(self) -> None:
        for k, kind in self.kinds.items():
            a = self.data[k].reshape(-1, 2)
            if kind == "sum":
                m = a.sum(axis=1)
            elif kind == "max":
                m = a.max(axis=1)
            else:
                m = a.min(axis=1)
            out = np.full(self.capacity, _INIT[kind])
            out[: m.size] = m
            self.data[k] = out
        self.dt *= 2.0
        self.used = (self.used + 1) // 2

    def add(self, t: np.ndarray, values: dict[str, np.ndarray]) -> None:
        """Add samples at times ``t`` (non-decreasing, s) with one array per field."""
        if t.size == 0:
            return
        if self.t0 is None:
            self.t0 = float(t[0])
        rel = t - self.t0
        b = np.floor(rel / self.dt).astype(np.int64)
        while b[-1] >= self.capacity:
            self._coarsen()
            b = np.floor(rel / self.dt).astype(np.int64)
        b = np.maximum(b, 0)
        starts = np.flatnonzero(np.concatenate(([True], b[1:] != b[:-1])))
        ub = b[starts]
        self.data["count"][ub] += np.diff(np.append(starts, b.size))
        for k, v in values.items():
            kind = self.kinds[k]
            arr = self.data[k]
            if kind == "sum":
                arr[ub] += np.add.reduceat(v, starts)
            elif kind == "max":
                arr[ub] = np.maximum(arr[ub], np.maximum.reduceat(v, starts))
            else:
                arr[ub] = np.minimum(arr[ub], np.minimum.reduceat(v, starts))
        self.used = max(self.used, int(ub[-1]) + 1)

    def times(self) -> np.ndarray:
        """Bin start times of the used bins (s)."""
        t0 = 0.0 if self.t0 is None else self.t0
        return t0 + self.dt * np.arange(self.used)

    def get(self, name: str) -> np.ndarray:
        return self.data[name][: self.used]

    def nbytes(self) -> int:
        return sum(a.nbytes for a in self.data.values())


class SegmentedFiltFilt:
    """Zero-phase Butterworth low-pass of a multi-channel stream, segment by segment.

    ``push(t, x)`` takes a chunk (t (n,), x (n, c)) and yields filtered chunks (t, y) of the data
    up to ``overlap`` samples back; ``finish()`` yields the rest. Memory: at most one pending
    chunk plus ``2 * overlap`` samples.
    """

    def __init__(self, cutoff_hz: float, fs: float, order: int = 4, overlap: int = 4096) -> None:
        if not 0 < cutoff_hz < fs / 2:
            raise ValueError(f"low-pass cutoff {cutoff_hz} Hz must be in (0, {fs / 2}) Hz")
        self.sos = signal.butter(order, cutoff_hz, fs=fs, output="sos")
        self.overlap = int(overlap)
        self._prev_tail: np.ndarray | None = None  # raw samples before the pending chunk
        self._pending: tuple[np.ndarray, np.ndarray] | None = None

    def _filter(self, before: np.ndarray | None, x: np.ndarray,
                after: np.ndarray | None) -> np.ndarray:
        parts = [p for p in (before, x, after) if p is not None and p.size]
        full = np.concatenate(parts, axis=0)
        padlen = min(3 * (2 * self.sos.shape[0] + 1), full.shape[0] - 1)
        y = signal.sosfiltfilt(self.sos, full, axis=0, padlen=max(padlen, 0))
        lo = 0 if before is None else before.shape[0]
        return y[lo: lo + x.shape[0]]

    def push(self, t: np.ndarray, x: np.ndarray) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        if self._pending is not None:
            pt, px = self._pending
            after = x[: self.overlap]
            if after.shape[0] < self.overlap:
                # a short chunk: merge into the pending one and wait for more data
                self._pending = (np.concatenate((pt, t)), np.concatenate((px, x)))
                return
            yield pt, self._filter(self._prev_tail, px, after)
            tail = px[-self.overlap:]
            if self._prev_tail is not None and tail.shape[0] < self.overlap:
                tail = np.concatenate((self._prev_tail, tail))[-self.overlap:]
            self._prev_tail = tail
        self._pending = (t, x)

    def finish(self) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        if self._pending is not None:
            pt, px = self._pending
            self._pending = None
            yield pt, self._filter(self._prev_tail, px, None)

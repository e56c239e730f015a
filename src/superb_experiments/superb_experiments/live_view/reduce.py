"""The load cells reduced for display: min, max and mean of Fx, Fy, Mz per display interval.

A live plot cannot draw 10 kHz, and a plain decimation (or the mean of ``loadcell/wrench``)
hides the peaks of an impact or a saturation. :class:`WrenchReducer` cuts the sample stream into
windows of ``1 / rate`` s aligned on the samples' own times (``stamp + i / sample_rate``, so the
windows do not depend on how the DAQ cut its blocks) and gives, for each window once it is
complete, the number of samples and the componentwise minimum, maximum and mean. Numpy only:
the live view node feeds it the decoded blocks (superb_msgs/LoadCellBlock) and publishes the
spans.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: the components of a span, in this order
COMPONENTS = ("fx", "fy", "mz")


@dataclass(frozen=True)
class WrenchSpan:
    """One display window: ``start_ns`` its start (a multiple of the window length, ROS time),
    ``count`` samples in it, ``minimum`` / ``maximum`` / ``mean``: [Fx, Fy, Mz] (N, N, N m)."""

    start_ns: int
    count: int
    minimum: NDArray[np.float64]
    maximum: NDArray[np.float64]
    mean: NDArray[np.float64]


class WrenchReducer:
    """Windows of ``1 / rate`` s over the samples of consecutive blocks (see the module).

    A window is handed out by the first :meth:`add` that brings a sample at or after its end;
    samples dated before the open window (a clock step back, a restart of the DAQ) close it and
    start again from them, they are never merged into a window already handed out.
    """

    def __init__(self, rate: float) -> None:
        if not (np.isfinite(rate) and rate > 0):
            raise ValueError(f"display rate must be a positive number of Hz, not {rate!r}")
        self.period_ns = max(1, round(1e9 / rate))
        self._window: int | None = None  # index of the open window (start = index * period)
        self._count = 0
        self._sum = np.zeros(3)
        self._min = np.full(3, np.inf)
        self._max = np.full(3, -np.inf)

    def add(self, stamp_ns: int, sample_rate: float, fx: ArrayLike, fy: ArrayLike,
            mz: ArrayLike) -> list[WrenchSpan]:
        """Add one block (its first sample at ``stamp_ns``, ``sample_rate`` Hz, the three
        per-sample arrays of equal length); the windows it completed, oldest first."""
        values = np.column_stack([np.asarray(fx, dtype=np.float64),
                                  np.asarray(fy, dtype=np.float64),
                                  np.asarray(mz, dtype=np.float64)])
        n = values.shape[0]
        if n == 0:
            return []
        if not (np.isfinite(sample_rate) and sample_rate > 0):
            raise ValueError(f"sample_rate must be positive, not {sample_rate!r}")
        times = stamp_ns + np.round(np.arange(n) * (1e9 / sample_rate)).astype(np.int64)
        windows = times // self.period_ns
        cuts = np.flatnonzero(np.diff(windows)) + 1
        out: list[WrenchSpan] = []
        for lo, hi in zip(np.r_[0, cuts], np.r_[cuts, n], strict=True):
            window = int(windows[lo])
            if self._window is not None and window != self._window:
                out.append(self._close())
            if self._window is None:
                self._window = window
            part = values[lo:hi]
            self._count += hi - lo
            self._sum += part.sum(axis=0)
            np.minimum(self._min, part.min(axis=0), out=self._min)
            np.maximum(self._max, part.max(axis=0), out=self._max)
        return out

    def _close(self) -> WrenchSpan:
        assert self._window is not None
        span = WrenchSpan(self._window * self.period_ns, self._count, self._min.copy(),
                          self._max.copy(), self._sum / self._count)
        self._window = None
        self._count = 0
        self._sum[:] = 0.0
        self._min[:] = np.inf
        self._max[:] = -np.inf
        return span

    def flush(self) -> list[WrenchSpan]:
        """The open window, incomplete, if it holds samples (the stream stopped)."""
        return [self._close()] if self._window is not None and self._count else []

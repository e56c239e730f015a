"""The load cells reduced for display: min, max and mean of Fx, Fy, Mz per display window.

A live plot cannot draw 10 kHz, and a plain decimation (or the mean of ``loadcell/wrench``)
hides the peaks of an impact or a saturation. :class:`WrenchReducer` cuts the sample stream into
windows of ``round(sample_rate / rate)`` samples aligned on the DAQ's own sample counter
(``first_sample_index``: window k holds the samples k*L .. k*L + L - 1), so the windows depend
neither on how the DAQ cut its blocks nor on the jitter of the blocks' ROS stamps, and gives,
for each window once it is complete, the ROS time of its first sample, the number of samples
and the componentwise minimum, maximum and mean. Numpy only: the live view node feeds it the
decoded blocks (superb_msgs/LoadCellBlock) and publishes the spans.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: the components of a span, in this order
COMPONENTS = ("fx", "fy", "mz")


@dataclass(frozen=True)
class WrenchSpan:
    """One display window: ``stamp_ns`` the ROS time of its first sample received,
    ``first_index`` that sample's DAQ index, ``count`` samples in it (the window length unless
    samples were missing), ``minimum`` / ``maximum`` / ``mean``: [Fx, Fy, Mz] (N, N, N m)."""

    stamp_ns: int
    first_index: int
    count: int
    minimum: NDArray[np.float64]
    maximum: NDArray[np.float64]
    mean: NDArray[np.float64]


class WrenchReducer:
    """Windows of about ``1 / rate`` s over the samples of consecutive blocks (see the module).

    A window is handed out by the first :meth:`add` that brings a sample of a later window.
    Samples of an earlier window (the DAQ's counter restarted) close the open window and start
    again from them: they are never merged into a window already handed out. A change of the
    sample rate (hence of the window length) closes the open window too.
    """

    def __init__(self, rate: float) -> None:
        if not (np.isfinite(rate) and rate > 0):
            raise ValueError(f"display rate must be a positive number of Hz, not {rate!r}")
        self.rate = float(rate)
        self._length = 0  # samples per window at the current sample rate
        self._window: int | None = None  # index of the open window
        self._stamp = 0
        self._first = 0
        self._count = 0
        self._sum = np.zeros(3)
        self._min = np.full(3, np.inf)
        self._max = np.full(3, -np.inf)

    def window_length(self, sample_rate: float) -> int:
        """Samples per window at ``sample_rate`` Hz (at least 1)."""
        return max(1, round(sample_rate / self.rate))

    def add(self, first_index: int, stamp_ns: int, sample_rate: float, fx: ArrayLike,
            fy: ArrayLike, mz: ArrayLike) -> list[WrenchSpan]:
        """Add one block: its first sample's DAQ index and ROS time, ``sample_rate`` Hz and the
        three per-sample arrays of equal length; the windows it completed, oldest first."""
        values = np.array((fx, fy, mz), dtype=np.float64)  # (3, n): one row per component
        n = values.shape[1]
        if n == 0:
            return []
        if not (np.isfinite(sample_rate) and sample_rate > 0):
            raise ValueError(f"sample_rate must be positive, not {sample_rate!r}")
        out: list[WrenchSpan] = []
        length = self.window_length(sample_rate)
        if length != self._length and self._window is not None:
            out.append(self._close())
        self._length = length
        first_window = first_index // length
        last_window = (first_index + n - 1) // length
        # the block's pieces, one per window it touches (most blocks: one piece)
        starts = [0] + [w * length - first_index for w in range(first_window + 1,
                                                                last_window + 1)]
        for k, lo in enumerate(starts):
            hi = starts[k + 1] if k + 1 < len(starts) else n
            window = first_window + k
            if self._window is not None and window != self._window:
                out.append(self._close())
            if self._window is None:
                self._window = window
                self._first = first_index + lo
                self._stamp = stamp_ns + round(lo * 1e9 / sample_rate)
            part = values[:, lo:hi]
            self._count += hi - lo
            self._sum += part.sum(axis=1)
            np.minimum(self._min, part.min(axis=1), out=self._min)
            np.maximum(self._max, part.max(axis=1), out=self._max)
        return out

    def _close(self) -> WrenchSpan:
        span = WrenchSpan(self._stamp, self._first, self._count, self._min.copy(),
                          self._max.copy(), self._sum / self._count)
        self._window = None
        self._count = 0
        self._sum[:] = 0.0
        self._min[:] = np.inf
        self._max[:] = -np.inf
        return span

    def flush(self) -> list[WrenchSpan]:
        """The open window, incomplete, if it holds samples (the stream stopped)."""
        return [self._close()] if self._window is not None else []

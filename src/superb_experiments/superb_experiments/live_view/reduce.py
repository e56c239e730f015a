"""The load cells reduced for display: min, max and mean of Fx, Fy, Mz per display window.

A live plot cannot draw 10 kHz, and a plain decimation (or the mean of ``loadcell/wrench``)
hides the peaks of an impact or a saturation. :class:`WrenchReducer` cuts the sample stream into
windows of ``round(sample_rate / rate)`` samples aligned on the DAQ's own sample counter
(``first_sample_index``: window k holds the samples k*L .. k*L + L - 1), so the windows depend
neither on how the DAQ cut its blocks nor on the jitter of the blocks' ROS stamps, and gives,
for each window once it is complete, the ROS time of its first sample, the number of samples,
the componentwise minimum, maximum and mean, and whether every sample of it was tared. Numpy
only: the live view node feeds it the blocks' samples (:func:`.cdr.read_block`) and publishes
the spans.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: the components of a span, in this order
COMPONENTS = ("fx", "fy", "mz")


@dataclass(frozen=True)
class WrenchSpan:
    """One display window: ``stamp_ns`` the ROS time of its first sample received,
    ``first_index`` that sample's DAQ index, ``count`` samples in it (the window length unless
    samples were missing), ``minimum`` / ``maximum`` / ``mean``: [Fx, Fy, Mz] (N, N, N m);
    ``tared``: every sample of it came from a tared block (a window holding the moment of a tare
    is not)."""

    stamp_ns: int
    first_index: int
    count: int
    minimum: NDArray[np.float64]
    maximum: NDArray[np.float64]
    mean: NDArray[np.float64]
    tared: bool


class WrenchReducer:
    """Windows of about ``1 / rate`` s over the samples of consecutive blocks (see the module).

    A window is handed out by the first :meth:`add` that brings a sample of a later window.
    Samples of an earlier window (the DAQ's counter restarted) close the open window and start
    again from them: they are never merged into a window already handed out. A change of the
    sample rate (hence of the window length) closes the open window too.

    Cost: a block only adds views of its samples to the open window; the minimum, maximum and
    mean are computed once per window, when it closes (a few numpy calls per window, not per
    block: the live view's reduction runs at 100 blocks/s).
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
        self._tared = True
        self._pieces: list[NDArray[Any]] = []  # (3, k) views of the open window's samples

    def window_length(self, sample_rate: float) -> int:
        """Samples per window at ``sample_rate`` Hz (at least 1)."""
        return max(1, round(sample_rate / self.rate))

    def add(self, first_index: int, stamp_ns: int, sample_rate: float, values: ArrayLike,
            tared: bool = False) -> list[WrenchSpan]:
        """Add one block: its first sample's DAQ index and ROS time, ``sample_rate`` Hz, its
        samples ``values`` = [Fx, Fy, Mz] x n (3, n) and whether they are tared; the windows it
        completed, oldest first. ``values`` is kept (not copied) until its windows close: do
        not modify it meanwhile."""
        block = np.asarray(values)
        if block.ndim != 2 or block.shape[0] != 3:
            raise ValueError(f"values must be [Fx, Fy, Mz] x samples (3, n), not {block.shape}")
        n = block.shape[1]
        if n == 0:
            return []
        if not (np.isfinite(sample_rate) and sample_rate > 0):
            raise ValueError(f"sample_rate must be positive, not {sample_rate!r}")
        out: list[WrenchSpan] = []
        length = self.window_length(sample_rate)
        if length != self._length and self._window is not None:
            out.append(self._close())
        self._length = length
        lo = 0
        while lo < n:  # the block's pieces, one per window it touches (most blocks: one)
            index = first_index + lo
            window = index // length
            hi = min(n, lo + (window + 1) * length - index)
            if self._window is not None and window != self._window:
                out.append(self._close())
            if self._window is None:
                self._window = window
                self._first = index
                self._stamp = stamp_ns + round(lo * 1e9 / sample_rate)
            self._pieces.append(block[:, lo:hi])
            self._count += hi - lo
            self._tared = self._tared and bool(tared)
            lo = hi
        return out

    def _close(self) -> WrenchSpan:
        samples = np.concatenate(self._pieces, axis=1, dtype=np.float64)
        # (the ufuncs' own reductions: the ndarray methods add a Python layer per call)
        span = WrenchSpan(self._stamp, self._first, self._count,
                          np.minimum.reduce(samples, axis=1), np.maximum.reduce(samples, axis=1),
                          np.add.reduce(samples, axis=1) / self._count, self._tared)
        self._window = None
        self._count = 0
        self._tared = True
        self._pieces = []
        return span

    def flush(self) -> list[WrenchSpan]:
        """The open window, incomplete, if it holds samples (the stream stopped)."""
        return [self._close()] if self._window is not None else []

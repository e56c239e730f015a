"""The recorded streams of a run in bounded memory (numpy only, no ROS).

- :class:`~.reductions.BinnedSeries` and :class:`~.reductions.SegmentedFiltFilt` (per-time-bin
  reductions on a grid of fixed memory, a zero-phase low-pass in overlapping segments): the
  reductions the streams use, importable from here too.
- :class:`LoadCellStream`: ``loadcell/blocks`` checked block by block (counts, rates, order,
  gaps, saturation), copied into a segment buffer and reduced segment by segment (vectorized):
  tare, |F| = hypot(Fx, Fy), |Mz|, per-1 ms-bin sums and maxima in a :class:`BinnedSeries`, and
  optionally the low-passed maxima. Nothing per sample is kept beyond the bins.
- :class:`JointStream`: ``joint_states`` (250 Hz) or ``drive/setpoints`` (1 kHz, batched) kept
  whole as float64 arrays (40x and 10x fewer values than the load cells).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from superb_experiments.analysis.bagsource import BagError
from superb_experiments.analysis.options import AnalysisOptions
from superb_experiments.analysis.reductions import BinnedSeries, SegmentedFiltFilt

JOINT_NAMES = ("actuator_1", "actuator_2")
#: Relative variation of ``LoadCellBlock.sample_rate`` accepted within one run: the load-cell node
#: publishes its drift-corrected estimate of the DAQ rate (tens of ppm); more is an inconsistency.
RATE_TOLERANCE = 1e-3
__all__ = ["JOINT_NAMES", "RATE_TOLERANCE", "BinnedSeries", "JointStream", "LoadCellStream",
           "SegmentedFiltFilt"]


class LoadCellStream:
    """Per-block checks and copying; per-segment vectorized reduction."""

    def __init__(self, bag: Path, opts: AnalysisOptions) -> None:
        self.bag = bag
        self.opts = opts
        self._fx: list[Any] = []
        self._fy: list[Any] = []
        self._mz: list[Any] = []
        self._sat: list[Any] = []
        self.pos = 0  # samples pending in the lists above
        self.block_counts: list[int] = []
        self.block_stamps: list[int] = []  # ns since t0
        self.t0_ns: int | None = None
        self.fs: float | None = None    # the first block's rate: reference for the checks
        self.rates: list[float] = []     # per block (median = the reported rate)
        self._block_rates: list[float] = []  # of the blocks pending in the segment
        self.next_index: int | None = None
        self.samples = 0
        self.blocks = 0
        self.lost = 0
        self.gaps = 0
        self.unflagged = 0
        self.sat_samples = 0
        self.sat_bits = 0
        self.first_t = 0.0
        self.last_t = 0.0
        self.tare: np.ndarray | None = None
        self._tare_buf: list[tuple[np.ndarray, np.ndarray]] = []
        self._tare_n = 0
        fields = {"sfx": "sum", "sfy": "sum", "smz": "sum", "fmax": "max", "mmax": "max",
                  "f2": "sum", "m2": "sum"}
        if opts.lowpass_hz > 0:
            fields.update(ffmax="max", fmmax="max")
        self.bins = BinnedSeries(opts.bin_s, fields)
        self.lp: SegmentedFiltFilt | None = None
        self._lp_bins_t: list[np.ndarray] = []

    def add(self, msg: Any) -> None:
        n = int(msg.sample_count)
        fx, fy, mz, sat = msg.fx, msg.fy, msg.mz, msg.saturation
        if not (len(fx) == len(fy) == len(mz) == n) or len(sat) not in (0, n):
            raise BagError(f"{self.bag}: LoadCellBlock #{self.blocks} (first sample "
                           f"{msg.first_sample_index}) has sample_count {n} but fx/fy/mz/"
                           f"saturation hold {len(fx)}/{len(fy)}/{len(mz)}/{len(sat)} entries")
        fs = float(msg.sample_rate)
        if not (fs > 0 and math.isfinite(fs)):
            raise BagError(f"{self.bag}: LoadCellBlock #{self.blocks} sample_rate {fs} is not "
                           "a positive number")
        if self.fs is None:
            self.fs = fs
        elif abs(fs - self.fs) > RATE_TOLERANCE * self.fs:
            raise BagError(f"{self.bag}: LoadCellBlock #{self.blocks} sample_rate {fs} Hz differs "
                           f"from the run's {self.fs} Hz by more than {RATE_TOLERANCE:.1%}: "
                           "inconsistent blocks within one run")
        self.rates.append(fs)
        first = int(msg.first_sample_index)
        stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if self.t0_ns is None:
            self.t0_ns = stamp_ns
        elif first < self.next_index:  # type: ignore[operator]
            raise BagError(f"{self.bag}: LoadCellBlock #{self.blocks} starts at sample {first}, "
                           f"before the end of the previous block ({self.next_index}): "
                           "duplicated or reordered blocks")
        else:
            jump = first - self.next_index  # type: ignore[operator]
            flagged = int(msg.gap_before)
            lost = max(jump, flagged)
            if lost:
                self.gaps += 1
                self.lost += lost
                if flagged < jump:
                    self.unflagged += 1
        self.next_index = first + n
        self.blocks += 1
        if n == 0:
            return
        # keep references only; one concatenate per segment (bounded: ``segment`` samples)
        self._fx.append(fx)
        self._fy.append(fy)
        self._mz.append(mz)
        self._sat.append(sat if len(sat) else np.zeros(n, np.uint8))
        self._block_rates.append(fs)
        self.block_counts.append(n)
        self.block_stamps.append(stamp_ns - self.t0_ns)
        self.pos += n
        self.samples += n
        if self.pos >= self.opts.segment:
            self._flush()

    def _flush(self) -> None:
        n = self.pos
        if n == 0:
            return
        counts = np.asarray(self.block_counts)
        starts = np.cumsum(counts) - counts
        # sample i of a block at stamp + i / (that block's rate)
        t = np.repeat(np.asarray(self.block_stamps, dtype=np.float64) * 1e-9, counts) \
            + (np.arange(n) - np.repeat(starts, counts)) \
            / np.repeat(np.asarray(self._block_rates), counts)
        x = np.empty((n, 3))
        x[:, 0] = np.concatenate(self._fx)
        x[:, 1] = np.concatenate(self._fy)
        x[:, 2] = np.concatenate(self._mz)
        sat = np.concatenate(self._sat)
        for lst in (self._fx, self._fy, self._mz, self._sat, self.block_counts,
                    self.block_stamps, self._block_rates):
            lst.clear()
        self.pos = 0
        nz = np.count_nonzero(sat)
        if nz:
            self.sat_samples += int(nz)
            self.sat_bits |= int(np.bitwise_or.reduce(sat[sat != 0]))
        if self.samples == n:
            self.first_t = float(t[0])
        self.last_t = float(t[-1])
        self._tared(t, x)

    @property
    def rate(self) -> float:
        """The run's sample rate, Hz (that of its first block)."""
        if self.fs is None:
            raise BagError(f"{self.bag}: no load-cell block read yet")
        return self.fs

    @property
    def origin_ns(self) -> int:
        """The stamp of the first block, ns: the origin of the run's time axis."""
        if self.t0_ns is None:
            raise BagError(f"{self.bag}: no load-cell block read yet")
        return self.t0_ns

    def _tared(self, t: np.ndarray, x: np.ndarray) -> None:
        """Hold samples until the tare window is complete, then reduce everything after it."""
        if self.tare is None:
            need = max(1, round(self.opts.tare_s * self.rate)) if self.opts.tare_s > 0 else 0
            if need == 0:
                self.tare = np.zeros(3)
            else:
                self._tare_buf.append((t, x))
                self._tare_n += t.size
                if self._tare_n < need:
                    return
                t = np.concatenate([a for a, _ in self._tare_buf])
                x = np.concatenate([b for _, b in self._tare_buf])
                self._tare_buf.clear()
                self.tare = x[:need].mean(axis=0)
        x = x - self.tare
        self._reduce(t, x)
        if self.opts.lowpass_hz > 0:
            if self.lp is None:
                self.lp = SegmentedFiltFilt(self.opts.lowpass_hz, self.rate,
                                            order=self.opts.lowpass_order)
            for tt, y in self.lp.push(t, x):
                self._reduce_filtered(tt, y)

    def _reduce(self, t: np.ndarray, x: np.ndarray) -> None:
        f = np.hypot(x[:, 0], x[:, 1])
        m = np.abs(x[:, 2])
        self.bins.add(t, {"sfx": x[:, 0], "sfy": x[:, 1], "smz": x[:, 2], "fmax": f,
                          "mmax": m, "f2": f * f, "m2": m * m})

    def _reduce_filtered(self, t: np.ndarray, y: np.ndarray) -> None:
        # the bins already count these samples: add only the filtered maxima
        b = self.bins
        rel = t - b.t0
        idx = np.floor(rel / b.dt).astype(np.int64)
        idx = np.clip(idx, 0, b.capacity - 1)
        starts = np.flatnonzero(np.concatenate(([True], idx[1:] != idx[:-1])))
        ub = idx[starts]
        for k, v in (("ffmax", np.hypot(y[:, 0], y[:, 1])), ("fmmax", np.abs(y[:, 2]))):
            arr = b.data[k]
            arr[ub] = np.maximum(arr[ub], np.maximum.reduceat(v, starts))

    def finish(self) -> None:
        self._flush()
        if self.tare is None and self._tare_buf:
            # recording shorter than the tare window: tare on what there is
            t = np.concatenate([a for a, _ in self._tare_buf])
            x = np.concatenate([b for _, b in self._tare_buf])
            self._tare_buf.clear()
            self.tare = x.mean(axis=0)
            self._reduce(t, x - self.tare)
            if self.opts.lowpass_hz > 0:
                self.lp = SegmentedFiltFilt(self.opts.lowpass_hz, self.rate,
                                            order=self.opts.lowpass_order)
                list(self.lp.push(t, x - self.tare))
        if self.lp is not None:
            for tt, y in self.lp.finish():
                self._reduce_filtered(tt, y)


class JointStream:
    """joint_states or drive/setpoints (batched) as float64 arrays (t, q (n,2), qd, effort).

    Rows go into a growable (n, 7) buffer [t, q1, q2, qd1, qd2, tau1, tau2]; the common case
    (names in order actuator_1, actuator_2, one cycle per message) is a single row assignment.
    """

    def __init__(self, bag: Path, topic: str, rate: float | None = None) -> None:
        self.bag = bag
        self.topic = topic
        self.rate = rate or 1000.0
        self.buf = np.empty((4096, 7))
        self.n = 0
        self._names: list[str] | None = None
        self._idx: np.ndarray | None = None  # reorder of the names, None: already in order
        self._pend: list[tuple[int, int, int]] = []
        self._pend_p: list[Any] = []
        self._pend_v: list[Any] = []
        self._pend_e: list[Any] = []

    def _index(self, names: list[str]) -> None:
        try:
            idx = np.array([names.index(j) for j in JOINT_NAMES])
        except ValueError as err:
            raise BagError(f"{self.bag}: {self.topic} message without joint names "
                           f"{JOINT_NAMES} (has {names})") from err
        self._names = list(names)
        self._idx = None if (len(names) == 2 and idx.tolist() == [0, 1]) else idx

    def add(self, msg: Any, t0_ns: int) -> None:
        names = msg.name
        pos = msg.position
        if names == self._names and self._idx is None and len(pos) % 2 == 0 and len(pos):
            # fast path: keep references, convert up to 1024 messages at once (bounded)
            st = msg.header.stamp
            self._pend.append((st.sec, st.nanosec, len(pos) // 2))
            self._pend_p.append(pos)
            self._pend_v.append(msg.velocity)
            self._pend_e.append(msg.effort)
            if len(self._pend) >= 1024:
                self._flush(t0_ns)
            return
        self._flush(t0_ns)
        if names != self._names:
            self._index(names)
            if self._idx is None and len(pos) % 2 == 0 and len(pos):
                self.add(msg, t0_ns)
                return
        self._add_slow(msg, t0_ns)

    def _grow(self, rows: int) -> None:
        if self.n + rows > self.buf.shape[0]:
            self.buf = np.concatenate((self.buf, np.empty((max(rows, self.buf.shape[0]), 7))))

    def _flush(self, t0_ns: int) -> None:
        if not self._pend:
            return
        st = np.array(self._pend, dtype=np.int64)
        cycles = st[:, 2]
        m = int(cycles.sum())
        self._grow(m)
        rows = self.buf[self.n: self.n + m]
        stamp = ((st[:, 0] * 1_000_000_000 + st[:, 1]) - t0_ns) * 1e-9
        if m == len(self._pend):
            rows[:, 0] = stamp
        else:  # batched cycles, 1 / rate apart from the message stamp
            first = np.cumsum(cycles) - cycles
            rows[:, 0] = np.repeat(stamp, cycles) + (np.arange(m) - np.repeat(first, cycles)) \
                / self.rate
        rows[:, 1:3] = np.concatenate(self._pend_p).reshape(m, 2)
        for col, lst in ((3, self._pend_v), (5, self._pend_e)):
            flat = np.concatenate(lst) if lst else np.zeros(0)
            if flat.size == 2 * m:
                rows[:, col: col + 2] = flat.reshape(m, 2)
            else:  # some messages without velocity/effort
                r = 0
                for c, v in zip(cycles, lst, strict=True):
                    rows[r: r + c, col: col + 2] = np.asarray(v).reshape(c, 2) \
                        if len(v) == 2 * c else np.nan
                    r += c
        self.n += m
        self._pend.clear()
        self._pend_p.clear()
        self._pend_v.clear()
        self._pend_e.clear()

    def _add_slow(self, msg: Any, t0_ns: int) -> None:
        names = msg.name
        stamp = (msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec - t0_ns) * 1e-9
        pos, vel, eff = msg.position, msg.velocity, msg.effort
        nj = len(names)
        cycles = len(pos) // nj if nj else 0
        if cycles == 0 or len(pos) != cycles * nj:
            raise BagError(f"{self.bag}: {self.topic} message with {nj} names and {len(pos)} "
                           "positions")
        self._grow(cycles)
        idx = self._idx if self._idx is not None else np.arange(2)
        rows = self.buf[self.n: self.n + cycles]
        rows[:, 0] = stamp + np.arange(cycles) / self.rate
        rows[:, 1:3] = np.asarray(pos).reshape(cycles, nj)[:, idx]
        rows[:, 3:5] = np.asarray(vel).reshape(cycles, nj)[:, idx] if len(vel) == len(pos) \
            else np.nan
        rows[:, 5:7] = np.asarray(eff).reshape(cycles, nj)[:, idx] if len(eff) == len(pos) \
            else np.nan
        self.n += cycles

    def arrays(self, t0_ns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        self._flush(t0_ns)
        b = self.buf[: self.n]
        order = np.argsort(b[:, 0], kind="stable")
        b = b[order]
        return b[:, 0], b[:, 1:3], b[:, 3:5], b[:, 5:7]

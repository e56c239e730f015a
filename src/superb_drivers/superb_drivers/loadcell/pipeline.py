"""Frames -> calibrated, time-stamped blocks: the ROS-free core of loadcell_node.

Order per batch of frames: validate + decode (frames.py), unwrap the counter and split at gaps
(counter.py), feed the clock model (clock.py), assemble blocks of `block_size` samples (a gap
closes the current block early so that `gap_before` of the next block is exact), then calibrate,
flag saturation, tare and map to Fx/Fy/Mz per block.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from .calibration import Calibration
from .clock import ClockMapper
from .counter import CounterTracker, Segment
from .frames import STATUS_ADC_OVERRANGE, STATUS_CLOCK_UNLOCKED, STATUS_DAQ_OVERRUN, FrameBatch
from .tare import TareEstimator


@dataclass
class Block:
    """One block of consecutive samples, ready to publish."""

    first_index: int
    gap_before: int
    stamp: float  # host time (s, epoch) of the first sample
    raw: np.ndarray  # (n, 3) int32
    cell_forces: np.ndarray  # (n, 3) float32, after tare
    wrench: np.ndarray  # (n, 3) float32 columns fx, fy, mz
    saturation: np.ndarray  # (n,) uint8
    tared: bool

    @property
    def sample_count(self) -> int:
        return int(self.raw.shape[0])


@dataclass
class PipelineStats:
    frames: int = 0
    samples: int = 0
    blocks: int = 0
    saturated_samples: int = 0
    rejected: Counter[str] = field(default_factory=Counter)
    foreign_frames: int = 0
    status_flags: Counter[str] = field(default_factory=Counter)  # frames per DAQ status flag


class LoadCellPipeline:
    """Stateful frames -> blocks processor (one per DAQ stream)."""

    def __init__(self, calibration: Calibration, block_size: int = 100,
                 sample_rate: float | None = None, tare_history_s: float = 5.0,
                 tare_max_std_n: float = 0.3, tare_max_ptp_n: float = 2.5) -> None:
        if block_size < 1:
            raise ValueError("block_size must be >= 1")
        self.calibration = calibration
        self.block_size = block_size
        self.sample_rate = float(sample_rate or calibration.sample_rate)
        self.counter = CounterTracker()
        self.clock = ClockMapper(self.sample_rate)
        self.tare = TareEstimator(self.sample_rate, tare_history_s, tare_max_std_n, tare_max_ptp_n)
        self.stats = PipelineStats()
        self._pending: list[np.ndarray] = []
        self._pending_n = 0
        self._pending_first: int | None = None
        self._pending_gap = 0
        self._wrench_t = calibration.wrench_matrix.T.astype(np.float64)

    def process(self, batch: FrameBatch) -> list[Block]:
        """Feed one batch of frames; returns the completed blocks (possibly none)."""
        self.stats.rejected.update(batch.rejected)
        self.stats.foreign_frames += batch.foreign
        frames = batch.frames
        if len(frames) == 0:
            return []
        self.stats.frames += len(frames)
        self._count_status(frames.status)
        segments = self.counter.process(frames, self.clock.predict_index)
        out: list[Block] = []
        for seg in segments:
            self.clock.observe(seg.frame_end_index, seg.frame_rx_time)
            out.extend(self._add_segment(seg))
        return out

    def flush(self) -> list[Block]:
        """Publish the partial block (e.g. when the DAQ stopped answering)."""
        return self._emit_pending() if self._pending_n else []

    def _count_status(self, status: np.ndarray) -> None:
        if not np.any(status):
            return
        for bit, name in ((STATUS_ADC_OVERRANGE, "adc_overrange"),
                          (STATUS_DAQ_OVERRUN, "daq_overrun"),
                          (STATUS_CLOCK_UNLOCKED, "clock_unlocked")):
            n = int(np.count_nonzero(status & bit))
            if n:
                self.stats.status_flags[name] += n

    def _add_segment(self, seg: Segment) -> list[Block]:
        out: list[Block] = []
        if seg.gap_before and self._pending_n:
            out.extend(self._emit_pending())
        if self._pending_first is None:
            self._pending_first = seg.first_index
            self._pending_gap = seg.gap_before
        self._pending.append(seg.raw)
        self._pending_n += seg.raw.shape[0]
        self.stats.samples += seg.raw.shape[0]
        while self._pending_n >= self.block_size:
            out.extend(self._emit_pending(self.block_size))
        return out

    def _emit_pending(self, n: int | None = None) -> list[Block]:
        assert self._pending_first is not None
        raw_all = self._pending[0] if len(self._pending) == 1 else np.concatenate(self._pending)
        n = raw_all.shape[0] if n is None else n
        raw, rest = raw_all[:n], raw_all[n:]
        block = self._make_block(self._pending_first, self._pending_gap, raw)
        self._pending_first += n
        self._pending_gap = 0
        self._pending = [rest] if rest.shape[0] else []
        self._pending_n = rest.shape[0]
        if not self._pending_n:
            self._pending_first = None
        return [block]

    def _make_block(self, first: int, gap: int, raw: np.ndarray) -> Block:
        cal = self.calibration
        forces = cal.forces(raw)
        sat = cal.saturation(raw)
        self.tare.push(first, forces, sat)
        tared = self.tare.tared
        if tared:
            forces = forces - self.tare.offsets
        wrench = forces @ self._wrench_t
        self.clock.advance(first)
        self.stats.blocks += 1
        self.stats.saturated_samples += int(np.count_nonzero(sat))
        return Block(
            first_index=first,
            gap_before=gap,
            stamp=self.clock.time_of(first),
            raw=np.ascontiguousarray(raw, dtype=np.int32),
            cell_forces=forces.astype(np.float32),
            wrench=wrench.astype(np.float32),
            saturation=sat,
            tared=tared,
        )

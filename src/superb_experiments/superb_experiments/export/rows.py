"""The export's per-sample rows of each topic, buffered and written a row group at a time.

``LoadCellRows``: load-cell blocks as one row per sample; ``JointRows``: ``joint_states`` one row
per message, or ``drive/setpoints`` one row per SYNC cycle (k cycles per message, cycle j at
``stamp + j / rate``). Times are s from the run's first load-cell sample (``t0_ns``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from superb_experiments.analysis.bagsource import (
    TOPIC_SETPOINTS,
    BagError,
)
from superb_experiments.export.tables import (
    TableWriter,
    joint_columns,
)

__all__ = ["JointRows", "LoadCellRows"]


class LoadCellRows:
    """Blocks -> per-sample columns, flushed every ``row_group`` samples."""

    def __init__(self, bag: Path, writer: TableWriter, row_group: int) -> None:
        self.bag = bag
        self.writer = writer
        self.row_group = row_group
        self.t0_ns: int | None = None
        self.blocks: list[Any] = []
        self.pending = 0
        self.count = 0

    def add(self, msg: Any) -> None:
        n = int(msg.sample_count)
        if not (len(msg.fx) == len(msg.fy) == len(msg.mz) == n) \
                or len(msg.cell_forces) not in (0, 3 * n) \
                or len(msg.raw_counts) not in (0, 3 * n) or len(msg.saturation) not in (0, n):
            raise BagError(f"{self.bag}: LoadCellBlock #{self.count} (first sample "
                           f"{msg.first_sample_index}) has sample_count {n} but arrays of "
                           f"{len(msg.fx)}/{len(msg.fy)}/{len(msg.mz)}/{len(msg.cell_forces)}/"
                           f"{len(msg.raw_counts)}/{len(msg.saturation)} entries")
        rate = float(msg.sample_rate)
        if n and not (rate > 0 and math.isfinite(rate)):
            raise BagError(f"{self.bag}: LoadCellBlock #{self.count} sample_rate {rate} is not "
                           "a positive number")
        st = msg.header.stamp
        if self.t0_ns is None:
            self.t0_ns = st.sec * 1_000_000_000 + st.nanosec
        self.count += 1
        if n:
            self.blocks.append(msg)
            self.pending += n
            if self.pending >= self.row_group:
                self.flush()

    def flush(self) -> None:
        if not self.blocks:
            return
        b = self.blocks
        counts = np.array([m.sample_count for m in b], dtype=np.int64)
        n = int(counts.sum())
        starts = np.repeat(np.cumsum(counts) - counts, counts)
        local = np.arange(n, dtype=np.int64) - starts
        stamp = np.array([m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
                          for m in b], dtype=np.int64)
        rate = np.array([m.sample_rate for m in b], dtype=np.float64)
        time_ns = np.repeat(stamp, counts) + np.rint(local * (1e9 / np.repeat(rate, counts))
                                                     ).astype(np.int64)
        first = np.array([m.first_sample_index for m in b], dtype=np.int64)
        gap = np.zeros(n, np.int64)
        gap[np.cumsum(counts) - counts] = [m.gap_before for m in b]
        cells = self._per_cell(b, "cell_forces", np.float32, np.nan, n)
        raw = self._per_cell(b, "raw_counts", np.int32, 0, n)
        sat = np.concatenate([m.saturation if len(m.saturation) else
                              np.zeros(m.sample_count, np.uint8) for m in b])
        assert self.t0_ns is not None
        data = {
            "time_ns": time_ns, "t_s": (time_ns - self.t0_ns) * 1e-9,
            "sample_index": np.repeat(first, counts) + local,
            "fx_N": np.concatenate([m.fx for m in b]),
            "fy_N": np.concatenate([m.fy for m in b]),
            "mz_Nm": np.concatenate([m.mz for m in b]),
            "cell_y_N": cells[:, 0], "cell_x_neg_N": cells[:, 1], "cell_x_pos_N": cells[:, 2],
            "raw_y": raw[:, 0], "raw_x_neg": raw[:, 1], "raw_x_pos": raw[:, 2],
            "saturation": sat, "tared": np.repeat([bool(m.tared) for m in b], counts),
            "gap_before": gap, "sample_rate_Hz": np.repeat(rate, counts),
        }
        self.writer.write(data)
        self.blocks = []
        self.pending = 0

    @staticmethod
    def _per_cell(blocks: list[Any], name: str, dtype: Any, fill: Any, n: int) -> np.ndarray:
        parts = [getattr(m, name) if len(getattr(m, name)) else
                 np.full(3 * m.sample_count, fill, dtype) for m in blocks]
        return np.concatenate(parts).astype(dtype, copy=False).reshape(n, 3)


class JointRows:
    """joint_states / drive/setpoints -> one row per cycle; columns by joint name."""

    def __init__(self, bag: Path, topic: str, path: Path, fmt: str, rate: float,
                 row_group: int, metadata: dict[str, Any]) -> None:
        self.bag, self.topic, self.path, self.fmt = bag, topic, path, fmt
        self.rate = rate
        self.row_group = row_group
        self.metadata = metadata
        self.writer: TableWriter | None = None
        self.joints: list[str] = []
        self.msgs: list[Any] = []
        self.pending = 0
        self.rows = 0

    def add(self, msg: Any) -> None:
        if self.writer is None:  # the first message names the joints (columns)
            self.joints = list(msg.name)
            if not self.joints:
                raise BagError(f"{self.bag}: {self.topic} message without joint names")
            columns = joint_columns(self.joints, setpoints=self.topic == TOPIC_SETPOINTS)
            self.writer = TableWriter(self.path, columns, self.fmt, self.metadata)
        self.msgs.append(msg)  # flushed by the exporter (the time axis needs t0)
        self.pending += max(1, len(msg.position) // max(1, len(msg.name)))

    def flush(self, t0_ns: int) -> None:
        if not self.msgs or self.writer is None:
            return
        nj = len(self.joints)
        same = all(list(m.name) == self.joints for m in self.msgs)
        cycles = np.array([len(m.position) // max(1, len(m.name)) for m in self.msgs], np.int64)
        if same and all(len(m.position) == c * nj for m, c in zip(self.msgs, cycles, strict=True)):
            cols = self._fast(cycles)
        else:
            cols = self._by_name(cycles)
        stamp = np.array([m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
                          for m in self.msgs], dtype=np.int64)
        m_rows = int(cycles.sum())
        local = np.arange(m_rows, dtype=np.int64) - np.repeat(np.cumsum(cycles) - cycles, cycles)
        time_ns = np.repeat(stamp, cycles) + np.rint(local * (1e9 / self.rate)).astype(np.int64)
        data: dict[str, np.ndarray] = {"time_ns": time_ns, "t_s": (time_ns - t0_ns) * 1e-9}
        for k, j in enumerate(self.joints):
            data[f"position_{j}_rad"] = cols[0][:, k]
            data[f"velocity_{j}_rad_s"] = cols[1][:, k]
            data[f"effort_{j}_Nm"] = cols[2][:, k]
        self.writer.write(data)
        self.rows += m_rows
        self.msgs = []
        self.pending = 0

    def _fast(self, cycles: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        nj = len(self.joints)
        m = int(cycles.sum())
        pos = np.concatenate([x.position for x in self.msgs]).reshape(m, nj)
        out = [pos]
        for attr in ("velocity", "effort"):
            arrs = [getattr(x, attr) for x in self.msgs]
            if all(len(a) == len(x.position) for a, x in zip(arrs, self.msgs, strict=True)):
                out.append(np.concatenate(arrs).reshape(m, nj))
            else:
                out.append(np.concatenate([np.asarray(a, np.float64) if len(a) == len(x.position)
                                           else np.full(len(x.position), np.nan)
                                           for a, x in zip(arrs, self.msgs, strict=True)]
                                          ).reshape(m, nj))
        return out[0], out[1], out[2]

    def _by_name(self, cycles: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Messages whose names differ from the first one's: matched by name, NaN if absent."""
        m = int(cycles.sum())
        out = tuple(np.full((m, len(self.joints)), np.nan) for _ in range(3))
        r = 0
        for msg, c in zip(self.msgs, cycles, strict=True):
            names = list(msg.name)
            nj = len(names)
            if nj == 0 or len(msg.position) != c * nj:
                raise BagError(f"{self.bag}: {self.topic} message with {nj} names and "
                               f"{len(msg.position)} positions")
            for k, j in enumerate(self.joints):
                if j not in names:
                    continue
                i = names.index(j)
                for arr, dst in zip((msg.position, msg.velocity, msg.effort), out, strict=True):
                    if len(arr) == len(msg.position):
                        dst[r: r + c, k] = np.asarray(arr).reshape(c, nj)[:, i]
            r += c
        return out[0], out[1], out[2]

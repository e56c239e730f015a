"""Column definitions of the exported tables and the streaming Parquet / CSV writers (no ROS).

Every column is a plain type (float32/64, int64, uint8, bool, string), one value per row, so the
files read in pandas, pyarrow, MATLAB (``parquetread``, ``readtable``) and spreadsheets. Units
are SI and radians; they are part of each column name (``fx_N``, ``position_actuator_1_rad``) and,
in Parquet, also the field metadata ``unit`` and ``description``.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.csv as pa_csv
import pyarrow.parquet as pq

__all__ = ["FORMATS", "Column", "TableWriter", "joint_columns", "loadcell_columns"]

#: Output formats and their file suffixes.
FORMATS = {"parquet": ".parquet", "csv": ".csv"}


@dataclass(frozen=True)
class Column:
    name: str
    type: pa.DataType
    unit: str
    description: str

    def field(self) -> pa.Field:
        return pa.field(self.name, self.type, metadata={"unit": self.unit,
                                                        "description": self.description})


TIME_COLUMNS = (
    Column("time_ns", pa.int64(), "ns", "ROS time of the sample (header stamp; load cells: "
           "stamp + i / sample_rate), nanoseconds since the epoch"),
    Column("t_s", pa.float64(), "s", "time since the first load-cell sample of the run"),
)


def loadcell_columns() -> list[Column]:
    """The per-sample load-cell table (one row per 10 kHz sample)."""
    cells = (("y", "y cell"), ("x_neg", "x cell at -lever"), ("x_pos", "x cell at +lever"))
    return [
        *TIME_COLUMNS,
        Column("sample_index", pa.int64(), "1", "DAQ hardware sample counter (unwrapped)"),
        Column("fx_N", pa.float32(), "N", "base reaction force along x at the load-cell "
               "reference point"),
        Column("fy_N", pa.float32(), "N", "base reaction force along y"),
        Column("mz_Nm", pa.float32(), "N m", "base reaction moment about z at the load-cell "
               "reference point"),
        *(Column(f"cell_{c}_N", pa.float32(), "N", f"calibrated force of the {d} (after tare)")
          for c, d in cells),
        *(Column(f"raw_{c}", pa.int32(), "count", f"raw ADC counts of the {d} (signed 24-bit)")
          for c, d in cells),
        Column("saturation", pa.uint8(), "1", "bit k set: cell k (0 y, 1 x-, 2 x+) at or "
               "beyond its range"),
        Column("tared", pa.bool_(), "1", "a tare offset was applied to the forces"),
        Column("gap_before", pa.int64(), "samples", "samples the DAQ reported missing just "
               "before this one (non-zero only on the first sample of a block)"),
        Column("sample_rate_Hz", pa.float64(), "Hz", "the block's published DAQ sample rate"),
    ]


def joint_columns(joints: list[str], setpoints: bool) -> list[Column]:
    """joint_states (measured) or drive/setpoints (commanded, one row per SYNC cycle)."""
    what = "commanded" if setpoints else "measured"
    cols = list(TIME_COLUMNS)
    for j in joints:
        cols += [
            Column(f"position_{j}_rad", pa.float64(), "rad", f"{what} position of {j}"),
            Column(f"velocity_{j}_rad_s", pa.float64(), "rad/s", f"{what} velocity of {j} "
                   "(NaN: not published)"),
            Column(f"effort_{j}_Nm", pa.float64(), "N m",
                   f"{'feed-forward' if setpoints else 'measured'} torque of {j} "
                   "(NaN: not published)"),
        ]
    return cols


def _arrow(values: Any, typ: pa.DataType) -> pa.Array:
    """A numpy column as an Arrow array without a copy (and without ``pa.array``, whose checks
    for pandas objects import pandas); lists go through ``pa.array``."""
    if not isinstance(values, np.ndarray):
        return pa.array(values, type=typ)
    if pa.types.is_boolean(typ):
        bits = np.packbits(values.astype(bool, copy=False), bitorder="little")
        return pa.Array.from_buffers(typ, values.size, [None, pa.py_buffer(bits)])
    arr = np.ascontiguousarray(values, dtype=typ.to_pandas_dtype())
    return pa.Array.from_buffers(typ, arr.size, [None, pa.py_buffer(arr)])


class TableWriter:
    """One table written as it is read: each ``write`` is a Parquet row group or a CSV chunk.

    The file is written as ``<name>.partial`` and renamed at :meth:`close`, so a table that is
    there is complete. ``metadata`` (JSON-ready) goes into the Parquet schema metadata.
    """

    def __init__(self, path: Path, columns: list[Column], fmt: str,
                 metadata: dict[str, Any] | None = None) -> None:
        if fmt not in FORMATS:
            raise ValueError(f"unknown format {fmt!r} (one of {', '.join(FORMATS)})")
        self.path = path
        self.fmt = fmt
        self.columns = columns
        meta = {k: json.dumps(v, default=str) for k, v in (metadata or {}).items()}
        self.schema = pa.schema([c.field() for c in columns], metadata=meta or None)
        self.rows = 0
        self._tmp = path.with_name(path.name + ".partial")
        self._writer: Any
        if fmt == "parquet":
            # no dictionary encoding: on sampled signals it never pays and cost 10x the write
            self._writer = pq.ParquetWriter(self._tmp, self.schema, compression="snappy",
                                            use_dictionary=False)
        else:
            self._writer = pa_csv.CSVWriter(self._tmp, self.schema)

    def write(self, data: dict[str, Any]) -> None:
        """Append rows: one array (or list, for the small tables) per column, of one length."""
        arrays = [_arrow(data[c.name], c.type) for c in self.columns]
        batch = pa.RecordBatch.from_arrays(arrays, schema=self.schema)
        if batch.num_rows:
            if self.fmt == "parquet":
                self._writer.write_table(pa.Table.from_batches([batch]))
            else:
                self._writer.write_batch(batch)
            self.rows += batch.num_rows

    def close(self) -> None:
        self._writer.close()
        os.replace(self._tmp, self.path)

    def abort(self) -> None:
        try:
            self._writer.close()
        finally:
            self._tmp.unlink(missing_ok=True)

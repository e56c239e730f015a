"""Per-cell calibration, saturation flags and the cell -> (Fx, Fy, Mz) mapping (numpy, no ROS).

Cell force (N) = sensitivity (N/count) * (raw - offset_counts), before tare. A sample is flagged
saturated for cell k when that force reaches the cell's range (within one count) or the ADC code
sits on a 24-bit rail; the value is never clipped.

Each cell measures the force the mechanism puts on the base, along its axis (+x or +y of the
load-cell reference frame `loadcell_link`), at its position (x, y) in that frame. Then
    Fx = sum of the x cells, Fy = sum of the y cells,
    Mz = sum over cells of (x_k * F_k) for y cells and (-y_k * F_k) for x cells  (r x F, about +z).
With the default positions (x cells at y = -0.13 m and y = +0.13 m, y cell at the origin):
    Mz = 0.13 * (F_x_neg - F_x_pos).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .frames import INT24_MAX, INT24_MIN

NUM_CELLS = 3


class CalibrationError(ValueError):
    """A calibration file that cannot be used."""


@dataclass(frozen=True)
class CellCalibration:
    name: str
    axis: str  # "x" or "y"
    position: tuple[float, float]  # m, in loadcell_link
    sensitivity: float  # N per count
    offset_counts: float  # raw reading at zero load
    range_n: float  # rated range, N


@dataclass(frozen=True)
class Calibration:
    """Calibration of the three cells (order: y, x at -lever, x at +lever)."""

    cells: tuple[CellCalibration, CellCalibration, CellCalibration]
    sample_rate: float = 10000.0

    @property
    def sensitivity(self) -> np.ndarray:
        return np.array([c.sensitivity for c in self.cells])

    @property
    def offset_counts(self) -> np.ndarray:
        return np.array([c.offset_counts for c in self.cells])

    @property
    def range_n(self) -> np.ndarray:
        return np.array([c.range_n for c in self.cells])

    def forces(self, raw: np.ndarray) -> np.ndarray:
        """(n, 3) raw counts -> (n, 3) cell forces in N (before tare)."""
        return (np.asarray(raw, dtype=np.float64) - self.offset_counts) * self.sensitivity

    def counts_for_force(self, force: np.ndarray) -> np.ndarray:
        """Inverse of `forces` (float counts), for simulators and tests."""
        return np.asarray(force, dtype=np.float64) / self.sensitivity + self.offset_counts

    def saturation(self, raw: np.ndarray) -> np.ndarray:
        """(n, 3) raw counts -> (n,) uint8 bitmask, bit k = cell k at/over its range or railed."""
        raw = np.asarray(raw)
        limit = self.range_n / np.abs(self.sensitivity) - 1.0  # counts, one-count tolerance
        over = np.abs(raw - self.offset_counts) >= limit
        over |= (raw <= INT24_MIN) | (raw >= INT24_MAX)
        weights = np.array([1, 2, 4], dtype=np.uint8)
        return (over.astype(np.uint8) * weights).sum(axis=1).astype(np.uint8)

    @property
    def wrench_matrix(self) -> np.ndarray:
        """3x3 matrix W with [fx, fy, mz] = W @ cell_forces."""
        w = np.zeros((3, NUM_CELLS))
        for k, c in enumerate(self.cells):
            x, y = c.position
            if c.axis == "x":
                w[0, k] = 1.0
                w[2, k] = -y
            else:
                w[1, k] = 1.0
                w[2, k] = x
        return w

    def wrench(self, cell_forces: np.ndarray) -> np.ndarray:
        """(n, 3) cell forces -> (n, 3) columns fx, fy, mz."""
        return np.asarray(cell_forces) @ self.wrench_matrix.T

    def cells_from_wrench(self, wrench: np.ndarray) -> np.ndarray:
        """(n, 3) fx, fy, mz -> (n, 3) cell forces (the inverse mapping, used by the simulator)."""
        return np.asarray(wrench) @ np.linalg.inv(self.wrench_matrix).T


def _cell_from_dict(d: dict[str, Any], k: int) -> CellCalibration:
    try:
        cell = CellCalibration(
            name=str(d["name"]),
            axis=str(d["axis"]),
            position=(float(d["position"][0]), float(d["position"][1])),
            sensitivity=float(d["sensitivity"]),
            offset_counts=float(d.get("offset_counts", 0.0)),
            range_n=float(d.get("range", 44.5)),
        )
    except (KeyError, TypeError, IndexError, ValueError) as exc:
        raise CalibrationError(f"cell {k}: missing or bad field ({exc})") from exc
    if cell.axis not in ("x", "y"):
        raise CalibrationError(f"cell {k}: axis must be 'x' or 'y', got {cell.axis!r}")
    if not np.isfinite(cell.sensitivity) or cell.sensitivity == 0.0:
        raise CalibrationError(f"cell {k}: sensitivity must be finite and non-zero")
    if not cell.range_n > 0.0:
        raise CalibrationError(f"cell {k}: range must be positive")
    return cell


def calibration_from_dict(data: dict[str, Any]) -> Calibration:
    """Build a Calibration from the `loadcells:` mapping of a calibration file."""
    root = data.get("loadcells", data)
    cells = root.get("cells")
    if not isinstance(cells, list) or len(cells) != NUM_CELLS:
        raise CalibrationError(f"expected a list of {NUM_CELLS} cells under loadcells.cells")
    parsed = tuple(_cell_from_dict(c, k) for k, c in enumerate(cells))
    cal = Calibration(cells=parsed, sample_rate=float(root.get("sample_rate", 10000.0)))  # type: ignore[arg-type]
    if abs(np.linalg.det(cal.wrench_matrix)) < 1e-9:
        raise CalibrationError("cell axes/positions do not determine Fx, Fy and Mz")
    return cal


def load_calibration(path: str | Path) -> Calibration:
    """Read a calibration YAML file (see config/loadcells.yaml)."""
    try:
        data = yaml.safe_load(Path(path).read_text())
    except OSError as exc:
        raise CalibrationError(f"cannot read calibration file {path}: {exc}") from exc
    if not isinstance(data, dict):
        raise CalibrationError(f"calibration file {path} is not a YAML mapping")
    return calibration_from_dict(data)


def default_calibration() -> Calibration:
    """The nominal calibration (same values as config/loadcells.yaml)."""
    lever = 0.13
    s = 1.0e-5
    return Calibration(
        cells=(
            CellCalibration("y", "y", (0.0, 0.0), s, 0.0, 44.5),
            CellCalibration("x_neg", "x", (0.0, -lever), s, 0.0, 44.5),
            CellCalibration("x_pos", "x", (0.0, lever), s, 0.0, 44.5),
        )
    )

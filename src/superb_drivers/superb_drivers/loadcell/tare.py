"""Tare: average a recent window of cell forces while the rig is at rest (numpy, no ROS).

The estimator keeps the last `history_s` seconds of untared cell forces (with their sample
indices and saturation flags). A tare over `duration` seconds uses the newest samples of that
length and is refused, with the reason, when the window is incomplete, contains a counter gap or
a saturated sample, when the rig is reported moving, or when the signal itself moves: per-cell
standard deviation above `max_std_n` or peak-to-peak above `max_ptp_n`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class TareResult:
    success: bool
    message: str
    offsets: np.ndarray  # (3,) N now applied (the previous ones when refused)
    samples_used: int


class TareEstimator:
    """Ring buffer of recent forces plus the tare decision; see the module docstring."""

    def __init__(
        self,
        sample_rate: float,
        history_s: float = 5.0,
        max_std_n: float = 0.3,
        max_ptp_n: float = 2.5,
    ) -> None:
        self.sample_rate = sample_rate
        self.capacity = max(1, int(history_s * sample_rate))
        self.max_std_n = max_std_n
        self.max_ptp_n = max_ptp_n
        self._forces = np.zeros((self.capacity, 3))
        self._index = np.full(self.capacity, -1, dtype=np.int64)
        self._sat = np.zeros(self.capacity, dtype=np.uint8)
        self._write = 0
        self._filled = 0
        self.offsets = np.zeros(3)
        self.tared = False

    def push(self, first_index: int, forces: np.ndarray, saturation: np.ndarray) -> None:
        """Append a block of untared forces (n, 3) starting at sample `first_index`."""
        n = forces.shape[0]
        if n >= self.capacity:
            forces, saturation = forces[-self.capacity :], saturation[-self.capacity :]
            first_index += n - self.capacity
            n = self.capacity
        pos = (self._write + np.arange(n)) % self.capacity
        self._forces[pos] = forces
        self._sat[pos] = saturation
        self._index[pos] = first_index + np.arange(n)
        self._write = int((self._write + n) % self.capacity)
        self._filled = min(self.capacity, self._filled + n)

    def _window(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        pos = (self._write - n + np.arange(n)) % self.capacity
        return self._forces[pos], self._index[pos], self._sat[pos]

    def tare(self, duration: float, moving: bool = False, why_moving: str = "") -> TareResult:
        """Try to tare over the newest `duration` seconds; see the module docstring."""
        n = round(duration * self.sample_rate)
        if n < 1:
            return self._refuse("tare window must hold at least one sample")
        if n > self.capacity:
            return self._refuse(
                f"tare window {duration:.3f} s is longer than the history "
                f"({self.capacity / self.sample_rate:.3f} s)"
            )
        if moving:
            return self._refuse(f"refused: the rig is moving ({why_moving or 'reported moving'})")
        if self._filled < n:
            return self._refuse(
                f"refused: only {self._filled} of {n} samples received so far"
            )
        forces, index, sat = self._window(n)
        if index[-1] - index[0] != n - 1:
            return self._refuse(
                f"refused: the window contains a counter gap ({index[-1] - index[0] + 1 - n} "
                "samples missing)"
            )
        if np.any(sat):
            return self._refuse("refused: saturated samples in the window")
        std = forces.std(axis=0)
        ptp = np.ptp(forces, axis=0)
        if np.any(std > self.max_std_n) or np.any(ptp > self.max_ptp_n):
            return self._refuse(
                "refused: the signal moves (std "
                + ", ".join(f"{v:.3f}" for v in std)
                + f" N, limit {self.max_std_n}; peak-to-peak "
                + ", ".join(f"{v:.3f}" for v in ptp)
                + f" N, limit {self.max_ptp_n})"
            )
        self.offsets = forces.mean(axis=0)
        self.tared = True
        return TareResult(
            True,
            "tared over {} samples: offsets {} N".format(
                n, ", ".join(f"{v:+.4f}" for v in self.offsets)
            ),
            self.offsets.copy(),
            n,
        )

    def _refuse(self, message: str) -> TareResult:
        return TareResult(False, message, self.offsets.copy(), 0)

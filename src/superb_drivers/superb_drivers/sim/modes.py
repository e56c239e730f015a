"""The base reactions and what the structure adds to them before the load cells see them.

``ModelReactions``: the rigid base wrench (fx, fy in N, mz in N m) of a motion, from
``superb_kinematics.dynamics.base_reactions``. ``StructuralMode``: a lightly damped mode of one
DoF's structure (thesis table III: 108 Hz for DoF 1, 91 Hz for DoF 2), applied by
``ModeFilter`` (the rigid reaction through a second-order low-pass of unit DC gain: ringing
after a move) and ``FlexFilter`` (the mode's direct response to the actuator's acceleration).
``Vibration``: the environment's band-limited vibration (~0.4 N peak) and white noise per cell.
Every filter keeps its state across chunks, so a stream cut into chunks is filtered as one.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import signal

__all__ = ["FlexFilter", "ModeFilter", "ModelReactions", "ReactionFn", "StructuralMode",
           "Vibration"]

#: (q, qd, qdd) -> base wrench (n, 3): fx, fy (N), mz (N m)
ReactionFn = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


@dataclass
class StructuralMode:
    """A lightly damped in-plane mode of one DoF's structure, seen by the load cells two ways:

    - the DoF's rigid base reaction passes through it (2nd-order low-pass, unit DC gain): the
      ringing after a move of the unbalanced build;
    - the DoF's actuator acceleration excites it directly through the flexibility of the links
      (a resonator of unit peak gain at ``frequency_hz``, zero at DC): ``coupling`` N of base force
      per rad/s^2 at resonance, along ``direction`` (fx, fy in N, mz in N m, per N). A rigid
      balanced mechanism has no base reaction at all; this term is what lets a frequency sweep
      find the modes of the balanced build, as on the real rig (thesis table III). The coupling
      and direction are illustrative assumptions, not measured values.
    """

    frequency_hz: float
    damping_ratio: float
    dof: int  # 1 or 2: the DoF whose base reaction drives this mode
    coupling: float = 0.06  # N per rad/s^2 of actuator acceleration, at resonance
    direction: tuple[float, float, float] = (0.8, 0.6, 0.05)


class ModelReactions:
    """(q, qd, qdd) -> base wrench (fx, fy, mz) at the load-cell point, from superb_kinematics."""

    def __init__(self, params: Any = "superb", build: str = "balanced") -> None:
        from superb_kinematics.dynamics import base_reactions
        from superb_kinematics.params import load_params

        self.params = load_params(params) if isinstance(params, str) else params
        self.build = build
        self._fn = base_reactions

    def __call__(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        fx, fy, mz = self._fn(self.params, q, qd, qdd, self.build, point="load_cells")
        return np.stack([fx, fy, mz], axis=1)


class ModeFilter:
    """Unit-DC-gain 2nd-order low-pass on 3 channels, state kept across chunks (bilinear)."""

    def __init__(self, mode: StructuralMode, fs: float) -> None:
        w = 2.0 * math.pi * mode.frequency_hz
        b, a = signal.bilinear([w * w], [1.0, 2.0 * mode.damping_ratio * w, w * w], fs)
        self.b, self.a = b, a
        self.dof = mode.dof
        self.zi: np.ndarray | None = None

    def __call__(self, x: np.ndarray) -> np.ndarray:
        if self.zi is None:  # start in steady state for the first value
            self.zi = signal.lfilter_zi(self.b, self.a)[:, None] * x[0][None, :]
        y, self.zi = signal.lfilter(self.b, self.a, x, axis=0, zi=self.zi)
        return y


class FlexFilter:
    """Resonator 2 zeta w s / (s^2 + 2 zeta w s + w^2) (unit peak gain, zero DC gain) from the
    DoF's actuator acceleration to its modal base wrench; state kept across chunks."""

    def __init__(self, mode: StructuralMode, fs: float) -> None:
        w = 2.0 * math.pi * mode.frequency_hz
        zw2 = 2.0 * mode.damping_ratio * w
        self.b, self.a = signal.bilinear([zw2, 0.0], [1.0, zw2, w * w], fs)
        self.k = mode.dof - 1
        self.wrench = mode.coupling * np.asarray(mode.direction, dtype=float)
        self.zi = np.zeros(max(len(self.a), len(self.b)) - 1)

    def __call__(self, qdd: np.ndarray) -> np.ndarray:
        y, self.zi = signal.lfilter(self.b, self.a, qdd[:, self.k], zi=self.zi)
        return y[:, None] * self.wrench[None, :]


class Vibration:
    """Band-limited (5-150 Hz) random vibration per cell, scaled to ~peak/3 standard deviation."""

    def __init__(self, fs: float, peak_n: float, noise_n: float, rng: np.random.Generator) -> None:
        self.sos = signal.butter(2, [5.0, 150.0], btype="bandpass", fs=fs, output="sos")
        imp = signal.sosfilt(self.sos, np.r_[1.0, np.zeros(int(fs))])
        self.gain = (peak_n / 3.0) / math.sqrt(float(np.sum(imp * imp)))
        self.noise_n = noise_n
        self.rng = rng
        self.zi = np.zeros((self.sos.shape[0], 2, 3))

    def __call__(self, n: int) -> np.ndarray:
        w = self.rng.standard_normal((n, 3))
        y, self.zi = signal.sosfilt(self.sos, w, axis=0, zi=self.zi)
        return y * self.gain + self.noise_n * self.rng.standard_normal((n, 3))

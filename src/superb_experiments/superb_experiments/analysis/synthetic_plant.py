"""What a synthetic run holds and the plant behind its load cells (tests and benchmarks of the
analysis; written by ``synthetic_bags``): the run's spec (:class:`SyntheticRunSpec`, SI and rad),
what the analysis should find in it (:class:`SyntheticTruth`), the moving actuator's
trajectory (cycloidal moves or a linear chirp) and the structural modes it drives.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy import signal

from superb_experiments.analysis import model
from superb_experiments.analysis.bagsource import (
    TOPIC_BLOCKS,
    TOPIC_JOINTS,
    TOPIC_METADATA,
    TOPIC_SETPOINTS,
)

__all__ = [
    "CENTRE_THETA_DEG",
    "START_THETA_DEG",
    "T0_NS",
    "Mode",
    "ModeBank",
    "SyntheticRunSpec",
    "SyntheticTruth",
    "Trajectory",
]

#: Thesis start poses (chapter 4, section IV), rad: psi_1 moves from (30, 135) deg, psi_2 from
#: (45, 150) deg; sweeps around the centre (45, 135) deg.
START_THETA_DEG = {1: (30.0, 135.0), 2: (45.0, 150.0)}
CENTRE_THETA_DEG = (45.0, 135.0)
T0_NS = 1_700_000_000_000_000_000  # an arbitrary epoch for the ROS stamps


@dataclass(frozen=True)
class Mode:
    """A lightly damped structural mode, driven by the moving actuator's acceleration.

    Output (N or N m) = gain * H(s) * qdd with H = w^2 / (s^2 + 2 zeta w s + w^2) (unit DC gain):
    gains in N s^2/rad (fx, fy) and N m s^2/rad (mz).
    """

    freq_hz: float
    zeta: float = 0.02
    gain_fx: float = 0.01
    gain_fy: float = 0.01
    gain_mz: float = 0.002


@dataclass
class SyntheticRunSpec:
    """What to put in one synthetic run (all SI, rad)."""

    run_id: str
    campaign: str = "synthetic"
    dof: int = 1
    build: str = "unbalanced"            # the build recorded in the metadata
    kind: str = "profile"                # "profile" or "sweep"
    plant_build: str | None = None       # build whose model reactions the plant makes (None: build)
    reaction_scale: float = 1.0          # multiplies the rigid-body reactions
    # profile: cycloidal move of the moving actuator by stroke_rad in move_time_s, and back
    stroke_rad: float = 0.25
    move_time_s: float = 0.25
    repetitions: int = 1                 # forward + back moves, one every period_s
    period_s: float = 1.0
    peak_tip_accel_g: float | None = None  # planned value written to the metadata (None: actual)
    # sweep: linear chirp of the moving actuator around the centre pose
    chirp_f0: float = 20.0
    chirp_f1: float = 200.0
    chirp_duration: float = 8.0
    chirp_amplitude: float = 2e-4        # rad
    pre_s: float = 0.3                   # at rest before the motion (tare window lives here)
    post_s: float = 0.5                  # at rest after it
    sample_rate: float = 10_000.0
    block_size: int = 100
    joint_rate: float = 250.0
    setpoint_rate: float = 1000.0
    setpoint_batch: int = 10             # cycles per drive/setpoints message (0: no setpoints)
    noise_n: float = 0.02                # white noise std per cell, N
    joint_noise_rad: float = 0.0         # encoder noise on joint_states positions
    offsets_n: tuple[float, float, float] = (0.3, -0.2, 0.1)  # cell offsets (y, x-, x+), untared
    modes: tuple[Mode, ...] = ()
    drop_blocks: tuple[int, ...] = ()    # blocks lost between DAQ and bag (gap_before stays 0)
    daq_gaps: dict[int, int] = field(default_factory=dict)  # block -> samples lost at the DAQ
    truncate_bytes: int = 0              # cut this many bytes off the end of the bag file
    stop_reason: str | None = "completed"  # run.yaml and the final metadata (None: never closed)
    rate_jitter_ppm: float = 0.0         # published sample_rate per block: fs (1 + u ppm), |u|<=1
    rate_changes: dict[int, float] = field(default_factory=dict)  # block -> published rate
    #                                      factor from that block on (an inconsistent bag)
    topics: tuple[str, ...] = (TOPIC_BLOCKS, TOPIC_JOINTS, TOPIC_SETPOINTS, TOPIC_METADATA)
    seed: int = 1


@dataclass
class SyntheticTruth:
    """What the analysis should find in the run (computed from the noise- and mode-free plant)."""

    path: Path
    samples: int                         # load-cell samples written to the bag
    lost_samples: int                    # samples lost (DAQ gaps + dropped blocks)
    peak_tip_accel_g: float
    max_force_n: float                   # plant rigid-body max |F| (after scale)
    max_moment_nm: float
    model_max_force_n: float             # model of ``build`` for the same trajectory
    model_max_moment_nm: float
    saturated: bool
    motion_start_s: float                # relative to the first sample
    motion_end_s: float


# --------------------------------------------------------------------------- trajectories
class Trajectory:
    """Analytic q, qd, qdd (N, 2) of the spec, any time vector."""

    def __init__(self, spec: SyntheticRunSpec, p: Any) -> None:
        self.spec = spec
        k = spec.dof - 1
        theta0 = CENTRE_THETA_DEG if spec.kind == "sweep" else START_THETA_DEG[spec.dof]
        self.q0 = model.q_from_theta(p, np.radians(np.asarray(theta0, dtype=float)))
        self.k = k
        if spec.kind == "sweep":
            self.motion = (spec.pre_s, spec.pre_s + spec.chirp_duration)
        else:
            last = spec.pre_s + (spec.repetitions - 1) * spec.period_s + spec.period_s / 2
            self.motion = (spec.pre_s, last + spec.move_time_s)
        self.duration = self.motion[1] + spec.post_s

    def __call__(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s = self.spec
        q = np.tile(self.q0, (t.size, 1))
        qd = np.zeros_like(q)
        qdd = np.zeros_like(q)
        if s.kind == "sweep":
            a, b, acc = self._chirp(t - s.pre_s)
        else:
            a, b, acc = (np.zeros_like(t) for _ in range(3))
            for r in range(s.repetitions):
                t_fwd = s.pre_s + r * s.period_s
                for start, sign in ((t_fwd, 1.0), (t_fwd + s.period_s / 2, -1.0)):
                    pa, pb, pc = self._cycloid(t - start)
                    a += sign * pa
                    b += sign * pb
                    acc += sign * pc
        q[:, self.k] += a
        qd[:, self.k] = b
        qdd[:, self.k] = acc
        return q, qd, qdd

    def _cycloid(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        T, S = self.spec.move_time_s, self.spec.stroke_rad
        x = np.clip(tau / T, 0.0, 1.0)
        inside = (tau > 0) & (tau < T)
        w = 2 * np.pi * x
        pos = S * (x - np.sin(w) / (2 * np.pi))
        vel = np.where(inside, S * (1 - np.cos(w)) / T, 0.0)
        acc = np.where(inside, S * 2 * np.pi * np.sin(w) / T**2, 0.0)
        return pos, vel, acc

    def _chirp(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A = amp * win(t) sin(phi), phi = 2 pi (f0 t + (f1 - f0) t^2 / (2 D)), Tukey-tapered."""
        s = self.spec
        D, f0, f1, amp = s.chirp_duration, s.chirp_f0, s.chirp_f1, s.chirp_amplitude
        inside = (tau >= 0) & (tau <= D)
        tt = np.clip(tau, 0, D)
        k = (f1 - f0) / D
        phi = 2 * np.pi * (f0 * tt + 0.5 * k * tt * tt)
        w = 2 * np.pi * (f0 + k * tt)          # dphi/dt
        wd = 2 * np.pi * k                     # d2phi/dt2
        # 0.2 s cosine ramps in and out keep q, qd, qdd continuous
        r = 0.2
        e = np.ones_like(tt)
        ed = np.zeros_like(tt)
        edd = np.zeros_like(tt)
        for sel, x, sgn in ((tt < r, tt / r, 1.0), (tt > D - r, (D - tt) / r, -1.0)):
            e = np.where(sel, 0.5 * (1 - np.cos(np.pi * x)), e)
            ed = np.where(sel, sgn * 0.5 * np.pi / r * np.sin(np.pi * x), ed)
            edd = np.where(sel, 0.5 * (np.pi / r) ** 2 * np.cos(np.pi * x), edd)
        sn, cs = np.sin(phi), np.cos(phi)
        pos = amp * e * sn
        vel = amp * (ed * sn + e * w * cs)
        acc = amp * (edd * sn + 2 * ed * w * cs + e * (wd * cs - w * w * sn))
        return (np.where(inside, pos, 0.0), np.where(inside, vel, 0.0),
                np.where(inside, acc, 0.0))


# --------------------------------------------------------------------------- writer
class ModeBank:
    """Digital resonators (bilinear transform at the DAQ rate) with state across chunks."""

    def __init__(self, modes: Sequence[Mode], fs: float) -> None:
        self.items = []
        for m in modes:
            w = 2 * np.pi * m.freq_hz
            b, a = signal.bilinear([w * w], [1.0, 2 * m.zeta * w, w * w], fs)
            sos = signal.tf2sos(b, a)
            self.items.append((m, sos, np.zeros((sos.shape[0], 2))))

    def __call__(self, qdd: np.ndarray) -> np.ndarray:
        out = np.zeros((qdd.size, 3))
        for i, (m, sos, zi) in enumerate(self.items):
            y, zf = signal.sosfilt(sos, qdd, zi=zi)
            self.items[i] = (m, sos, zf)
            out += y[:, None] * np.array([m.gain_fx, m.gain_fy, m.gain_mz])
        return out

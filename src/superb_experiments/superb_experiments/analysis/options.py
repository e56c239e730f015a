""":class:`AnalysisOptions`, the settings of the per-run analysis."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class AnalysisOptions:
    """Settings of the per-run analysis (docs/analysis.md gives the defaults' reasons)."""

    tare_s: float = 0.1              # tare window at the start of the recording, s (0: no tare)
    lowpass_hz: float = 0.0          # zero-phase Butterworth cutoff, filtered figures (0: off)
    lowpass_order: int = 4
    bin_s: float = 1e-3              # bin width of the stored series, s
    motion_fraction: float = 0.05    # motion = |qd_k| above this fraction of its peak
    motion_min_rad_s: float = 0.01   # ... and above this absolute speed
    pre_s: float = 0.05              # window starts this long before the motion
    post_s: float = 0.3              # ... and ends this long after it (ringing, settling)
    accel_window_s: float = 0.02     # Savitzky-Golay window for qdd from qd, s (5 at 250 Hz)
    joint_time: str = "auto"         # joint-state time axis: auto, stamps, motion (motion_time)
    setpoint_rate: float = 1000.0    # Hz, spacing of the cycles batched in one drive/setpoints msg
    segment: int = 1 << 15           # load-cell samples per vectorized segment
    model_params: str = "superb"
    sweep_nperseg_s: float = 1.0     # Welch segment length for sweeps, s
    sweep_min_coherence: float = 0.8
    sweep_prominence_db: float = 6.0  # a resonance stands this far above its surroundings
    sweep_min_channels: int = 2  # ... in at least this many of Fx, Fy, Mz
    # settling after the motion (settling.py): bands and how long a settled signal stays inside
    settle_noise_factor: float = 3.0    # |F|, |Mz| band: at least this x their RMS at rest ...
    settle_peak_fraction: float = 0.05  # ... and at least this fraction of their peak
    settle_tip_fraction: float = 0.01   # tip band: this fraction of the travel ...
    settle_tip_min_m: float = 1e-4      # ... but at least this, m
    settle_hold_s: float = 0.1          # settled: inside the band this long before the end

"""A campaign simulated at the level of the measured signals (numpy, no ROS, no bags).

For an as-built parameter set (the plant) and a list of planned experiments, each run is what
the analysis would hand to the identification (``RunResult`` with its series):

- the **truth**: the as-built plant's rigid-body reactions (``dynamics.base_reactions`` of the
  as-built set, about the load-cell reference point) along the *planned* motion (the planner's
  trajectory of the nominal model, as the drives follow it), the other axis locked;
- the **load cells**: that wrench split onto the three cells (``dynamics.load_cell_forces``),
  each cell's precision (gain drawn in +-``gain_error``, once per campaign as the simulated
  rig's one DAQ does), the environmental vibration
  (band-limited 5-150 Hz, ``vibration_n`` peak = 3 sigma) and the white electrical noise at the
  DAQ rate (10 kHz): the simulated DAQ's own noise model and levels (``superb_drivers.sim.daq``
  ``SimDaqConfig``), i.e. what the simulated rig measures at rest;
- **the chain's sampling**: 1 ms bin means of the cells (the analysis' wrench bins), joint
  states on a 4 ms grid, a rest segment before and after the move.

Not simulated (the end-to-end test through the ROS graph covers them): the structural modes'
ringing (91-108 Hz, above the identification's 30 Hz low-pass), the drive's tracking error,
the recorded joint states' quantisation and the analysis' Savitzky-Golay qdd, message timing.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy import signal
from superb_kinematics.dynamics import base_reactions, load_cell_forces
from superb_kinematics.params import ModelParams

from superb_experiments.analysis.campaign import CampaignResult
from superb_experiments.analysis.run import RunResult
from superb_experiments.sequencing.planner import Planner
from superb_experiments.sequencing.spec import Experiment

DAQ_RATE_HZ = 10000.0
BIN_S = 1e-3          # the analysis' wrench bins
GRID_S = 4e-3         # joint-state grid
PRE_S, POST_S = 0.4, 0.4


def daq_levels() -> tuple[float, float, float]:
    """(vibration peak N, white noise sigma N, gain error) of the simulated DAQ."""
    from superb_drivers.sim.daq import SimDaqConfig

    cfg = SimDaqConfig()
    return float(cfg.vibration_n), float(cfg.noise_n), float(cfg.gain_error)


def cell_noise(rng: np.random.Generator, n_bins: int, vibration_n: float | None = None,
               noise_n: float | None = None) -> np.ndarray:
    """(n_bins, 3) cell noise as 1 ms bin means of the 10 kHz DAQ samples (N)."""
    vib, white, _ = daq_levels()
    vib = vib if vibration_n is None else vibration_n
    white = white if noise_n is None else noise_n
    per = round(BIN_S * DAQ_RATE_HZ)
    n = n_bins * per + 2000
    sos = signal.butter(2, [5.0, 150.0], btype="bandpass", fs=DAQ_RATE_HZ, output="sos")
    imp = signal.sosfilt(sos, np.r_[1.0, np.zeros(int(DAQ_RATE_HZ))])
    gain = (vib / 3.0) / np.sqrt(float(np.sum(imp * imp)))
    x = signal.sosfilt(sos, rng.standard_normal((n, 3)), axis=0) * gain
    x += white * rng.standard_normal((n, 3))
    x = x[2000:]  # past the filter's start
    return x.reshape(n_bins, per, 3).mean(axis=1)


def draw_gains(rng: np.random.Generator, gain_error: float | None = None) -> np.ndarray:
    """The cells' gains, uniform in 1 +- ``gain_error`` (default the simulated DAQ's
    precision; drawn once per DAQ)."""
    if gain_error is None:
        _, _, gain_error = daq_levels()
    return 1.0 + rng.uniform(-gain_error, gain_error, 3)


def cells_to_wrench(params: ModelParams, cells: np.ndarray) -> np.ndarray:
    """(n, 3) cells (y, x low, x high) -> (Fx, Fy, Mz about the reference point)."""
    d = params.load_cells.x_cell_offset
    return np.stack((cells[:, 1] + cells[:, 2], cells[:, 0], (cells[:, 1] - cells[:, 2]) * d), -1)


def simulate_run(plant: ModelParams, nominal: ModelParams, exp: Experiment, run_id: str,
                 rng: np.random.Generator, planner: Planner | None = None,
                 gains: np.ndarray | None = None) -> RunResult:
    """One run of ``exp`` on the ``plant`` as the analysis returns it; ``gains``: the cells'
    (y, x low, x high), else drawn for this run."""
    planner = planner or Planner(nominal)
    m = planner.plan(exp)
    k = exp.dof - 1
    q0 = np.array(planner.q_of(exp.start_theta), dtype=float)
    q0[k] = float(m.q[0, 0])
    t_bins = np.arange(-PRE_S, m.t[-1] + POST_S, BIN_S) + 0.5 * BIN_S
    q = np.repeat(q0[None, :], t_bins.size, axis=0)
    qd = np.zeros_like(q)
    qdd = np.zeros_like(q)
    q[:, k] = np.interp(t_bins, m.t, m.q[:, 0])
    qd[:, k] = np.interp(t_bins, m.t, m.qd[:, 0], left=0.0, right=0.0)
    qdd[:, k] = np.interp(t_bins, m.t, m.qdd[:, 0], left=0.0, right=0.0)
    w = np.stack(base_reactions(plant, q, qd, qdd, exp.build, point="load_cells"), -1)
    cells = np.stack(load_cell_forces(plant, w[:, 0], w[:, 1], w[:, 2]), -1)
    if gains is None:
        gains = draw_gains(rng)
    cells = cells * gains + cell_noise(rng, t_bins.size)
    meas = cells_to_wrench(nominal, cells)
    meas -= meas[t_bins < 0.0].mean(axis=0)  # the analysis' tare (before the move)
    step = round(GRID_S / BIN_S)
    series = {"t": t_bins, "fx": meas[:, 0], "fy": meas[:, 1], "mz": meas[:, 2],
              "model_t": t_bins[::step], "q": q[::step], "qd": qd[::step], "qdd": qdd[::step]}
    end = float(m.t[-1])
    return RunResult(
        id=run_id, path="", campaign=exp.campaign, dof=exp.dof, build=exp.build,
        kind=exp.kind, profile=({"chirp_f0": exp.chirp_f0, "chirp_f1": exp.chirp_f1}
                                if exp.kind == "sweep" else {}),
        planned_peak_tip_accel_g=m.peak_tip_accel_g,
        peak_tip_accel_g=m.peak_tip_accel_g, samples=t_bins.size * step, sample_rate=DAQ_RATE_HZ,
        duration_s=float(t_bins[-1] - t_bins[0]), motion_window_s=(0.0, end),
        window_s=(-0.05, end + 0.3), tare_n=(0.0, 0.0, 0.0), max_force_n=0.0, max_moment_nm=0.0,
        max_force_raw_n=0.0, max_moment_raw_nm=0.0, max_force_filtered_n=None,
        max_moment_filtered_nm=None, rms_force_n=0.0, rms_moment_nm=0.0, t_max_force_s=0.0,
        t_max_moment_s=0.0, saturated=False, saturated_samples=0, saturated_cells=[],
        lost_samples=0, gaps=0, unflagged_gaps=0, model_max_force_n=None,
        model_max_moment_nm=None, residual_rms_force_n=None, residual_rms_moment_nm=None,
        series=series)


def simulate_campaign(plant: ModelParams, nominal: ModelParams, runs: Sequence[Experiment],
                      seed: int = 0, gain_error: float | None = None) -> CampaignResult:
    """Every run and repetition of ``runs`` (moves and sweeps) on the ``plant``."""
    rng = np.random.default_rng(seed)
    planner = Planner(nominal)
    gains = draw_gains(rng, gain_error)  # one simulated DAQ for the whole campaign, as on sim_rig
    out = [simulate_run(plant, nominal, exp, rid, rng, planner, gains)
           for exp in runs for rid in exp.run_ids()]
    return CampaignResult(runs=out, reductions=[], sweeps=[], errors=[])

"""reaction_mismatch: a run's analysed reactions against a parameter set's own, without a rig.

A DoF 1 move at 1.6 G of the balanced build; "measured" = the as-built (``thesis``) rigid-body
reactions plus band-limited noise, on 1 ms bins; the joint states on a 4 ms grid. Judged against
the as-built set the mismatch is the noise; against the nominal set it is the imbalance the
overlay built in.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal
from superb_drivers.sim.as_built import load_rig_params
from superb_experiments.analysis.truth import reaction_mismatch
from superb_kinematics.dynamics import base_reactions
from superb_kinematics.params import load_params
from superb_kinematics.profiles import plan_single_actuator

NOISE_N = 0.05  # 1 sigma of the band-limited (5-150 Hz) noise per channel, N or N m


def _series(truth, build: str, seed: int = 3) -> tuple[dict[str, np.ndarray], tuple[float, float]]:
    nominal = load_params()
    tr = plan_single_actuator(nominal, 1, np.radians((30.0, 135.0)), np.radians((60.0, 135.0)),
                              1.6)
    pad = 0.3
    t_lc = np.arange(0.0, tr.t[-1] + 2 * pad, 1e-3)
    t_move = tr.t + pad

    def at(t: np.ndarray, x: np.ndarray) -> np.ndarray:
        return np.column_stack([np.interp(t, t_move, x[:, j]) for j in range(2)])

    grid = np.arange(0.0, t_lc[-1], 4e-3)
    q, qd, qdd = at(grid, tr.q), at(grid, tr.qd), at(grid, tr.qdd)
    fine = [at(t_lc, x) for x in (tr.q, tr.qd, tr.qdd)]
    wrench = np.column_stack(base_reactions(truth, *fine, build, point="load_cells"))
    rng = np.random.default_rng(seed)
    sos = signal.butter(2, [5.0, 150.0], btype="bandpass", fs=1e3, output="sos")
    noise = signal.sosfilt(sos, rng.standard_normal(wrench.shape), axis=0)
    wrench += NOISE_N * noise / np.std(noise, axis=0)
    series = {"t": t_lc, "fx": wrench[:, 0], "fy": wrench[:, 1], "mz": wrench[:, 2],
              "model_t": grid, "q": q, "qd": qd, "qdd": qdd}
    return series, (pad - 0.05, pad + tr.t[-1] + 0.3)


def test_the_truth_meets_a_tolerance_the_nominal_model_exceeds() -> None:
    truth = load_rig_params("superb", "thesis").params
    series, window = _series(truth, "balanced")
    against_truth = reaction_mismatch(series, window, truth, "balanced")
    against_nominal = reaction_mismatch(series, window, load_params(), "balanced")
    # the noise left by a 20 Hz low-pass of 5-150 Hz noise of 0.05 N
    assert against_truth.rms_force_error_n < 0.5 * NOISE_N
    assert against_truth.rms_moment_error_nm < 0.5 * NOISE_N
    # the nominal model balances DoF 1 (no force), the as-built does not (0.34 N, 0.21 N m)
    assert against_nominal.reference_max_force_n < 0.02
    assert against_truth.reference_max_force_n > 0.25  # 0.34 N unfiltered, 20 Hz low-pass
    assert against_nominal.rms_force_error_n > 3 * against_truth.rms_force_error_n
    assert against_nominal.rms_moment_error_nm > 3 * against_truth.rms_moment_error_nm
    assert against_nominal.max_force_error_n > 0.25


def test_a_named_set_and_no_lowpass() -> None:
    nominal = load_params()
    series, window = _series(nominal, "unbalanced")
    raw = reaction_mismatch(series, window, "superb", "unbalanced", lowpass_hz=0.0)
    filtered = reaction_mismatch(series, window, "superb", "unbalanced")
    # unfiltered, the whole noise remains (less the window's share); filtered, much less
    assert 0.5 * NOISE_N < raw.rms_moment_error_nm < 1.5 * NOISE_N
    assert filtered.rms_moment_error_nm < 0.5 * raw.rms_moment_error_nm
    assert filtered.measured_max_force_n == pytest.approx(filtered.reference_max_force_n,
                                                          rel=0.03)


def test_refuses_a_series_without_a_grid_or_window() -> None:
    series, window = _series(load_params(), "balanced")
    with pytest.raises(KeyError, match="model_t"):
        reaction_mismatch({k: v for k, v in series.items() if k != "model_t"}, window,
                          "superb", "balanced")
    with pytest.raises(ValueError, match="grid points"):
        reaction_mismatch(series, (10.0, 11.0), "superb", "balanced")

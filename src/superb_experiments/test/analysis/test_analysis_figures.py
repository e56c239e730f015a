"""Per-run figures from the load-cell bins (pure numpy; the bag-level figures are tested in
test_analysis_runs.py)."""

from __future__ import annotations

import numpy as np
import pytest
from superb_experiments.analysis.figures import measured_series, reaction_figures
from superb_experiments.analysis.streams import BinnedSeries

FIELDS = {"sfx": "sum", "sfy": "sum", "smz": "sum", "fmax": "max", "mmax": "max",
          "f2": "sum", "m2": "sum", "ffmax": "max", "fmmax": "max"}


def _bins(t: np.ndarray, fx: np.ndarray, fy: np.ndarray, mz: np.ndarray) -> BinnedSeries:
    b = BinnedSeries(1e-3, FIELDS)
    f, m = np.hypot(fx, fy), np.abs(mz)
    b.add(t, {"sfx": fx, "sfy": fy, "smz": mz, "fmax": f, "mmax": m, "f2": f * f, "m2": m * m,
              "ffmax": 0.5 * f, "fmmax": 0.5 * m})
    return b


def test_reaction_figures_are_those_of_the_window() -> None:
    t = np.arange(0.0, 1.0, 1e-4)
    fx = np.where((t > 0.2) & (t < 0.3), 3.0, 0.0)   # 3 N inside the window
    fy = np.where((t > 0.2) & (t < 0.3), 4.0, 0.0)
    mz = np.where(t > 0.8, -2.0, np.where((t > 0.25) & (t < 0.26), -1.0, 0.0))  # -2 outside
    fx[9000] = 50.0                                   # a spike outside the window
    r = reaction_figures(_bins(t, fx, fy, mz), (0.1, 0.5), filtered=True)
    assert r.max_force_raw_n == pytest.approx(5.0) and 0.2 <= r.t_max_force_s <= 0.201
    assert r.max_moment_raw_nm == pytest.approx(1.0) and 0.25 <= r.t_max_moment_s <= 0.251
    inside = (t >= 0.1) & (t < 0.501)                 # whole bins touching the window
    assert r.rms_force_n == pytest.approx(np.sqrt(np.mean((fx * fx + fy * fy)[inside])),
                                          rel=1e-6)
    assert r.rms_moment_nm == pytest.approx(np.sqrt(np.mean((mz * mz)[inside])), rel=1e-6)
    assert (r.max_force_filtered_n, r.max_moment_filtered_nm) == pytest.approx((2.5, 0.5))
    unfiltered = reaction_figures(_bins(t, fx, fy, mz), (0.1, 0.5), filtered=False)
    assert unfiltered.max_force_filtered_n is None
    with pytest.raises(ValueError, match="no load-cell samples inside"):
        reaction_figures(_bins(t, fx, fy, mz), (2.0, 3.0), filtered=False)


def test_measured_series_are_bin_means_of_the_bins_with_samples() -> None:
    t = np.concatenate((np.arange(0.0, 0.01, 1e-4), np.arange(0.02, 0.03, 1e-4)))  # a gap
    fx = np.sin(2 * np.pi * 50 * t)
    s = measured_series(_bins(t, fx, 2 * fx, -fx))
    assert s["t"].size == 20 and np.all(np.diff(s["t"]) > 0)  # the 10 empty bins left out
    assert s["t"][:2] == pytest.approx([0.0005, 0.0015])
    assert s["fx"][0] == pytest.approx(np.mean(fx[:10]))
    assert s["fy"] == pytest.approx(2 * s["fx"]) and s["mz"] == pytest.approx(-s["fx"])

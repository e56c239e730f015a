"""Bounded-memory stream helpers: segmented zero-phase filter and binned reductions."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal
from superb_experiments.analysis.streams import BinnedSeries, SegmentedFiltFilt


def test_segmented_filtfilt_equals_whole_signal() -> None:
    rng = np.random.default_rng(3)
    fs = 10_000.0
    n = 100_000
    x = np.cumsum(rng.normal(size=(n, 3)), axis=0) + rng.normal(size=(n, 3))
    t = np.arange(n) / fs
    lp = SegmentedFiltFilt(50.0, fs)
    out = []
    for a in range(0, n, 7_000):  # uneven chunks, one shorter than the overlap at the end
        out.extend(lp.push(t[a:a + 7_000], x[a:a + 7_000]))
    out.extend(lp.finish())
    tt = np.concatenate([o[0] for o in out])
    y = np.concatenate([o[1] for o in out])
    assert np.array_equal(tt, t)
    ref = signal.sosfiltfilt(signal.butter(4, 50.0, fs=fs, output="sos"), x, axis=0)
    mid = slice(2000, n - 2000)  # the ends differ only by the padding method
    assert np.max(np.abs(y[mid] - ref[mid])) < 1e-6 * np.max(np.abs(ref))


def test_binned_series_coarsens_without_losing_extremes() -> None:
    b = BinnedSeries(1e-3, {"mx": "max", "s": "sum"}, capacity=64)
    t = np.arange(0, 1.0, 1e-4)
    v = np.sin(2 * np.pi * 3 * t)
    v[7777] = 5.0
    for a in range(0, t.size, 1000):
        b.add(t[a:a + 1000], {"mx": v[a:a + 1000], "s": v[a:a + 1000]})
    assert b.dt == pytest.approx(1e-3 * 16)  # 1000 bins squeezed into 64
    assert b.get("count").sum() == t.size
    assert b.get("mx").max() == 5.0
    assert b.get("s").sum() == pytest.approx(v.sum())
    assert b.nbytes() == 3 * 64 * 8

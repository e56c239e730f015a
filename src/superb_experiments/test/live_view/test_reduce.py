"""The display reduction of the load cells: windows on the samples' own times, min/max/mean
of each, whatever the block boundaries."""

from __future__ import annotations

import numpy as np
import pytest
from superb_experiments.live_view.reduce import WrenchReducer

RATE = 10_000.0  # Hz, the DAQ
T0 = 1_700_000_000 * 10**9 + 3_000_000  # ns, a stamp 3 ms into a second


def stream(n: int, seed: int = 1) -> np.ndarray:
    """n samples of Fx, Fy, Mz (float32 as in LoadCellBlock), with a one-sample spike."""
    rng = np.random.default_rng(seed)
    values = rng.normal(0.0, 1.0, (n, 3)).astype(np.float32)
    values[n // 3, 0] = 250.0  # an impact: must survive the reduction
    return values


def feed(reducer: WrenchReducer, values: np.ndarray, sizes: list[int]) -> list:
    spans, start = [], 0
    for size in sizes:
        part = values[start:start + size]
        stamp = T0 + round(start * 1e9 / RATE)
        spans += reducer.add(stamp, RATE, part[:, 0], part[:, 1], part[:, 2])
        start += size
    assert start == len(values)
    return spans


def test_windows_hold_min_max_mean_of_their_samples() -> None:
    values = stream(2000)
    spans = feed(WrenchReducer(50.0), values, [100] * 20)
    times = T0 + np.round(np.arange(2000) * 1e9 / RATE).astype(np.int64)
    period = 20_000_000
    # 2000 samples from 3 ms: windows [0, 20) ms ... the one holding the last sample stays open
    assert [s.start_ns for s in spans] == [T0 - 3_000_000 + k * period for k in range(10)]
    for span in spans:
        inside = (times >= span.start_ns) & (times < span.start_ns + period)
        assert span.count == inside.sum()
        np.testing.assert_array_equal(span.minimum, values[inside].min(axis=0))
        np.testing.assert_array_equal(span.maximum, values[inside].max(axis=0))
        np.testing.assert_allclose(span.mean, values[inside].astype(np.float64).mean(axis=0),
                                   rtol=1e-12, atol=1e-12)
    assert spans[0].count == 170  # the first window starts 3 ms before the first sample
    assert max(s.maximum[0] for s in spans) == 250.0  # the spike is kept


def test_block_boundaries_do_not_change_the_windows() -> None:
    values = stream(3000, seed=2)
    even = feed(WrenchReducer(30.0), values, [100] * 30)
    ragged = feed(WrenchReducer(30.0), values, [1, 99, 457, 3, 1000, 640, 800])
    assert len(even) == len(ragged) > 0
    for a, b in zip(even, ragged, strict=True):
        assert (a.start_ns, a.count) == (b.start_ns, b.count)
        np.testing.assert_array_equal(a.minimum, b.minimum)
        np.testing.assert_array_equal(a.maximum, b.maximum)
        np.testing.assert_allclose(a.mean, b.mean, rtol=1e-12)


def test_a_step_back_in_time_closes_the_window_instead_of_merging() -> None:
    reducer = WrenchReducer(100.0)
    ones = np.ones(50)
    assert reducer.add(T0, RATE, ones, ones, ones) == []
    # the DAQ restarted: samples dated before the open window
    spans = reducer.add(T0 - 10**9, RATE, -ones, -ones, -ones)
    assert len(spans) == 1 and spans[0].count == 50
    np.testing.assert_array_equal(spans[0].maximum, [1.0, 1.0, 1.0])
    (rest,) = reducer.flush()
    assert rest.count == 50 and rest.start_ns < spans[0].start_ns
    np.testing.assert_array_equal(rest.minimum, [-1.0, -1.0, -1.0])
    assert reducer.flush() == []


def test_empty_blocks_and_bad_rates() -> None:
    reducer = WrenchReducer(50.0)
    assert reducer.add(T0, RATE, [], [], []) == []
    assert reducer.flush() == []
    for rate in (0.0, -5.0, float("nan")):
        with pytest.raises(ValueError, match="positive"):
            WrenchReducer(rate)
    with pytest.raises(ValueError, match="sample_rate"):
        reducer.add(T0, 0.0, [1.0], [1.0], [1.0])

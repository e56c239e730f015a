"""The display reduction of the load cells: windows on the DAQ's sample counter, min/max/mean
of each, whatever the block boundaries and the jitter of the blocks' stamps."""

from __future__ import annotations

import numpy as np
import pytest
from superb_experiments.live_view.reduce import WrenchReducer

RATE = 10_000.0  # Hz, the DAQ
T0 = 1_700_000_000 * 10**9 + 3_000_000  # ns, the first sample's stamp
I0 = 1_234_530  # the first sample's DAQ index: 130 samples into a 200-sample window


def stream(n: int, seed: int = 1) -> np.ndarray:
    """n samples of Fx, Fy, Mz (float32 as in LoadCellBlock), with a one-sample spike."""
    rng = np.random.default_rng(seed)
    values = rng.normal(0.0, 1.0, (n, 3)).astype(np.float32)
    values[n // 3, 0] = 250.0  # an impact: must survive the reduction
    return values


def feed(reducer: WrenchReducer, values: np.ndarray, sizes: list[int],
         jitter_ns: int = 0) -> list:
    """The samples in blocks of ``sizes``, each block's stamp off by up to ``jitter_ns``."""
    rng = np.random.default_rng(7)
    spans, start = [], 0
    for size in sizes:
        part = values[start:start + size]
        stamp = T0 + round(start * 1e9 / RATE) + int(rng.integers(-jitter_ns, jitter_ns + 1))
        spans += reducer.add(I0 + start, stamp, RATE, part.T)
        start += size
    assert start == len(values)
    return spans


def test_windows_hold_min_max_mean_of_their_samples() -> None:
    values = stream(2000)
    spans = feed(WrenchReducer(50.0), values, [100] * 20)
    index = I0 + np.arange(2000)
    # windows of 200 samples on the counter; the one holding the last sample stays open
    assert [s.first_index for s in spans] == [I0] + [(I0 // 200 + k) * 200 for k in range(1, 10)]
    assert spans[0].count == 70 and all(s.count == 200 for s in spans[1:])
    for span in spans:
        inside = (index >= span.first_index) & (index < span.first_index + span.count)
        assert span.stamp_ns == T0 + round((span.first_index - I0) * 1e9 / RATE)
        np.testing.assert_array_equal(span.minimum, values[inside].min(axis=0))
        np.testing.assert_array_equal(span.maximum, values[inside].max(axis=0))
        np.testing.assert_allclose(span.mean, values[inside].astype(np.float64).mean(axis=0),
                                   rtol=1e-12, atol=1e-12)
    assert max(s.maximum[0] for s in spans) == 250.0  # the spike is kept


def test_block_boundaries_and_stamp_jitter_do_not_change_the_windows() -> None:
    values = stream(3000, seed=2)
    even = feed(WrenchReducer(30.0), values, [100] * 30)
    ragged = feed(WrenchReducer(30.0), values, [1, 99, 457, 3, 1000, 640, 800], jitter_ns=40_000)
    assert len(even) == len(ragged) > 0
    for a, b in zip(even, ragged, strict=True):
        assert (a.first_index, a.count) == (b.first_index, b.count)
        assert abs(a.stamp_ns - b.stamp_ns) <= 40_000
        np.testing.assert_array_equal(a.minimum, b.minimum)
        np.testing.assert_array_equal(a.maximum, b.maximum)
        np.testing.assert_allclose(a.mean, b.mean, rtol=1e-12)


def test_a_restart_of_the_counter_closes_the_window_instead_of_merging() -> None:
    reducer = WrenchReducer(100.0)
    ones = np.ones((3, 50))
    assert reducer.add(5000, T0, RATE, ones) == []
    spans = reducer.add(0, T0 + 10**7, RATE, -ones)  # the DAQ restarted
    assert len(spans) == 1 and (spans[0].first_index, spans[0].count) == (5000, 50)
    np.testing.assert_array_equal(spans[0].maximum, [1.0, 1.0, 1.0])
    (rest,) = reducer.flush()
    assert (rest.first_index, rest.count, rest.stamp_ns) == (0, 50, T0 + 10**7)
    np.testing.assert_array_equal(rest.minimum, [-1.0, -1.0, -1.0])
    assert reducer.flush() == []


def test_a_new_sample_rate_changes_the_window_length() -> None:
    reducer = WrenchReducer(100.0)
    assert reducer.window_length(RATE) == 100 and reducer.window_length(20.0) == 1
    ones = np.ones((3, 30))
    assert reducer.add(0, T0, RATE, ones) == []
    # 5 kHz: windows of 50 samples; the 10 kHz window closes, then samples 30..49 fill one
    spans = reducer.add(30, T0 + 3_000_000, 5000.0, ones)
    assert [(s.first_index, s.count) for s in spans] == [(0, 30), (30, 20)]
    assert reducer.add(60, T0, 5000.0, np.ones((3, 40))) == []  # 50..99 open
    spans = reducer.add(100, T0, 5000.0, ones)
    assert [(s.first_index, s.count) for s in spans] == [(50, 50)]


def test_empty_blocks_and_bad_rates() -> None:
    reducer = WrenchReducer(50.0)
    assert reducer.add(0, T0, RATE, np.zeros((3, 0))) == []
    assert reducer.flush() == []
    with pytest.raises(ValueError, match=r"\(3, n\)"):
        reducer.add(0, T0, RATE, np.ones((2, 10)))
    for rate in (0.0, -5.0, float("nan")):
        with pytest.raises(ValueError, match="positive"):
            WrenchReducer(rate)
    with pytest.raises(ValueError, match="sample_rate"):
        reducer.add(0, T0, 0.0, [[1.0], [1.0], [1.0]])


def test_a_window_is_tared_when_every_sample_of_it_is() -> None:
    reducer = WrenchReducer(50.0)  # windows of 200 samples
    ones = np.ones((3, 100))
    tares = [False, False, False, True, True, True, False, True]
    spans = []
    for k, tared in enumerate(tares):
        spans += reducer.add(k * 100, T0 + k * 10**7, RATE, ones, tared)
    spans += reducer.flush()
    # windows: blocks (0, 1), (2, 3): tared at block 3, (4, 5), (6, 7): the tare lost again
    assert [(s.first_index, s.tared) for s in spans] == [
        (0, False), (200, False), (400, True), (600, False)]
    (half,) = WrenchReducer(50.0).add(50, T0, RATE, np.ones((3, 200)), True)  # one block, 2 windows
    assert (half.first_index, half.count, half.tared) == (50, 150, True)

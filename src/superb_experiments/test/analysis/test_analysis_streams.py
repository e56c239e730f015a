"""The run's streams in bounded memory: segmented zero-phase filter, binned reductions, and the
load-cell and joint-state streams."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy import signal
from superb_experiments.analysis.bagsource import BLOCK_TYPE, JOINT_TYPE, BagError, typestore
from superb_experiments.analysis.options import AnalysisOptions
from superb_experiments.analysis.streams import (
    BinnedSeries,
    JointStream,
    LoadCellStream,
    SegmentedFiltFilt,
)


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


# --- the run's streams, fed real superb_msgs / sensor_msgs message objects -------------------
T0_NS = 1_700_000_000_000_000_000


def _header(ns: int) -> object:
    t = typestore().types
    return t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](
        sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000), frame_id="")


def _block(first: int, n: int, ns: int, gap_before: int = 0, fs: float = 10_000.0,
           fx: float = 1.0) -> object:
    z = np.zeros(n, np.float32)
    return typestore().types[BLOCK_TYPE](
        header=_header(ns), first_sample_index=first, sample_rate=fs, sample_count=n,
        gap_before=gap_before, tared=False, raw_counts=np.zeros(3 * n, np.int32),
        cell_forces=np.zeros(3 * n, np.float32), fx=z + fx, fy=z, mz=z,
        saturation=np.zeros(n, np.uint8))


def _joints(ns: int, names: list[str], pos: list[float], vel: list[float]) -> object:
    return typestore().types[JOINT_TYPE](header=_header(ns), name=names,
                                         position=np.asarray(pos, float),
                                         velocity=np.asarray(vel, float),
                                         effort=np.zeros(0))


def test_load_cell_stream_counts_gaps_and_tares(tmp_path: Path) -> None:
    lc = LoadCellStream(tmp_path, AnalysisOptions(tare_s=0.01, segment=256))
    lc.add(_block(0, 100, T0_NS, fx=2.0))
    lc.add(_block(100, 100, T0_NS + 10_000_000, fx=2.0))
    lc.add(_block(250, 100, T0_NS + 25_000_000, gap_before=50, fx=5.0))   # flagged by the DAQ
    lc.add(_block(400, 100, T0_NS + 40_000_000, fx=5.0))                  # 50 lost unflagged
    lc.finish()
    assert (lc.samples, lc.lost, lc.gaps, lc.unflagged) == (400, 100, 2, 1)
    assert lc.tare == pytest.approx((2.0, 0.0, 0.0))  # mean of the first 0.01 s (100 samples)
    assert lc.first_t == 0.0 and lc.last_t == pytest.approx(0.0499)
    assert lc.bins.get("fmax").max() == pytest.approx(3.0)  # 5 N - the 2 N tare
    with pytest.raises(BagError, match="before the end of the previous block"):
        lc.add(_block(450, 100, T0_NS + 45_000_000))


def test_joint_stream_reorders_names_and_spreads_batched_cycles(tmp_path: Path) -> None:
    js = JointStream(tmp_path, "joint_states")
    js.add(_joints(T0_NS, ["actuator_1", "actuator_2"], [0.1, 0.2], [1.0, 2.0]), T0_NS)
    js.add(_joints(T0_NS + 4_000_000, ["actuator_2", "actuator_1"], [0.4, 0.3], [4.0, 3.0]),
           T0_NS)
    t, q, qd, eff = js.arrays(T0_NS)
    assert t == pytest.approx([0.0, 0.004])
    assert q.tolist() == [[0.1, 0.2], [0.3, 0.4]] and qd.tolist() == [[1.0, 2.0], [3.0, 4.0]]
    assert np.isnan(eff).all()  # no effort recorded
    sp = JointStream(tmp_path, "drive/setpoints", rate=1000.0)  # 3 cycles per message
    sp.add(_joints(T0_NS + 1_000_000, ["actuator_1", "actuator_2"],
                   [0.0, 1.0, 0.1, 1.1, 0.2, 1.2], []), T0_NS)
    t, q, qd, _ = sp.arrays(T0_NS)
    assert t == pytest.approx([0.001, 0.002, 0.003])
    assert q[:, 1] == pytest.approx([1.0, 1.1, 1.2]) and np.isnan(qd).all()
    with pytest.raises(BagError, match="without joint names"):
        js.add(_joints(T0_NS, ["a", "b"], [0.0, 0.0], []), T0_NS)

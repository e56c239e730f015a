"""Unit tests of the load-cell core: frames, counter, calibration, tare, mapping, clock, blocks."""

from __future__ import annotations

from pathlib import Path

import can
import numpy as np
import pytest
from superb_drivers.loadcell.calibration import (
    CalibrationError,
    calibration_from_dict,
    default_calibration,
    load_calibration,
)
from superb_drivers.loadcell.clock import ClockMapper
from superb_drivers.loadcell.counter import CounterTracker
from superb_drivers.loadcell.frames import (
    COUNTER_MODULUS,
    FRAME_BYTES,
    INT24_MAX,
    INT24_MIN,
    SAMPLES_PER_FRAME,
    FrameError,
    batch_from_messages,
    decode_frames,
    encode_frames,
)
from superb_drivers.loadcell.pipeline import LoadCellPipeline
from superb_drivers.loadcell.tare import TareEstimator

CONFIG = Path(__file__).resolve().parents[2] / "config" / "loadcells.yaml"
AID = 0x0A0


def frames_for(first: int, n_frames: int, rng: np.random.Generator | None = None,
               t0: float = 100.0, rate: float = 10000.0) -> tuple[np.ndarray, np.ndarray]:
    rng = rng or np.random.default_rng(0)
    raw = rng.integers(-5000, 5000, size=(n_frames, SAMPLES_PER_FRAME, 3))
    data = encode_frames(first + SAMPLES_PER_FRAME * np.arange(n_frames), raw)
    return data, raw


def messages(data: np.ndarray, t0: float = 100.0, rate: float = 10000.0) -> list[can.Message]:
    return [can.Message(arbitration_id=AID, is_extended_id=False, is_fd=True, data=bytes(row),
                        timestamp=t0 + (i + 1) * SAMPLES_PER_FRAME / rate)
            for i, row in enumerate(data)]


# --- frames ------------------------------------------------------------------------------------
def test_frame_round_trip_with_extreme_values_and_layout() -> None:
    raw = np.array([[[INT24_MIN, INT24_MAX, -1]] * SAMPLES_PER_FRAME])
    data = encode_frames([0x12345678], raw, status=5)
    assert data.shape == (1, FRAME_BYTES)
    assert bytes(data[0, 0:4]) == bytes.fromhex("78563412")  # little-endian counter
    assert data[0, 4] == SAMPLES_PER_FRAME and data[0, 5] == 5
    assert bytes(data[0, 6:9]) == bytes.fromhex("000080")  # -2^23 as int24 LE
    f = decode_frames(data)
    assert f.counter[0] == 0x12345678
    np.testing.assert_array_equal(f.raw, raw)


def test_encode_rejects_out_of_range_counts() -> None:
    with pytest.raises(FrameError):
        encode_frames([0], np.full((1, SAMPLES_PER_FRAME, 3), INT24_MAX + 1))


def test_batch_drops_malformed_frames_with_reasons_and_keeps_good_ones() -> None:
    data, raw = frames_for(0, 3)
    good = messages(data)
    bad_version = bytearray(data[0].tobytes())
    bad_version[60] = 9
    bad_count = bytearray(data[0].tobytes())
    bad_count[4] = 0
    msgs = [
        good[0],
        can.Message(arbitration_id=AID, is_fd=True, is_extended_id=False, data=bytes(32)),
        can.Message(arbitration_id=AID, is_fd=False, is_extended_id=False, data=bytes(8)),
        can.Message(arbitration_id=AID, is_fd=True, is_extended_id=False, data=bad_version),
        can.Message(arbitration_id=AID, is_fd=True, is_extended_id=False, data=bad_count),
        can.Message(arbitration_id=0x123, is_fd=True, is_extended_id=False, data=bytes(64)),
        good[1],
        good[2],
    ]
    batch = batch_from_messages(msgs, AID)
    assert len(batch.frames) == 3
    np.testing.assert_array_equal(batch.frames.raw, raw)
    assert batch.rejected == {"bad_length": 1, "not_can_fd": 1, "bad_layout_version": 1,
                              "bad_sample_count": 1}
    assert batch.foreign == 1


# --- counter -----------------------------------------------------------------------------------
def test_counter_wraps_without_gap() -> None:
    start = COUNTER_MODULUS - 4 * SAMPLES_PER_FRAME
    data, _ = frames_for(start, 10)
    tracker = CounterTracker()
    segs = tracker.process(decode_frames(data))
    assert len(segs) == 1 and segs[0].gap_before == 0
    assert segs[0].first_index == start
    assert tracker.next_index == start + 10 * SAMPLES_PER_FRAME  # beyond 2^32: unwrapped
    assert tracker.stats.gaps == 0


def test_counter_gap_is_detected_counted_and_split_also_across_the_wrap() -> None:
    start = COUNTER_MODULUS - 2 * SAMPLES_PER_FRAME
    a, _ = frames_for(start, 3)
    b, _ = frames_for(start + 3 * SAMPLES_PER_FRAME + 37, 2)  # 37 samples lost, after the wrap
    tracker = CounterTracker()
    segs = tracker.process(decode_frames(np.vstack([a, b])))
    assert [s.gap_before for s in segs] == [0, 37]
    assert segs[1].first_index == start + 3 * SAMPLES_PER_FRAME + 37
    assert tracker.stats.gaps == 1 and tracker.stats.missing_samples == 37


def test_gap_between_batches_and_stale_frame_dropped() -> None:
    data, _ = frames_for(600, 4)
    tracker = CounterTracker()
    tracker.process(decode_frames(data[:2]))
    segs = tracker.process(decode_frames(data[1:2]))  # duplicate (backwards): dropped
    assert segs == []
    segs = tracker.process(decode_frames(data[3:4]))  # frame 2 lost: gap of one frame
    assert segs[0].gap_before == SAMPLES_PER_FRAME
    assert tracker.stats.stale_frames == 0  # still pending as a possible restart
    assert tracker.stats.gaps == 1


def test_counter_restart_resyncs_with_a_reported_gap() -> None:
    data, _ = frames_for(10_000, 3)
    restart, _ = frames_for(0, 6)
    tracker = CounterTracker(resync_after=5)
    tracker.process(decode_frames(data))
    segs = tracker.process(decode_frames(restart), predict_index=lambda t: 20_000)
    assert tracker.stats.resyncs == 1
    assert segs[0].first_index == 20_000 and segs[0].gap_before == 20_000 - 10_018
    assert segs[-1].first_index + SAMPLES_PER_FRAME == tracker.next_index
    more, _ = frames_for(6 * SAMPLES_PER_FRAME, 1)
    seg = tracker.process(decode_frames(more))
    assert seg[0].gap_before == 0  # continues contiguously after the resync


# --- calibration, saturation, mapping ----------------------------------------------------------
def test_calibration_file_matches_default_and_forces() -> None:
    cal = load_calibration(CONFIG)
    assert cal == default_calibration()
    raw = np.array([[100_000, -200_000, 0]])
    np.testing.assert_allclose(cal.forces(raw), [[1.0, -2.0, 0.0]])


def test_calibration_offset_sensitivity_and_bad_files() -> None:
    d = {"loadcells": {"cells": [
        {"name": "y", "axis": "y", "position": [0, 0], "sensitivity": 2e-5, "offset_counts": 1000},
        {"name": "a", "axis": "x", "position": [0, -0.13], "sensitivity": -1e-5},
        {"name": "b", "axis": "x", "position": [0, 0.13], "sensitivity": 1e-5},
    ]}}
    cal = calibration_from_dict(d)
    np.testing.assert_allclose(cal.forces([[1000 + 50_000, 100_000, 100_000]]), [[1.0, -1.0, 1.0]])
    d["loadcells"]["cells"][2]["axis"] = "y"
    with pytest.raises(CalibrationError):
        calibration_from_dict(d)  # no Mz any more: refused
    d["loadcells"]["cells"] = d["loadcells"]["cells"][:2]
    with pytest.raises(CalibrationError):
        calibration_from_dict(d)


def test_wrench_mapping_and_sign_convention() -> None:
    cal = default_calibration()
    cells = np.array([[3.0, 1.0, 2.0]])  # y, x_neg, x_pos
    fx, fy, mz = cal.wrench(cells)[0]
    assert fx == pytest.approx(3.0) and fy == pytest.approx(3.0)
    assert mz == pytest.approx(0.13 * (1.0 - 2.0))  # x cell at +y pushing +x: negative Mz
    w = np.array([[1.5, -2.0, 0.4]])
    np.testing.assert_allclose(cal.wrench(cal.cells_from_wrench(w)), w, atol=1e-12)


def test_saturation_flags_per_cell_and_never_clips() -> None:
    cal = default_calibration()
    at_range = round(44.5 / 1e-5)
    raw = np.array([[0, 0, 0], [at_range, 0, 0], [0, -at_range - 10, 0], [0, 0, INT24_MAX],
                    [at_range - 1000, 0, 0]])
    sat = cal.saturation(raw)
    assert list(sat) == [0, 1, 2, 4, 0]
    assert cal.forces(raw)[2, 1] < -44.5  # reported as measured


# --- tare --------------------------------------------------------------------------------------
def _tare_with(forces: np.ndarray, rate: float = 1000.0, sat: np.ndarray | None = None,
               first: int = 0) -> TareEstimator:
    t = TareEstimator(rate, history_s=2.0)
    t.push(first, forces, np.zeros(len(forces), np.uint8) if sat is None else sat)
    return t


def test_tare_averages_the_window_at_rest() -> None:
    rng = np.random.default_rng(1)
    f = np.array([1.0, -0.5, 0.25]) + 0.05 * rng.standard_normal((1000, 3))
    t = _tare_with(f)
    r = t.tare(0.5)
    assert r.success and r.samples_used == 500
    np.testing.assert_allclose(r.offsets, f[-500:].mean(axis=0))
    assert t.tared


def test_tare_refuses_while_moving_gaps_saturation_or_too_short() -> None:
    n = 1000
    moving = np.zeros((n, 3))
    moving[:, 1] = 3.0 * np.sin(np.linspace(0, 6 * np.pi, n))
    r = _tare_with(moving).tare(0.5)
    assert not r.success and "moves" in r.message
    r = _tare_with(np.zeros((n, 3))).tare(0.5, moving=True, why_moving="joint velocity 1 rad/s")
    assert not r.success and "joint velocity" in r.message
    sat = np.zeros(n, np.uint8)
    sat[-3] = 2
    r = _tare_with(np.zeros((n, 3)), sat=sat).tare(0.5)
    assert not r.success and "saturated" in r.message
    t = _tare_with(np.zeros((300, 3)))
    t.push(400, np.zeros((300, 3)), np.zeros(300, np.uint8))  # 100 samples missing
    r = t.tare(0.5)
    assert not r.success and "gap" in r.message
    r = _tare_with(np.zeros((100, 3))).tare(0.5)
    assert not r.success and "only 100" in r.message
    t = _tare_with(np.zeros((n, 3)))
    assert not t.tared and np.all(t.offsets == 0)


# --- clock -------------------------------------------------------------------------------------
def test_clock_mapping_estimates_drift_and_stays_monotonic() -> None:
    rate, ppm = 10000.0, 30.0
    f_true = rate * (1 + ppm * 1e-6)
    rng = np.random.default_rng(2)
    clock = ClockMapper(rate)
    t0 = 1000.0
    stamps = []
    for k in range(0, 40 * 10000, 600):  # 40 s in batches of 100 frames
        ends = k + SAMPLES_PER_FRAME * (np.arange(100) + 1)
        rx = t0 + (ends - 1) / f_true + 3e-4 + rng.exponential(3e-4, 100)
        rx[::7] += 0.004  # occasional late frames
        clock.observe(ends, rx)
        for blk in range(k, k + 600, 100):
            clock.advance(blk)
            stamps.append((blk, clock.time_of(blk)))
    idx = np.array([s[0] for s in stamps])
    st = np.array([s[1] for s in stamps])
    assert np.all(np.diff(st) > 0)
    assert clock.drift_ppm() == pytest.approx(ppm, abs=3.0)
    true = t0 + idx / f_true
    late = idx > 20 * 10000
    err = st[late] - true[late]
    assert np.all(np.abs(err) < 1e-3), err.max()  # within the minimum latency band
    spacing = np.diff(st[late]) / 100.0
    np.testing.assert_allclose(spacing, 1 / f_true, rtol=1.1e-3)  # bounded slew


# --- pipeline ----------------------------------------------------------------------------------
def test_pipeline_blocks_are_contiguous_and_a_gap_closes_the_block() -> None:
    cal = default_calibration()
    p = LoadCellPipeline(cal, block_size=100)
    data, raw = frames_for(0, 50)  # 300 samples
    blocks = p.process(batch_from_messages(messages(data), AID))
    assert [b.first_index for b in blocks] == [0, 100, 200]
    np.testing.assert_array_equal(np.concatenate([b.raw for b in blocks]), raw.reshape(-1, 3))
    after, _ = frames_for(300 + 11, 2)
    blocks = p.process(batch_from_messages(messages(after, t0=100.03), AID))
    assert blocks == []  # 12 samples pending
    blocks = p.flush()
    assert len(blocks) == 1 and blocks[0].gap_before == 11 and blocks[0].first_index == 311
    b = blocks[0]
    np.testing.assert_allclose(b.wrench, cal.wrench(cal.forces(b.raw)), rtol=1e-6, atol=1e-6)

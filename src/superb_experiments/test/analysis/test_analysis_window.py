"""Motion / analysis windows and the joint-state time axis (pure numpy, no bags)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal
from superb_experiments.analysis.options import AnalysisOptions
from superb_experiments.analysis.window import analysis_window, motion_time, motion_window

OPTS = AnalysisOptions()  # pre_s 0.05, post_s 0.3


def test_window_is_the_motion_widened_and_clipped() -> None:
    win, notes = analysis_window((1.0, 1.2), (0.0, 3.0), OPTS)
    assert win == pytest.approx((0.95, 1.5)) and notes == []
    win, _ = analysis_window((0.02, 1.2), (0.0, 1.3), OPTS)
    assert win == pytest.approx((0.0, 1.3))


def test_motion_after_the_load_cells_stopped_is_a_clear_error() -> None:
    # the case of the earlier "no load-cell samples inside the motion window (2.2556, 2.1598)"
    with pytest.raises(ValueError, match="outside the load-cell recording"):
        analysis_window((2.3056, 2.6), (0.0, 2.1598), OPTS)
    with pytest.raises(ValueError, match="outside the load-cell recording"):
        analysis_window((0.1, 0.2), (0.6, 3.0), OPTS)  # load cells started after the motion


def test_partial_overlap_is_clipped_and_noted() -> None:
    win, notes = analysis_window((2.0, 2.4), (0.0, 2.1598), OPTS)
    assert win == pytest.approx((1.95, 2.1598))
    assert len(notes) == 1 and "partly inside" in notes[0]


def test_no_motion_and_bad_input() -> None:
    win, notes = analysis_window(None, (0.1, 2.0), OPTS)
    assert win == (0.1, 2.0) and "no motion" in notes[0]
    with pytest.raises(ValueError, match="inverted"):
        analysis_window((1.2, 1.0), (0.0, 3.0), OPTS)
    with pytest.raises(ValueError, match="invalid"):
        analysis_window((1.0, 1.2), (2.0, 1.0), OPTS)


def test_window_is_never_inverted() -> None:
    rng = np.random.default_rng(7)
    for _ in range(2000):
        m0, m1 = np.sort(rng.uniform(-1.0, 4.0, 2))
        r0, r1 = np.sort(rng.uniform(-1.0, 4.0, 2))
        try:
            (lo, hi), _ = analysis_window((m0, m1), (r0, r1), OPTS)
        except ValueError:
            assert m1 + OPTS.post_s < r0 or m0 - OPTS.pre_s > r1
            continue
        assert r0 <= lo <= hi <= r1


def test_motion_window_of_unsorted_samples_is_ordered() -> None:
    t = np.array([0.5, 0.1, 0.3, 0.2, 0.4])
    qd = np.zeros((5, 2))
    qd[:, 0] = [1.0, 1.0, 0.0, 0.0, 0.0]
    assert motion_window(t, qd, 0, OPTS) == (0.1, 0.5)


def _cycloid(t: np.ndarray, dist: float = 0.6, dur: float = 0.2, t0: float = 0.3
             ) -> tuple[np.ndarray, np.ndarray, float]:
    s = np.clip((t - t0) / dur, 0.0, 1.0)
    q = dist * (s - np.sin(2 * np.pi * s) / (2 * np.pi))
    qd = dist / dur * (1 - np.cos(2 * np.pi * s))
    return q, qd, 2 * np.pi * dist / dur ** 2  # peak qdd


def _qdd_peak(t: np.ndarray, qd: np.ndarray, dt: float = 0.004) -> float:
    g = np.arange(t[0], t[-1], dt)
    v = np.interp(g, t, qd)
    return float(np.max(np.abs(signal.savgol_filter(v, 5, 2, deriv=1, delta=dt))))


def test_motion_time_repairs_bursty_stamps() -> None:
    # samples every 4 ms of mechanism time, stamped like a loaded host: bunched, then late
    rng = np.random.default_rng(3)
    t_true = np.arange(0.0, 0.8, 0.004)
    q1, qd1, peak = _cycloid(t_true)
    q = np.column_stack((np.zeros_like(q1), q1))
    qd = np.column_stack((np.zeros_like(qd1), qd1))
    jitter = np.cumsum(rng.choice([-0.003, 0.0, 0.003], t_true.size))
    stamps = np.maximum.accumulate(t_true + 0.5 * jitter + rng.uniform(0, 0.002, t_true.size))
    # repeated stale states while moving (re-sent feedback) are dropped
    stale = 90
    q = np.insert(q, stale, q[stale - 1], axis=0)
    qd = np.insert(qd, stale, qd[stale - 1], axis=0)
    stamps = np.insert(stamps, stale, stamps[stale - 1] + 0.001)
    raw = motion_time(stamps, q, qd, 1, "stamps")
    fixed = motion_time(stamps, q, qd, 1, "auto")
    assert not raw.retimed and fixed.retimed and fixed.disagreement > 0.1
    assert fixed.keep.size == stamps.size - 1 and stale not in fixed.keep
    assert np.all(np.diff(fixed.t) >= 0)
    err_raw = abs(_qdd_peak(raw.t, qd[raw.keep, 1]) / peak - 1)
    err_fixed = abs(_qdd_peak(fixed.t, qd[fixed.keep, 1]) / peak - 1)
    assert err_raw > 0.1          # the stamps alone mislead the derivative ...
    assert err_fixed < 0.03       # ... the motion's own spacing does not
    # the moving intervals last what they last in the mechanism's time, not on the stamps
    truth = motion_time(np.insert(t_true, stale, t_true[stale - 1]), q, qd, 1, "stamps")
    assert fixed.motion_span_s == pytest.approx(truth.stamp_span_s, rel=0.01)
    assert abs(fixed.stamp_span_s / truth.stamp_span_s - 1) > 0.01  # the stamps disagree


def test_motion_time_keeps_good_stamps() -> None:
    t = np.arange(0.0, 0.8, 0.004)
    q1, qd1, _ = _cycloid(t)
    q = np.column_stack((q1, np.zeros_like(q1)))
    qd = np.column_stack((qd1, np.zeros_like(qd1)))
    jt = motion_time(t + 1e-5 * np.sin(t * 100), q, qd, 0, "auto")
    assert not jt.retimed and jt.disagreement < 0.02
    with pytest.raises(ValueError, match="joint time mode"):
        motion_time(t, q, qd, 0, "clock")


def test_velocities_held_between_drive_updates_are_recognised() -> None:
    """joint_states at 250 Hz of a 1 kHz SYNC: positions of every SYNC, velocities updated at
    every 10th (TPDO2) and held, so 2-3 joint states in a row repeat one velocity; with a fresh
    velocity in every joint state (the earlier mapping) or at rest, nothing is held."""
    from superb_experiments.analysis.window import velocities_held

    sync = np.arange(0, 400) * 1e-3
    q = np.stack([np.zeros_like(sync), 0.2 * (1 - np.cos(np.pi * sync / 0.4))], axis=1)
    qd = np.stack([np.zeros_like(sync), 0.2 * np.pi / 0.4 * np.sin(np.pi * sync / 0.4)], axis=1)
    every4 = slice(0, None, 4)
    held = qd[(np.arange(sync.size) // 10) * 10]
    assert velocities_held(q[every4], held[every4], 1)
    assert not velocities_held(q[every4], qd[every4], 1)
    assert not velocities_held(q[every4] * 0, held[every4] * 0, 1)  # at rest
    # an axis that does not move (actuator 1) says nothing either
    assert not velocities_held(q[every4], held[every4], 0)


def test_positions_are_differentiated_when_velocities_are_held() -> None:
    """The figures of a run use the positions' derivative when the velocities are held: the
    held velocity itself, differentiated, misses the peak acceleration (on the 8 G S-curve of
    drive_tracking.py by 43 % at 1 kHz, 92 % at sim_rig's 500 Hz), the positions' does not."""
    from superb_experiments.analysis.figures import _acceleration, _uniform
    from superb_experiments.analysis.window import velocities_held

    sync = np.arange(0, 400) * 1e-3
    q = np.stack([np.zeros_like(sync), 0.2 * (1 - np.cos(np.pi * sync / 0.2))], axis=1)
    held = np.stack([np.zeros_like(sync),
                     0.2 * np.pi / 0.2 * np.sin(np.pi * sync / 0.2)], axis=1)
    held = held[(np.arange(sync.size) // 10) * 10]
    t, qj, qdj = sync[::4], q[::4], held[::4]
    assert velocities_held(qj, qdj, 1)
    true_peak = 0.2 * (np.pi / 0.2) ** 2
    for qd, good in ((qdj, False), (np.gradient(qj, t, axis=0), True)):
        jt = motion_time(t, qj, qd, 1, "auto")
        dt, _grid, (_q, v) = _uniform(jt.t, qj[jt.keep], qd[jt.keep])
        peak = np.abs(_acceleration(v, dt, OPTS.accel_window_s)[:, 1]).max()
        assert (abs(peak / true_peak - 1) < 0.05) == good, (peak, true_peak, jt.retimed)

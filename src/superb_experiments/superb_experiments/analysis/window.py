"""When the rig moves, and on which time axis its joint states are differentiated.

- :func:`motion_window`: first and last joint state where the moving actuator is faster than
  the motion threshold.
- :func:`analysis_window`: that window widened for the ringing and clipped to the load-cell
  recording (never inverted; a motion outside the recording is a clear error).
- :func:`motion_time`: the joint states' time axis, re-timed from the motion itself where the
  stamps are not the samples' times (docs/analysis.md, "Peak tip acceleration").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from superb_experiments.analysis.options import AnalysisOptions


def motion_window(t: np.ndarray, qd: np.ndarray, k: int,
                  opts: AnalysisOptions) -> tuple[float, float] | None:
    """First and last time |qd_k| exceeds the motion threshold (None: the rig did not move).

    ``t`` need not be sorted (the first and last moving sample in time are taken), so the
    window is never inverted.
    """
    speed = np.abs(qd[:, k])
    peak = float(np.nanmax(speed)) if speed.size else 0.0
    thr = max(opts.motion_fraction * peak, opts.motion_min_rad_s)
    moving = np.flatnonzero(speed > thr)
    if peak <= opts.motion_min_rad_s or moving.size == 0:
        return None
    tm = t[moving]
    return float(np.min(tm)), float(np.max(tm))


def velocities_held(q: np.ndarray, qd: np.ndarray, k: int, moving_fraction: float = 0.05,
                    share: float = 0.3) -> bool:
    """Whether the joint states' velocities of actuator k are held between updates while its
    position is new in every sample: the drives send the velocity (TPDO2) only every 10th SYNC,
    the position (TPDO1) every SYNC (docs/drives.md, "PDO mapping"), so at 250 Hz two or three
    joint states in a row carry one velocity. True when, where k moves (|qd_k| above
    ``moving_fraction`` of its peak), more than ``share`` of the consecutive samples repeat
    the velocity exactly and not the position. Such velocities lag the motion by up to 10-20
    ms: differentiating them, or timing the motion by dq / qd, is wrong (the caller
    differentiates the positions instead)."""
    if q.shape[0] < 3:
        return False
    v = qd[:, k]
    peak = float(np.nanmax(np.abs(v))) if v.size else 0.0
    if not peak > 0:
        return False
    fast = np.abs(v) > moving_fraction * peak
    pairs = fast[1:] & fast[:-1]
    if pairs.sum() < 3:
        return False
    repeated = (v[1:] == v[:-1]) & (q[1:, k] != q[:-1, k])
    return bool(repeated[pairs].mean() > share)


def analysis_window(motion: tuple[float, float] | None, recording: tuple[float, float],
                    opts: AnalysisOptions) -> tuple[tuple[float, float], list[str]]:
    """The analysis window (lo <= hi, inside the load-cell recording) and notes.

    The motion window comes from joint_states, the recording from the load-cell blocks: the two
    streams can end or start apart (load cells stopped, or a recording started late). A motion
    that does not overlap the load-cell recording at all is a :class:`ValueError` naming both
    spans (formerly this produced an inverted window and an obscure error further on).
    """
    first, last = recording
    if not (math.isfinite(first) and math.isfinite(last)) or last < first:
        raise ValueError(f"load-cell recording span ({first:.4f}, {last:.4f}) s is invalid")
    if motion is None:
        return (first, last), ["no motion found in joint_states: the window is the whole "
                               "recording"]
    m0, m1 = motion
    if m1 < m0:
        raise ValueError(f"motion window ({m0:.4f}, {m1:.4f}) s is inverted")
    lo, hi = m0 - opts.pre_s, m1 + opts.post_s
    if hi < first or lo > last:
        raise ValueError(
            f"the motion in joint_states ({m0:.4f} to {m1:.4f} s) lies outside the load-cell "
            f"recording ({first:.4f} to {last:.4f} s, times from the first block's stamp): "
            "the load cells stopped before (or started after) the motion")
    notes = []
    if m0 < first or m1 > last:
        notes.append(f"the motion ({m0:.4f} to {m1:.4f} s) is only partly inside the load-cell "
                     f"recording ({first:.4f} to {last:.4f} s): maxima are of the covered part")
    return (max(first, lo), min(last, hi)), notes


@dataclass
class JointTime:
    """Result of :func:`motion_time`: the time axis used for differentiation."""

    t: np.ndarray            # s, one per kept joint state (non-decreasing)
    keep: np.ndarray         # indices of the joint states kept (stale repeats dropped)
    retimed: bool            # the motion-derived spacing replaced the stamps
    stamp_span_s: float      # moving intervals, by their stamps
    motion_span_s: float     # ... and by dq / mean(qd)
    disagreement: float      # RMS relative difference of the two spacings (moving intervals)


def motion_time(t: np.ndarray, q: np.ndarray, qd: np.ndarray, k: int,
                mode: str = "auto", moving_fraction: float = 0.05,
                tolerance: float = 0.1) -> JointTime:
    """Time axis for differentiating joint states whose stamps may not be their sample times.

    A joint state carries q and qd of one instant, but its stamp is when the host *received* the
    feedback: jittered by milliseconds, and on the simulated rig (SYNC cycles run late and in
    bursts on a loaded host; the plant advances one SYNC period per cycle) stamps 0 to 46 ms
    apart for samples 2 to 12 ms apart in the mechanism's time. Differentiating qd against such
    stamps inflated the peak tip acceleration by up to 45 %.

    Where actuator k moves (|qd_k| > ``moving_fraction`` of its peak at both ends of an
    interval, one sign), the interval's duration follows from the motion itself:
    dt = (q_k[i+1] - q_k[i]) / mean(qd_k[i], qd_k[i+1]) (trapezoidal rule, exact to second
    order for a smooth motion, independent of the stamps). Elsewhere the stamps' spacing is
    kept. Joint states repeating the previous one exactly while moving (a re-sent stale state)
    are dropped. ``mode``: "stamps" (never re-time), "motion" (always), "auto" (re-time when the
    two spacings disagree by more than ``tolerance`` RMS relative, i.e. when the stamps are not
    trustworthy; a real drive's filtered velocity lags its position slightly, so good stamps
    are preferred).
    """
    if mode not in ("auto", "stamps", "motion"):
        raise ValueError(f"joint time mode must be auto, stamps or motion, got {mode!r}")
    n = t.size
    v = qd[:, k]
    peak = float(np.nanmax(np.abs(v))) if n else 0.0
    fast = np.abs(v) > moving_fraction * peak if peak > 0 else np.zeros(n, bool)
    same = np.zeros(n, bool)
    if n > 1:
        same[1:] = np.all(q[1:] == q[:-1], axis=1) & np.all(qd[1:] == qd[:-1], axis=1)
    keep = np.flatnonzero(~(same & fast))
    t, qk, v = t[keep], q[keep, k], v[keep]
    dts = np.diff(t)
    vm = 0.5 * (v[1:] + v[:-1])
    dq = np.diff(qk)
    both = fast[keep][1:] & fast[keep][:-1] & (np.sign(v[1:]) == np.sign(v[:-1]))
    with np.errstate(divide="ignore", invalid="ignore"):
        dtk = np.where(both, dq / np.where(both, vm, 1.0), np.nan)
    use = both & np.isfinite(dtk) & (dtk > 0)
    stamp_span = float(dts[use].sum())
    motion_span = float(dtk[use].sum())
    if use.any():
        ref = np.maximum(dtk[use], 1e-12)
        disagreement = float(np.sqrt(np.mean(((dts[use] - dtk[use]) / ref) ** 2)))
    else:
        disagreement = 0.0
    retime = use.any() and (mode == "motion" or (mode == "auto" and disagreement > tolerance))
    if retime:
        step = np.where(use, dtk, dts)
        t = t[0] + np.concatenate(([0.0], np.cumsum(step)))
    return JointTime(t=t, keep=keep, retimed=bool(retime), stamp_span_s=stamp_span,
                     motion_span_s=motion_span, disagreement=disagreement)

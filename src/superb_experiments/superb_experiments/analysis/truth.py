"""The analysed reactions of a run against a parameter set's own reactions (numpy, no ROS).

The analysis predicts with the nominal model, as on the real rig. On the simulated rig the plant
is built from an as-built overlay (docs/identification.md), so the reactions the load cells saw
are the *as-built* rigid body's, and comparing the analysis with the nominal model would only
check the model against itself. :func:`reaction_mismatch` compares the analysed (recorded, tared)
Fx, Fy, Mz of a run with the reactions a given parameter set -- the overlay's merged set: the
truth of the simulated plant -- computes for the run's *recorded* joint states (the analysis'
re-timed grid q, qd and the Savitzky-Golay qdd, ``RunResult.series``), both through the same
zero-phase low-pass, over the run's analysis window.

Used by the tests to judge the simulated rig against the truth (docs/testing.md); the same
comparison against the nominal set shows how far the nominal model is from it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import signal

from superb_experiments.analysis import model

SERIES_KEYS = ("t", "fx", "fy", "mz", "model_t", "q", "qd", "qdd")


@dataclass(frozen=True)
class ReactionMismatch:
    """Measured minus reference over the analysis window, both low-passed alike (N, N m)."""

    rms_force_error_n: float     # sqrt(mean((Fx_m - Fx_r)^2 + (Fy_m - Fy_r)^2))
    rms_moment_error_nm: float   # sqrt(mean((Mz_m - Mz_r)^2))
    max_force_error_n: float     # max |F_m - F_r| (vector difference)
    max_moment_error_nm: float   # max |Mz_m - Mz_r|
    reference_max_force_n: float   # max |F_r|
    reference_max_moment_nm: float  # max |Mz_r|
    measured_max_force_n: float    # max |F_m| (low-passed)
    measured_max_moment_nm: float  # max |Mz_m| (low-passed)
    samples: int                   # grid points in the window


def _lowpass(x: np.ndarray, fs: float, cutoff_hz: float, order: int) -> np.ndarray:
    if cutoff_hz <= 0.0:
        return x
    if not cutoff_hz < 0.5 * fs:
        raise ValueError(f"low-pass {cutoff_hz:g} Hz is not below the Nyquist rate "
                         f"{0.5 * fs:g} Hz of the series")
    sos = signal.butter(order, cutoff_hz, fs=fs, output="sos")
    return np.asarray(signal.sosfiltfilt(sos, x, axis=0))


def _uniform_lowpass(t: np.ndarray, x: np.ndarray, cutoff_hz: float,
                     order: int) -> tuple[np.ndarray, np.ndarray]:
    """``x`` (n, c) at times ``t`` resampled onto their median spacing and low-passed."""
    dt = float(np.median(np.diff(t)))
    if not dt > 0.0:
        raise ValueError("series times must increase")
    tu = t[0] + dt * np.arange(round((t[-1] - t[0]) / dt) + 1)
    xu = np.column_stack([np.interp(tu, t, x[:, j]) for j in range(x.shape[1])])
    return tu, _lowpass(xu, 1.0 / dt, cutoff_hz, order)


def reaction_mismatch(series: Mapping[str, np.ndarray], window: tuple[float, float],
                      params: Any, build: str, lowpass_hz: float = 20.0,
                      order: int = 4) -> ReactionMismatch:
    """Compare a run's analysed reactions with ``params``' rigid-body reactions of ``build``.

    ``series``: ``RunResult.series`` of a profile run (the 1 ms bin means ``t``, ``fx``, ``fy``,
    ``mz``, tared, on the load cells' time axis; the grid ``model_t`` with its ``q``, ``qd``,
    ``qdd``). ``window``: the run's analysis window (s, the same axis). ``params``: a
    ``superb_kinematics.params.ModelParams`` (e.g. an as-built overlay's merged set) or the
    name of a set. The reference is ``base_reactions(params, q, qd, qdd, build)`` about the
    load-cell reference point; measured and reference are low-passed by the same zero-phase
    Butterworth (``lowpass_hz``, ``order``; 0: none) on uniform grids of their own spacing, then
    the measured is interpolated onto the grid. Raises ``KeyError`` for a series without the
    joint-state grid, ``ValueError`` for a window holding fewer than 8 grid points.
    """
    missing = [k for k in SERIES_KEYS if k not in series]
    if missing:
        raise KeyError(f"series lacks {missing} (a profile run with a model grid is needed)")
    p = model.params(params) if isinstance(params, str) else params
    grid = np.asarray(series["model_t"], dtype=float)
    q, qd, qdd = (np.asarray(series[k], dtype=float) for k in ("q", "qd", "qdd"))
    ref = np.column_stack(model.base_reactions(p, q, qd, qdd, build))
    tg, ref_f = _uniform_lowpass(grid, ref, lowpass_hz, order)
    ref_f = np.column_stack([np.interp(grid, tg, ref_f[:, j]) for j in range(3)])
    tm = np.asarray(series["t"], dtype=float)
    meas = np.column_stack([np.asarray(series[c], dtype=float) for c in ("fx", "fy", "mz")])
    tu, meas_f = _uniform_lowpass(tm, meas, lowpass_hz, order)
    meas_g = np.column_stack([np.interp(grid, tu, meas_f[:, j]) for j in range(3)])
    lo, hi = window
    sel = (grid >= max(lo, tm[0])) & (grid <= min(hi, tm[-1]))
    n = int(np.count_nonzero(sel))
    if n < 8:
        raise ValueError(f"only {n} grid points in the window {lo:.3f}..{hi:.3f} s")
    d = (meas_g - ref_f)[sel]
    df = np.hypot(d[:, 0], d[:, 1])
    return ReactionMismatch(
        rms_force_error_n=float(np.sqrt(np.mean(df ** 2))),
        rms_moment_error_nm=float(np.sqrt(np.mean(d[:, 2] ** 2))),
        max_force_error_n=float(np.max(df)),
        max_moment_error_nm=float(np.max(np.abs(d[:, 2]))),
        reference_max_force_n=float(np.max(np.hypot(ref_f[sel, 0], ref_f[sel, 1]))),
        reference_max_moment_nm=float(np.max(np.abs(ref_f[sel, 2]))),
        measured_max_force_n=float(np.max(np.hypot(meas_g[sel, 0], meas_g[sel, 1]))),
        measured_max_moment_nm=float(np.max(np.abs(meas_g[sel, 2]))),
        samples=n)

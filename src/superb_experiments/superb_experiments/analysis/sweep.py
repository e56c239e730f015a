"""Frequency-sweep analysis: H1 estimate with coherence, resonance peaks, eigenfrequencies.

Input: the moving actuator's commanded position from ``drive/setpoints`` (1 kHz) when recorded,
else its measured position from ``joint_states`` (250 Hz, modes above ~100 Hz are then out of
reach: noted). Output: the tared Fx, Fy, Mz as 1 ms bin means (a boxcar anti-alias filter),
interpolated onto the input's uniform grid. H1 = Pxy / Pxx (Welch, Hann, 50 % overlap) is
estimated from position to each output and divided by -(2 pi f)^2, which gives the response to
the actuator *acceleration* without differentiating a sampled signal twice.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy import signal

CHANNELS = ("fx", "fy", "mz")


def frequency_response(x: np.ndarray, y: np.ndarray, fs: float,
                       nperseg: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """H1 = Pxy / Pxx and coherence of y over x (1-D arrays on one uniform grid)."""
    nperseg = int(min(nperseg, x.size))
    f, pxx = signal.welch(x, fs=fs, nperseg=nperseg)
    _, pxy = signal.csd(x, y, fs=fs, nperseg=nperseg)
    _, coh = signal.coherence(x, y, fs=fs, nperseg=nperseg)
    with np.errstate(invalid="ignore", divide="ignore"):
        h = pxy / pxx
    return f, h, coh


COHERENCE_NEIGHBOURS = 2  # bins either side of a peak that may carry its coherence


def find_resonances(f: np.ndarray, h: np.ndarray, coh: np.ndarray, band: tuple[float, float],
                    min_coherence: float = 0.8, prominence_db: float = 6.0) -> list[float]:
    """Peaks of |H| in ``band`` whose coherence is at least ``min_coherence`` (Hz, refined by a
    parabola through the log magnitude).

    The gate takes the best coherence within COHERENCE_NEIGHBOURS bins of the peak: a chirp
    passes a sharp resonance within a few Welch segments, so the coherence estimate of the peak
    bin itself is noisy (measured on the simulated rig: 0.75 at a 91 Hz peak whose neighbours
    had 0.85), while a spurious peak has no coherent bin near it at all."""
    sel = (f >= band[0]) & (f <= band[1]) & np.isfinite(h)
    if sel.sum() < 5:
        return []
    idx = np.flatnonzero(sel)
    mag_db = 20 * np.log10(np.maximum(np.abs(h[idx]), 1e-30))
    peaks, _ = signal.find_peaks(mag_db, prominence=prominence_db)
    out = []
    for pk in peaks:
        i = idx[pk]
        lo, hi = max(0, i - COHERENCE_NEIGHBOURS), i + COHERENCE_NEIGHBOURS + 1
        if not np.nanmax(coh[lo:hi]) >= min_coherence:
            continue
        fi = f[i]
        if 0 < pk < mag_db.size - 1:
            a, b, c = mag_db[pk - 1], mag_db[pk], mag_db[pk + 1]
            den = a - 2 * b + c
            if den < 0:
                fi = f[i] + 0.5 * (a - c) / den * (f[1] - f[0])
        out.append(float(fi))
    return out


def merge_frequencies(peaks: list[tuple[float, str]], tol_hz: float = 3.0,
                      min_channels: int = 1) -> list[float]:
    """Cluster (frequency, channel) peaks of several channels (within ``tol_hz``) into their
    means; keep the clusters seen in at least ``min_channels`` distinct channels."""
    out: list[list[tuple[float, str]]] = []
    for fr, ch in sorted(peaks):
        if out and fr - out[-1][-1][0] <= tol_hz:
            out[-1].append((fr, ch))
        else:
            out.append([(fr, ch)])
    return [round(float(np.mean([fr for fr, _ in c])), 2) for c in out
            if len({ch for _, ch in c}) >= min_channels]


def analyze_sweep(result: Any, k: int, joints: tuple[np.ndarray, np.ndarray, np.ndarray],
                  setpoints: tuple[np.ndarray, np.ndarray], opts: Any) -> dict[str, Any]:
    """Sweep figures of a run: per-channel H1, coherence, peaks, merged eigenfrequencies."""
    notes: list[str] = []
    ts, qs = setpoints
    if ts.size >= 64:
        t_in, x_in, source = ts, qs[:, k], "drive/setpoints"
    else:
        tj, qj, _ = joints
        t_in, x_in, source = tj, qj[:, k], "joint_states"
    dt = float(np.median(np.diff(t_in)))
    fs = 1.0 / dt
    lo, hi = result.motion_window_s or result.window_s
    prof = result.profile or {}
    f0 = float(prof.get("chirp_f0") or 1.0)
    f1 = float(prof.get("chirp_f1") or 0.45 * fs)
    dur = float(prof.get("chirp_duration") or 0.0)
    if f1 > 0.45 * fs and dur > 0 and f1 > f0:
        # the input is sampled too slowly for the end of the chirp (aliasing, no anti-alias
        # filter on joint_states): keep only the part of a linear chirp below 0.45 fs
        hi = min(hi, lo + dur * (0.45 * fs - f0) / (f1 - f0))
    grid = np.arange(max(lo, t_in[0]), min(hi, t_in[-1]), dt)
    if grid.size < 256:
        return {"source": source, "eigenfrequencies_hz": [], "notes": ["sweep window too short"]}
    x = np.interp(grid, t_in, x_in)
    x = signal.detrend(x)
    ser = result.series
    fs_out = 1.0 / float(np.median(np.diff(ser["t"])))
    band = (max(f0, 2.0 / (grid[-1] - grid[0])), min(f1, 0.45 * fs, 0.45 * fs_out))
    if f1 > 0.45 * fs:
        notes.append(f"input {source} at {fs:.0f} Hz: sweep analysed only up to {band[1]:.0f} Hz")
    nper = round(opts.sweep_nperseg_s * fs)
    nper = min(nper, grid.size // 4) if grid.size // 4 >= 64 else grid.size
    channels: dict[str, Any] = {}
    peaks_all: list[tuple[float, str]] = []
    for c in CHANNELS:
        y_full = ser[c]
        if fs < 0.5 * fs_out:  # anti-alias before interpolating onto a coarser grid
            sos = signal.butter(6, 0.4 * fs, fs=fs_out, output="sos")
            y_full = signal.sosfiltfilt(sos, y_full)
        y = signal.detrend(np.interp(grid, ser["t"], y_full))
        f, h_pos, coh = frequency_response(x, y, fs, nper)
        with np.errstate(invalid="ignore", divide="ignore"):
            h = h_pos / (-(2 * np.pi * f) ** 2)
        pk = find_resonances(f, h, coh, band, opts.sweep_min_coherence,
                             opts.sweep_prominence_db)
        peaks_all.extend((fr, c) for fr in pk)
        channels[c] = {"f": f, "h": h, "coherence": coh, "peaks_hz": pk}
    return {"source": source, "input_rate_hz": fs, "band_hz": list(band),
            "eigenfrequencies_hz": merge_frequencies(peaks_all,
                                                     min_channels=opts.sweep_min_channels),
            "channels": channels,
            "notes": notes}

"""Figures for a paper: reactions over time (balanced vs unbalanced vs model) and Bode plots.

matplotlib with the Agg backend (no display needed); PNG at 200 dpi.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from scipy import signal

from superb_experiments.analysis.campaign import CampaignResult
from superb_experiments.analysis.result import RunResult

COLORS = {"unbalanced": "tab:red", "balanced": "tab:blue"}


def display_series(r: RunResult, lowpass_hz: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Time (s from motion start), |F|, Mz of the measured 1 ms series (low-passed if asked)."""
    s = r.series
    t, fx, fy, mz = s["t"], s["fx"], s["fy"], s["mz"]
    if lowpass_hz > 0 and t.size > 30:
        fs = 1.0 / float(np.median(np.diff(t)))
        if lowpass_hz < 0.45 * fs:
            sos = signal.butter(4, lowpass_hz, fs=fs, output="sos")
            fx, fy, mz = (signal.sosfiltfilt(sos, x) for x in (fx, fy, mz))
    t0 = (r.motion_window_s or r.window_s)[0]
    lo, hi = r.window_s
    sel = (t >= lo) & (t <= hi)
    return t[sel] - t0, np.hypot(fx, fy)[sel], mz[sel]


def model_series(r: RunResult) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    s = r.series
    if "model_fx" not in s:
        return None
    t0 = (r.motion_window_s or r.window_s)[0]
    lo, hi = r.window_s
    sel = (s["model_t"] >= lo) & (s["model_t"] <= hi)
    return (s["model_t"][sel] - t0, np.hypot(s["model_fx"], s["model_fy"])[sel],
            s["model_mz"][sel])


def plot_reactions(runs: list[RunResult], out: Path, title: str, lowpass_hz: float = 0.0) -> Path:
    """|F| and Mz over time of the given runs, measured (solid) and model (dashed)."""
    fig, (ax_f, ax_m) = plt.subplots(2, 1, sharex=True, figsize=(7.0, 5.5), layout="constrained")
    for r in runs:
        c = COLORS.get(r.build or "")
        t, f, m = display_series(r, lowpass_hz)
        lab = f"{r.build} measured ({r.id})"
        ax_f.plot(t, f, color=c, lw=1.0, label=lab)
        ax_m.plot(t, m, color=c, lw=1.0, label=lab)
        mod = model_series(r)
        if mod is not None:
            ax_f.plot(mod[0], mod[1], color=c, lw=1.2, ls="--", label=f"{r.build} model")
            ax_m.plot(mod[0], mod[2], color=c, lw=1.2, ls="--", label=f"{r.build} model")
    ax_f.set_ylabel("shaking force |F| [N]")
    ax_m.set_ylabel("shaking moment $M_z$ [N m]")
    ax_m.set_xlabel("time from motion start [s]")
    for ax in (ax_f, ax_m):
        ax.grid(True, alpha=0.3)
    ax_f.legend(fontsize=7, loc="upper right")
    filt = f", low-pass {lowpass_hz:g} Hz" if lowpass_hz > 0 else ", 1 ms means"
    ax_f.set_title(title + filt, fontsize=10)
    fig.savefig(out, dpi=200)
    plt.close(fig)
    return out


def plot_bode(r: RunResult, out: Path) -> Path:
    """|H|, phase and coherence of a sweep run, eigenfrequencies marked."""
    sw = r.sweep or {}
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(7.0, 7.0), layout="constrained",
                             gridspec_kw={"height_ratios": [2, 1.2, 1]})
    lo, hi = sw.get("band_hz", [1.0, 500.0])
    units = {"fx": "N s²/rad", "fy": "N s²/rad", "mz": "N m s²/rad"}
    for c, ch in sw.get("channels", {}).items():
        f, h, coh = ch["f"], ch["h"], ch["coherence"]
        sel = (f >= lo) & (f <= hi)
        axes[0].semilogx(f[sel], 20 * np.log10(np.abs(h[sel])), lw=1.0,
                         label=f"{c} / q̈ [dB re 1 {units[c]}]")
        ph = np.degrees(np.unwrap(np.angle(h[sel])))
        good = np.flatnonzero(coh[sel] >= 0.8)
        if good.size:  # start the unwrapped phase within +-180 deg where it is trustworthy
            ph -= 360.0 * np.round(ph[good[0]] / 360.0)
        axes[1].semilogx(f[sel], ph, lw=1.0, label=c)
        axes[2].semilogx(f[sel], coh[sel], lw=1.0, label=c)
    for fr in sw.get("eigenfrequencies_hz", []):
        for ax in axes:
            ax.axvline(fr, color="k", ls=":", lw=0.8)
        axes[0].annotate(f"{fr:.1f} Hz", (fr, 1.0), xycoords=("data", "axes fraction"),
                         xytext=(2, -12), textcoords="offset points", fontsize=8)
    axes[0].set_ylabel("gain [dB]")
    axes[1].set_ylabel("phase [deg]")
    axes[2].set_ylabel("coherence")
    axes[2].set_ylim(0, 1.05)
    axes[2].set_xlabel("frequency [Hz]")
    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=7)
    axes[0].set_title(f"Frequency sweep DoF {r.dof} ({r.build}, {r.id}): H1 from actuator "
                      f"acceleration ({sw.get('source')})", fontsize=9)
    fig.savefig(out, dpi=200)
    plt.close(fig)
    return out


def _percent(fraction: float | None) -> str:
    return "n/a" if fraction is None else f"{100 * fraction:.1f} %"


def plot_campaign(res: CampaignResult, folder: str | Path, lowpass_hz: float = 0.0) -> list[Path]:
    """All figures of a campaign into ``folder``; returns the files written."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    by_id = {r.id: r for r in res.runs + res.baseline_runs}
    written: list[Path] = []
    paired: set[str] = set()
    for x in res.reductions:
        runs = [by_id[x.unbalanced[0]], by_id[x.balanced[0]]]
        paired.update(r.id for r in runs)
        accel = x.peak_tip_accel_g if x.peak_tip_accel_g is not None else math.nan
        name = f"reactions_dof{x.dof}_{accel:.2f}g.png".replace(".", "p", 1)
        title = (f"DoF {x.dof}, {accel:.2f} g: force reduction {_percent(x.force_reduction)}, "
                 f"moment {_percent(x.moment_reduction)}")
        written.append(plot_reactions(runs, folder / name, title, lowpass_hz))
    for r in res.runs:
        if r.kind == "sweep" and r.sweep:
            written.append(plot_bode(r, folder / f"bode_{r.id}.png"))
        elif r.id not in paired:
            g = f"{r.peak_tip_accel_g:.2f} g" if r.peak_tip_accel_g is not None else ""
            written.append(plot_reactions([r], folder / f"reactions_{r.id}.png",
                                          f"{r.id}: DoF {r.dof}, {r.build}, {g}", lowpass_hz))
    return written

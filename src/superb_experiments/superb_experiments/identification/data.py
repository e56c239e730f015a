"""A campaign's profile runs as regression rows, read with the analysis' own bag reading.

``superb_experiments.analysis`` reads each run once (``analyze_campaign``): the measured wrench
as tared 1 ms bin means and the joint states on a uniform grid with their derivatives (the same
series its model comparison uses). Here both are low-passed with the same zero-phase filter
(the regressor is linear, so filtering its columns filters the prediction), the wrench is
sampled on the joint grid, and the analysis window is kept. Only bags are read: never the
as-built values the simulated rig was given.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from superb_kinematics.params import ModelParams

from superb_experiments.analysis.campaign import CampaignResult, analyze_campaign
from superb_experiments.analysis.run import STATUS_OK, AnalysisOptions, RunResult
from superb_experiments.identification.estimation import RunRows
from superb_experiments.identification.regressor import parameter_vector, regressor

#: a sweep is used when its highest frequency is at most this fraction of the low-pass (the
#: rigid-body band: the thesis' 10-200 Hz eigenfrequency sweeps are not)
SWEEP_BAND_FRACTION = 0.5
DEFAULT_CUTOFF_HZ = 30.0  # below the simulated/real structural modes (91-108 Hz), above the
# rigid-body content of the thesis profiles


@dataclass
class RunData:
    """One usable profile run: rows for the estimation and the unfiltered regressor."""

    rows: RunRows
    Y_raw: np.ndarray          # (n, 3, 20) on the joint grid, in the window, unfiltered
    peak_tip_accel_g: float | None


@dataclass
class CampaignData:
    runs: list[RunData]
    statements: list[dict[str, str]] = field(default_factory=list)  # {name, why}: left out
    campaign: str = ""
    analysis: CampaignResult | None = None


SAMPLE_FIRST = True


def lowpass(x: np.ndarray, fs: float, cutoff: float) -> np.ndarray:
    """Zero-phase low-pass along axis 0: the *analog* 4th-order Butterworth's squared
    magnitude (what filtfilt of it approximates) applied in the frequency domain.

    The measured wrench (1 ms bins) and the regressor (4 ms joint grid) are filtered at
    different rates; a digital filter's response differs between rates in its transition band
    (30-60 Hz, where the fast moves have their content), which biased the estimate (about 1 g
    per counter-mass at 4.5 G). The analog response is the same at every rate. The record is
    padded with its end values (the rig is at rest there) to twice its length.
    """
    if cutoff <= 0 or cutoff >= 0.45 * fs or x.shape[0] < 30:
        return x
    n = x.shape[0]
    pad = n // 2 + 16
    xp = np.concatenate((np.repeat(x[:1], pad, axis=0), x, np.repeat(x[-1:], pad, axis=0)))
    f = np.fft.rfftfreq(xp.shape[0], 1.0 / fs)
    h2 = 1.0 / (1.0 + (f / cutoff) ** 8)
    shape = (-1,) + (1,) * (x.ndim - 1)
    y = np.fft.irfft(np.fft.rfft(xp, axis=0) * h2.reshape(shape), n=xp.shape[0], axis=0)
    return np.asarray(y[pad:pad + n])


_lowpass = lowpass


def cell_gain_columns(params: ModelParams, wrench: np.ndarray) -> np.ndarray:
    """(n, 3, 2): change of the measured (Fx, Fy, Mz) per unit gain error of the x-low and the
    x-high cell relative to the y cell, for the reactions ``wrench`` (n, 3).

    The cells' precision (+-0.1 % on the simulated DAQ, a campaign-wide constant) scales the
    large unbalanced reactions by up to 0.04 N: a systematic error as large as the noise, which
    long runs do not average away. A gain common to all three cells only scales every parameter
    alike (it cannot be told from them) and is left out.
    """
    d = params.load_cells.x_cell_offset
    fx, mz = wrench[:, 0], wrench[:, 2]
    low, high = 0.5 * (fx + mz / d), 0.5 * (fx - mz / d)
    out = np.zeros((wrench.shape[0], 3, 2))
    out[:, 0, 0], out[:, 2, 0] = low, low * d
    out[:, 0, 1], out[:, 2, 1] = high, -high * d
    return out


def run_rows(params: ModelParams, r: RunResult, cutoff_hz: float = DEFAULT_CUTOFF_HZ
             ) -> RunData:
    """Rows of one analysed profile run (``ValueError`` when its series lack what is needed)."""
    s = r.series
    for key in ("t", "fx", "fy", "mz", "model_t", "q", "qd", "qdd"):
        if key not in s or len(s[key]) == 0:
            raise ValueError(f"run {r.id}: the analysis has no {key!r} series")
    if r.dof not in (1, 2) or r.build not in ("balanced", "unbalanced"):
        raise ValueError(f"run {r.id}: dof {r.dof!r} / build {r.build!r} not usable")
    t, grid = np.asarray(s["t"]), np.asarray(s["model_t"])
    fs_m = 1.0 / float(np.median(np.diff(t)))
    raw = np.stack((s["fx"], s["fy"], s["mz"]), -1)
    fs_j = 1.0 / float(np.median(np.diff(grid)))
    if SAMPLE_FIRST:
        raw_g = np.stack([np.interp(grid, t, raw[:, c]) for c in range(3)], -1)
        wrench = _lowpass(raw_g, fs_j, cutoff_hz)
    else:
        meas = _lowpass(raw, fs_m, cutoff_hz)
        wrench = np.stack([np.interp(grid, t, meas[:, c]) for c in range(3)], -1)
    Y = regressor(params, s["q"], s["qd"], s["qdd"])
    Yf = _lowpass(Y.reshape(Y.shape[0], -1), fs_j, cutoff_hz).reshape(Y.shape)
    lo, hi = r.window_s
    inwin = (grid >= lo) & (grid <= hi) & (grid >= t[0]) & (grid <= t[-1])
    if inwin.sum() < 20:
        raise ValueError(f"run {r.id}: fewer than 20 joint states inside its window")
    nominal = Yf[inwin] @ parameter_vector(params, r.build)
    b = wrench[inwin] - nominal
    rows = RunRows(id=r.id, dof=int(r.dof), build=str(r.build), Y=Yf[inwin], b=b,
                   extra=cell_gain_columns(params, nominal))
    return RunData(rows=rows, Y_raw=Y[inwin], peak_tip_accel_g=r.peak_tip_accel_g)


def select_runs(params: ModelParams, result: CampaignResult,
                cutoff_hz: float = DEFAULT_CUTOFF_HZ) -> CampaignData:
    """Usable profile runs of an analysed campaign; the others named with the reason."""
    runs: list[RunData] = []
    left: list[dict[str, str]] = []
    for r in result.runs:
        if r.kind == "sweep":
            f1 = float((r.profile or {}).get("chirp_f1") or math.inf)
            if not f1 <= SWEEP_BAND_FRACTION * cutoff_hz:
                left.append({"name": f"run {r.id}", "why": f"a sweep up to {f1:g} Hz, above "
                             f"the rigid-body band ({SWEEP_BAND_FRACTION:g} x the "
                             f"{cutoff_hz:g} Hz low-pass): not used"})
                continue
        elif r.kind != "profile":
            continue
        if r.status != STATUS_OK:
            left.append({"name": f"run {r.id}", "why": f"run {r.status}: not used"})
            continue
        if r.saturated:
            left.append({"name": f"run {r.id}", "why": "saturated load cells "
                         f"{r.saturated_cells}: the measured reactions are clipped, not used"})
            continue
        try:
            runs.append(run_rows(params, r, cutoff_hz))
        except ValueError as err:
            left.append({"name": f"run {r.id}", "why": str(err)})
    for message in result.errors:
        left.append({"name": "bag", "why": f"not readable: {message}"})
    return CampaignData(runs=runs, statements=left, analysis=result)


def load_campaign(params: ModelParams, path: str | Path,
                  opts: AnalysisOptions | None = None,
                  cutoff_hz: float = DEFAULT_CUTOFF_HZ,
                  baseline: str | Path | None = None) -> CampaignData:
    """Analyse a campaign folder's bags (``baseline``: unbalanced runs for its reductions only)
    and select its usable runs."""
    opts = opts or AnalysisOptions()
    result = analyze_campaign(path, baseline=baseline, opts=opts)
    data = select_runs(params, result, cutoff_hz)
    data.campaign = Path(path).resolve().name
    return data


def coverage(runs: Sequence[RunData]) -> set[tuple[int, str]]:
    """(dof, build) pairs that have at least one usable run."""
    return {(d.rows.dof, d.rows.build) for d in runs}

"""Settling after the motion: how long the base reactions and the end effector take to come to rest.

The settling time of a signal is measured from the end of the motion window to its last exit
from a band (the last time it comes back inside and stays there). It is a time only when the
signal then stays inside the band for at least ``settle_hold_s`` before its recording ends;
otherwise the recording ended before the signal settled (or too soon after to tell) and the time
is ``None`` with the status :data:`NOT_SETTLED`, never a guess.

Bands (docs/analysis.md, "Settling"):

- base reactions, |F| = hypot(Fx, Fy) and |Mz| of the 1 ms bin means: the larger of
  ``settle_noise_factor`` (3) x the signal's RMS before the motion (before the analysis window,
  the rig at rest) and ``settle_peak_fraction`` (5 %) x its peak over the analysis window;
- end effector, the distance of the tip (forward kinematics of the joint states) from its final
  position (mean over the last ``settle_hold_s`` of the joint states): the larger of
  ``settle_tip_fraction`` (1 %) x the travel (the largest distance from the final position
  during the motion) and ``settle_tip_min_m`` (0.1 mm).

numpy only: the caller computes the tip positions (the model lives in ``analysis.model``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from superb_experiments.analysis.options import AnalysisOptions

SETTLED = "settled"
NOT_SETTLED = "not settled within the recording"
NO_MOTION = "no motion found"
#: fewest 1 ms bins at rest before the motion for a noise estimate (else the band is the peak's)
MIN_QUIET_BINS = 20


@dataclass
class Settling:
    """Settling of one signal after the motion (units of the signal: N, N m or m)."""

    time_s: float | None            # end of the motion window -> last exit from the band
    status: str                     # SETTLED, NOT_SETTLED, or why it is not available
    band: float | None = None       # half-width of the band about zero (tip: about its rest)
    band_from: str | None = None    # "noise", "peak" (reactions), "travel", "minimum" (tip)
    noise_rms: float | None = None  # RMS of the signal at rest before the motion (reactions)
    peak: float | None = None       # reactions: peak over the analysis window; tip: the travel
    recorded_after_s: float | None = None  # the signal's recording after the motion window

    @property
    def settled(self) -> bool:
        return self.time_s is not None

    def summary(self) -> dict[str, Any]:
        return {**asdict(self), "settled": self.settled}


def settling_time(t: np.ndarray, x: np.ndarray, t_end: float, band: float,
                  hold_s: float) -> float | None:
    """Time from ``t_end`` to the last exit of ``x`` from ``[0, band]``; ``None`` if ``x`` is
    outside the band at the end of the record or back inside for less than ``hold_s``.

    ``t`` ascending, ``x`` >= 0 (a magnitude or distance); a NaN counts as outside. The exit is
    interpolated linearly between the last sample outside and the next one (inside). An exit
    before ``t_end`` counts as ``t_end``: the signal was settled when the motion ended.
    """
    if t.size == 0:
        return None
    outside = np.flatnonzero(~(x <= band))
    t_exit = -math.inf
    if outside.size:
        i = int(outside[-1])
        if i == t.size - 1:
            return None
        frac = (x[i] - band) / (x[i] - x[i + 1])
        t_exit = float(t[i] + frac * (t[i + 1] - t[i])) if np.isfinite(frac) else float(t[i + 1])
    start = max(t_exit, t_end)
    if float(t[-1]) - start < hold_s:
        return None
    return start - t_end


def _settle(t: np.ndarray, x: np.ndarray, t_end: float, band: float, hold_s: float,
            **details: Any) -> Settling:
    after = float(t[-1]) - t_end if t.size else 0.0
    time = settling_time(t, x, t_end, band, hold_s)
    return Settling(time_s=time, status=SETTLED if time is not None else NOT_SETTLED, band=band,
                    recorded_after_s=after, **details)


def reaction_settling(t: np.ndarray, fx: np.ndarray, fy: np.ndarray, mz: np.ndarray,
                      motion: tuple[float, float] | None, window: tuple[float, float],
                      opts: AnalysisOptions) -> tuple[Settling, Settling]:
    """Settling of |F| and |Mz| (tared 1 ms bin means at times ``t``) after ``motion``."""
    if motion is None:
        return Settling(None, NO_MOTION), Settling(None, NO_MOTION)
    quiet = t < motion[0] - opts.pre_s     # before the analysis window: the rig at rest
    inwin = (t >= window[0]) & (t <= window[1])
    out = []
    for x in (np.hypot(fx, fy), np.abs(mz)):
        peak = float(np.max(x[inwin])) if inwin.any() else float(np.max(x))
        by_peak = opts.settle_peak_fraction * peak
        noise = None
        if np.count_nonzero(quiet) >= MIN_QUIET_BINS:
            noise = float(np.sqrt(np.mean(x[quiet] ** 2)))
        by_noise = opts.settle_noise_factor * noise if noise is not None else -math.inf
        band = max(by_noise, by_peak)
        out.append(_settle(t, x, motion[1], band, opts.settle_hold_s, noise_rms=noise,
                           peak=peak, band_from="noise" if by_noise > by_peak else "peak"))
    return out[0], out[1]


def tip_settling(t: np.ndarray, xy: np.ndarray, motion: tuple[float, float] | None,
                 opts: AnalysisOptions) -> Settling:
    """Settling of the tip (positions ``xy`` (n, 2) in m at joint-state times ``t``)."""
    if motion is None:
        return Settling(None, NO_MOTION)
    if t.size == 0:
        return Settling(None, NOT_SETTLED, recorded_after_s=0.0)
    final = np.mean(xy[t >= t[-1] - opts.settle_hold_s], axis=0)
    dist = np.hypot(xy[:, 0] - final[0], xy[:, 1] - final[1])
    moving = (t >= motion[0]) & (t <= motion[1])
    travel = float(np.max(dist[moving])) if moving.any() else 0.0
    by_travel = opts.settle_tip_fraction * travel
    band = max(by_travel, opts.settle_tip_min_m)
    return _settle(t, dist, motion[1], band, opts.settle_hold_s, peak=travel,
                   band_from="travel" if by_travel >= opts.settle_tip_min_m else "minimum")

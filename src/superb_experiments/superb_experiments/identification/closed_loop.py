"""The campaign after a change, against the reduction ``identify`` predicted for it (numpy).

``identify --expect PREVIOUS.json`` (the ``--json`` document of the campaign the change came
from) compares, per reduction group of this campaign (``analysis.campaign.Reduction``: a DoF
and an acceleration, balanced against unbalanced runs, of this campaign or of ``--baseline``),
the measured force reduction with the predicted one. What can be expected is the smaller of
the prediction (a model figure, no noise) and the **noise floor**: 1 - (peak |F| of the
balanced runs' wrench at rest, before their motion, through the analysis' low-pass) /
(the group's unbalanced peak |F|) -- what a perfectly balanced four-bar would measure. A group
is "as predicted" when the measured reduction is at least that minus two predicted standard
deviations and 0.2 percentage points (the floor's own spread), else "below the prediction".
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from scipy import signal

from superb_experiments.analysis.campaign import CampaignResult
from superb_experiments.analysis.run import RunResult

FLOOR_SLACK = 0.002


def rest_peak_force(run: RunResult, lowpass_hz: float) -> float | None:
    """Peak |F| of a run's tared wrench before its motion (low-passed like the analysis')."""
    s = run.series
    if run.motion_window_s is None or "t" not in s or len(s["t"]) < 50:
        return None
    t = np.asarray(s["t"])
    f = np.stack((np.asarray(s["fx"]), np.asarray(s["fy"])), -1)
    if lowpass_hz > 0:
        fs = 1.0 / float(np.median(np.diff(t)))
        if lowpass_hz < 0.5 * fs and t.size > 30:
            f = signal.sosfiltfilt(signal.butter(4, lowpass_hz, fs=fs, output="sos"), f, axis=0)
    rest = t < run.motion_window_s[0] - 0.05
    if rest.sum() < 50:
        return None
    return float(np.max(np.hypot(f[rest, 0], f[rest, 1])))


def _peak(run: RunResult) -> float:
    return float(run.max_force_filtered_n if run.max_force_filtered_n is not None
                 else run.max_force_n)


def compare(previous: Mapping[str, Any], result: CampaignResult, lowpass_hz: float
            ) -> list[dict[str, Any]]:
    """One entry per reduction group of a DoF the previous identification predicted."""
    predicted = previous.get("predicted_after") or {}
    runs = {r.id: r for r in [*result.runs, *result.baseline_runs]}
    out = []
    for red in result.reductions:
        pred = predicted.get(f"dof{red.dof}")
        if not pred or red.force_reduction is None:
            continue
        p = float(pred["force_reduction"])
        ps = float(pred.get("force_reduction_sigma") or 0.0)
        unb = [_peak(runs[i]) for i in red.unbalanced if i in runs]
        rest = [x for i in red.balanced if i in runs
                if (x := rest_peak_force(runs[i], lowpass_hz)) is not None]
        floor = (1.0 - max(rest) / max(unb)) if rest and unb and max(unb) > 0 else None
        expected = p if floor is None else min(p, floor)
        ok = red.force_reduction >= expected - 2 * ps - FLOOR_SLACK
        out.append({"dof": red.dof, "peak_tip_accel_g": red.peak_tip_accel_g,
                    "measured_force_reduction": red.force_reduction,
                    "predicted_force_reduction": p, "predicted_sigma": ps,
                    "noise_floor_force_reduction": floor,
                    "verdict": "as predicted" if ok else "below the prediction"})
    return out

"""The campaign after a change against identify's prediction (closed_loop.compare): a rig that
is balanced measures its noise floor and is "as predicted"; one still 60 g off is not."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import yaml
from scipy import signal
from superb_experiments.analysis.campaign import CampaignResult, Reduction
from superb_experiments.identification.closed_loop import compare
from superb_experiments.identification.simulate import simulate_run
from superb_experiments.sequencing.plans import parse_plan
from superb_kinematics.as_built import load_as_built
from superb_kinematics.params import load_params

NOMINAL = load_params()
LOWPASS = 20.0


def _peak(run) -> float:
    s = run.series
    sos = signal.butter(4, LOWPASS, fs=1000.0, output="sos")
    f = signal.sosfiltfilt(sos, np.stack((s["fx"], s["fy"]), -1), axis=0)
    lo, hi = run.window_s
    w = (s["t"] >= lo) & (s["t"] <= hi)
    return float(np.max(np.hypot(f[w, 0], f[w, 1])))


def _campaign(plant, seed: int) -> CampaignResult:
    plan = parse_plan({"campaign": "after", "runs": [
        {"id": "b", "dof": 1, "build": "balanced", "peak_tip_accel_g": 3.1},
        {"id": "u", "dof": 1, "build": "unbalanced", "peak_tip_accel_g": 3.1}]})
    rng = np.random.default_rng(seed)
    bal = simulate_run(plant, NOMINAL, plan.runs[0], "b", rng)
    unb = simulate_run(plant, NOMINAL, plan.runs[1], "u", rng)
    unb = replace(unb, max_force_filtered_n=_peak(unb))
    red = Reduction(dof=1, peak_tip_accel_g=3.1, balanced=["b"], unbalanced=["u"],
                    force_reduction=1 - _peak(bal) / _peak(unb), moment_reduction=None,
                    model_force_reduction=None, model_moment_reduction=None,
                    measured_peak_tip_accel_g=3.1, saturated=False)
    return CampaignResult(runs=[bal, unb], reductions=[red], sweeps=[], errors=[])


def test_balanced_rig_is_as_predicted_and_an_unbalanced_one_is_not(tmp_path: Path) -> None:
    previous = {"predicted_after": {"dof1": {"force_reduction": 0.9999,
                                             "force_reduction_sigma": 0.0005}}}
    ok = compare(previous, _campaign(NOMINAL, 1), LOWPASS)
    assert len(ok) == 1 and ok[0]["verdict"] == "as predicted", ok
    floor = ok[0]["noise_floor_force_reduction"]
    assert floor is not None and 0.95 < floor < 0.9999
    assert not math.isclose(ok[0]["measured_force_reduction"], 0.9999, abs_tol=1e-3)
    path = tmp_path / "off.yaml"
    path.write_text(yaml.safe_dump({"add": {"counter_masses": {"corrected": {
        "dof1": {"link3": {"mass_kg": -0.06}}}}}}))
    off = compare(previous, _campaign(load_as_built(str(path)).params, 1), LOWPASS)
    assert off[0]["verdict"] == "below the prediction", off
    # no prediction for the DoF: nothing compared
    assert compare({"predicted_after": {}}, _campaign(NOMINAL, 2), LOWPASS) == []

"""Accuracy of ``identify`` on seeded random as-built rigs, each with the designed campaign.

Usage: source scripts/env.sh && python benchmarks/identify_accuracy.py [--json] [--overlays N]
       [--seed S] [--target-sigma-g 3] [--max-runs 30]

Overlays: ``--overlays`` random ones (seeded): each counter-mass is wrong with probability 1/2,
by a uniform 0-8 % of its mass, either sign; on top, the angle and inertia deviations of
``as_built/thesis.yaml`` (theta_m +-0.2 deg, inertias, the sanded link, the rotors); plus the
``thesis`` overlay itself. The campaign is ``identify --design``'s (once, from the nominal model
and the simulated DAQ's noise), simulated at the level of the measured signals
(``superb_experiments.identification.simulate``: the as-built plant's reactions along the planned
motions, the simulated DAQ's cell noise and precision, the chain's 1 ms / 4 ms sampling), not
through the ROS graph: 11 campaigns of 30 runs through the simulated rig would take hours on a
2-core machine (test_identify_sim_rig.py runs the real graph end to end).

Per overlay and counter-mass: the injected error, the estimate, its stated sigma, the error in
sigmas and the verdict. Goals: every sigma <= 3 g, every estimate within 3 sigma of the truth,
untouched counter-masses "leave as is" in >= 90 %, the design <= 30 runs. On ``thesis``: the
recommended masses within 5 g of the injected errors, and the closed loop: the thesis moves of
DoF 1 (1.6 G, 3.1 G) re-measured with the recommendation applied reach the noise floor's
force reduction (the reduction a perfectly force-balanced DoF 1 measures through the same noise:
docs/identification.md). Progress goes to stderr.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from scipy import signal

COUNTER_MASSES = (("dof1", "coupler"), ("dof1", "link3"), ("dof2", "coupler"), ("dof2", "link3"))
REDUCTION_LOWPASS_HZ = 20.0  # the analysis' --lowpass-hz for reductions (docs)
CLOSED_LOOP_SEEDS = 4


def thesis_doc() -> dict[str, Any]:
    from superb_drivers.sim.as_built import AS_BUILT_FOLDER

    return dict(yaml.safe_load((AS_BUILT_FOLDER / "thesis.yaml").read_text(encoding="utf-8")))


def random_overlays(n: int, seed: int, nominal: Any) -> list[dict[str, Any]]:
    base = thesis_doc()
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        doc = {"name": f"random{k}", "base": "superb", "add": copy.deepcopy(base["add"])}
        doc["add"].pop("counter_masses", None)
        cms: dict[str, dict[str, Any]] = {}
        for dof, cm in COUNTER_MASSES:
            if rng.random() < 0.5:
                fb = nominal.four_bars[int(dof[3]) - 1]
                mass = (fb.coupler_cm if cm == "coupler" else fb.link3_cm).mass
                frac = rng.uniform(0.0, 0.08) * rng.choice((-1.0, 1.0))
                cms.setdefault(dof, {})[cm] = {"mass_kg": round(float(frac * mass), 6)}
        if cms:
            doc["add"]["counter_masses"] = {"corrected": cms}
        out.append(doc)
    th = copy.deepcopy(base)
    th["name"] = "thesis"
    out.append(th)
    return out


def injected(doc: dict[str, Any]) -> dict[tuple[int, str], float]:
    cms = doc.get("add", {}).get("counter_masses", {}).get("corrected", {})
    return {(int(d[3]), cm): float(cms.get(d, {}).get(cm, {}).get("mass_kg", 0.0))
            for d, cm in COUNTER_MASSES}


def _lp(x: np.ndarray, fs: float) -> np.ndarray:
    sos = signal.butter(4, REDUCTION_LOWPASS_HZ, fs=fs, output="sos")
    return np.asarray(signal.sosfiltfilt(sos, x, axis=0))


def peak_force(run: Any) -> float:
    s = run.series
    fs = 1.0 / float(np.median(np.diff(s["t"])))
    lo, hi = run.window_s
    w = (s["t"] >= lo) & (s["t"] <= hi)
    f = _lp(np.stack((s["fx"], s["fy"]), -1), fs)[w]
    return float(np.max(np.hypot(f[:, 0], f[:, 1])))


def closed_loop(nominal: Any, plant: Any, fixed: Any, seed: int) -> list[dict[str, Any]]:
    """Measured DoF 1 force reductions of the thesis moves: as built, after the change, and
    the noise floor (a perfectly force-balanced DoF 1: the nominal model's)."""
    from superb_experiments.identification.simulate import simulate_run
    from superb_experiments.sequencing.plans import parse_plan

    out = []
    for g in (1.6, 3.1):
        plan = parse_plan({"campaign": "loop", "runs": [
            {"id": "b", "dof": 1, "build": "balanced", "peak_tip_accel_g": g},
            {"id": "u", "dof": 1, "build": "unbalanced", "peak_tip_accel_g": g}]})
        bal, unb = plan.runs
        rows = {"before": [], "after": [], "floor": []}
        for s in range(CLOSED_LOOP_SEEDS):
            rng = np.random.default_rng(seed + 1000 * s + int(10 * g))
            pu = peak_force(simulate_run(plant, nominal, unb, "u", rng))
            for key, p in (("before", plant), ("after", fixed), ("floor", nominal)):
                rows[key].append(1.0 - peak_force(simulate_run(p, nominal, bal, "b", rng)) / pu)
        out.append({"peak_tip_accel_g": g,
                    **{f"{k}_force_reduction": float(np.mean(v)) for k, v in rows.items()},
                    "floor_spread": float(np.std(rows["floor"])),
                    "reaches_floor": bool(np.mean(rows["after"]) >= np.mean(rows["floor"])
                                          - 2 * np.std(rows["floor"]) - 1e-3)})
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", action="store_true", help="print the JSON document")
    ap.add_argument("--overlays", type=int, default=10, help="random overlays (default 10)")
    ap.add_argument("--seed", type=int, default=26, help="seed (default 26)")
    ap.add_argument("--target-sigma-g", type=float, default=3.0)
    ap.add_argument("--max-runs", type=int, default=30)
    ap.add_argument("--gain-error", type=float, default=None, metavar="FRACTION",
                    help="the simulated cells' gain error bound (default: the simulated DAQ's "
                    "+-0.1 %%); the estimation's prior follows it (uniform: bound / sqrt(3) "
                    "per cell, sqrt(2) of that relative to the y cell)")
    ns = ap.parse_args(argv)
    if ns.overlays < 1:
        ap.error("--overlays must be >= 1")

    from superb_experiments.identification import identify, select_runs
    from superb_experiments.identification.design import design
    from superb_experiments.identification.recommendation import overlay
    from superb_experiments.identification.simulate import simulate_campaign
    from superb_kinematics.as_built import load_as_built, write_overlay
    from superb_kinematics.params import load_params

    nominal = load_params()
    t0 = time.perf_counter()
    gain_sigma = None if ns.gain_error is None else ns.gain_error / math.sqrt(3.0) * math.sqrt(2)
    d = design(nominal, ns.target_sigma_g * 1e-3, ns.max_runs, cell_gain_sigma=gain_sigma)
    runs = d.experiments("accuracy")
    print(f"design: {d.runs} runs, predicted sigmas "
          + ", ".join(f"{s * 1e3:.2f}" for s in d.sigma_kg) + f" g "
          f"({time.perf_counter() - t0:.1f} s)", file=sys.stderr)
    rows: list[dict[str, Any]] = []
    overlays_out = []
    thesis_out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for k, doc in enumerate(random_overlays(ns.overlays, ns.seed, nominal)):
            t1 = time.perf_counter()
            path = Path(tmp) / f"{doc['name']}.yaml"
            path.write_text(yaml.safe_dump(doc))
            plant = load_as_built(str(path)).params
            data = select_runs(nominal, simulate_campaign(plant, nominal, runs,
                                                          seed=ns.seed * 100 + k,
                                                          gain_error=ns.gain_error))
            res = identify(nominal, data, **({} if gain_sigma is None
                                             else {"cell_gain_sigma": gain_sigma}))
            truth = injected(doc)
            errs = {(e["dof"], e["name"]): e for e in res.counter_mass_errors}
            recs = {(c["dof"], c["name"]): c for c in res.summary()["counter_masses"]}
            per = []
            for (dof, cm), tv in truth.items():
                e = errs[(dof, cm)]
                z = (e["error_kg"] - tv) / e["sigma_kg"]
                row = {"overlay": doc["name"], "dof": dof, "counter_mass": cm,
                       "injected_g": tv * 1e3, "estimate_g": e["error_kg"] * 1e3,
                       "sigma_g": e["sigma_kg"] * 1e3, "error_g": (e["error_kg"] - tv) * 1e3,
                       "z": z, "verdict": e["verdict"], "untouched": tv == 0.0,
                       "recommended_g": recs[(dof, cm)]["delta_mass_kg"] * 1e3}
                rows.append(row)
                per.append(row)
            overlays_out.append({"name": doc["name"], "counter_masses": per})
            if doc["name"] == "thesis":
                rec_path = write_overlay(Path(tmp) / "rec.yaml",
                                         overlay(res.recommendations, "accuracy"))
                fixed = load_as_built([str(path), str(rec_path)]).params
                thesis_out = {
                    "recommended_within_5g": all(
                        abs(r["recommended_g"] + r["injected_g"]) <= 5.0 for r in per
                        if not r["untouched"]),
                    "predicted_after": res.predicted_after,
                    "closed_loop": closed_loop(nominal, plant, fixed, ns.seed)}
            print(f"[{k + 1}] {doc['name']}: " + ", ".join(
                f"{r['dof']}.{r['counter_mass']} {r['injected_g']:+.1f}->{r['estimate_g']:+.1f}"
                f"+-{r['sigma_g']:.1f} g ({r['verdict']})" for r in per)
                + f" ({time.perf_counter() - t1:.1f} s)", file=sys.stderr)
    untouched = [r for r in rows if r["untouched"]]
    goals = {
        "max_sigma_g": max(r["sigma_g"] for r in rows),
        "sigma_at_most_target": all(r["sigma_g"] <= ns.target_sigma_g for r in rows),
        "max_abs_z": max(abs(r["z"]) for r in rows),
        "all_within_3_sigma": all(abs(r["z"]) <= 3.0 for r in rows),
        "untouched": len(untouched),
        "untouched_left_as_is": sum(r["verdict"] == "leave as is" for r in untouched),
        "untouched_left_fraction": (sum(r["verdict"] == "leave as is" for r in untouched)
                                    / len(untouched)) if untouched else math.nan,
        "design_runs": d.runs, "design_at_most_30_runs": d.runs <= 30,
        "thesis_recommended_within_5g": thesis_out.get("recommended_within_5g"),
        "thesis_reaches_noise_floor": all(c["reaches_floor"]
                                          for c in thesis_out.get("closed_loop", [])),
    }
    doc_out = {"gain_error": ns.gain_error, "design": d.summary(), "overlays": overlays_out,
               "thesis": thesis_out, "goals": goals, "elapsed_s": time.perf_counter() - t0}
    if ns.json:
        print(json.dumps(doc_out, indent=2, default=float))
    else:
        print("overlay     cm            injected  estimate  sigma   err/sigma  verdict")
        for r in rows:
            print(f"{r['overlay']:10s}  dof{r['dof']} {r['counter_mass']:7s}  "
                  f"{r['injected_g']:+8.1f}  {r['estimate_g']:+8.1f}  {r['sigma_g']:5.2f}  "
                  f"{r['z']:+8.2f}   {r['verdict']}")
        for c in thesis_out.get("closed_loop", []):
            print(f"thesis DoF 1 {c['peak_tip_accel_g']} G: force reduction before "
                  f"{c['before_force_reduction']:.2%}, after {c['after_force_reduction']:.2%}, "
                  f"noise floor {c['floor_force_reduction']:.2%}")
        print(json.dumps(goals, indent=2))
    ok = (goals["sigma_at_most_target"] and goals["all_within_3_sigma"]
          and goals["untouched_left_fraction"] >= 0.9 and goals["design_at_most_30_runs"])
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())

"""Speed of ``identify`` against ``analyze`` on the same campaign.

Usage: source scripts/env.sh && python benchmarks/identify_speed.py [--json] [--repeats N]

Builds a synthetic campaign (analysis.synthetic_bags: profile runs of both DoF,
balanced and unbalanced, ``--repetitions`` moves each, noise and a 108 Hz mode), then times,
each in a fresh subprocess with imports done before the clock starts (best of ``--repeats``,
interleaved):
- ``analyze_s``: ``analyze_campaign`` (what ``analyze`` runs);
- ``identify_s``: ``load_campaign`` + ``identify`` (what ``identify`` runs: the same analysis,
  then the regression and the recommendation).
``ratio`` = identify_s / analyze_s. Goal: ratio <= 1.5.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ANALYZE = r"""
import sys, time
from superb_experiments.analysis.campaign import analyze_campaign
import superb_kinematics.dynamics, superb_kinematics.kinematics
from superb_experiments.recording.reader import run_typestore
run_typestore()
t0 = time.perf_counter()
res = analyze_campaign(sys.argv[1])
print(time.perf_counter() - t0, len(res.runs))
"""

IDENTIFY = r"""
import sys, time
from superb_experiments.identification import identify, load_campaign
from superb_kinematics.params import load_params
from superb_experiments.recording.reader import run_typestore
import scipy.optimize
run_typestore()
params = load_params()
t0 = time.perf_counter()
data = load_campaign(params, sys.argv[1])
res = identify(params, data)
print(time.perf_counter() - t0, len(data.runs))
"""


def _run(code: str, path: str) -> tuple[float, int]:
    out = subprocess.run([sys.executable, "-c", code, path], check=True, capture_output=True,
                         text=True).stdout.split()
    return float(out[0]), int(out[1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--repetitions", type=int, default=2, help="moves per run")
    ns = ap.parse_args(argv)
    from superb_experiments.analysis.synthetic_bags import Mode, SyntheticRunSpec, write_campaign

    with tempfile.TemporaryDirectory(prefix="identify_speed_", dir=Path.cwd() / "log") as tmp:
        t0 = time.perf_counter()
        specs = [SyntheticRunSpec(run_id=f"dof{dof}-{build}", campaign="bench", dof=dof,
                                  build=build, repetitions=ns.repetitions, stroke_rad=0.25,
                                  move_time_s=0.2, modes=(Mode(108.0),), seed=10 * dof + i)
                 for dof in (1, 2) for i, build in enumerate(("balanced", "unbalanced"))]
        write_campaign(tmp, specs)
        gen_s = time.perf_counter() - t0
        path = str(Path(tmp) / "bench")
        best: dict[str, float] = {"analyze": float("inf"), "identify": float("inf")}
        runs = 0
        for _ in range(ns.repeats):
            for name, code in (("analyze", ANALYZE), ("identify", IDENTIFY)):
                dt, runs = _run(code, path)
                best[name] = min(best[name], dt)
    result = {"runs": runs, "repetitions_per_run": ns.repetitions,
              "analyze_s": best["analyze"], "identify_s": best["identify"],
              "ratio": best["identify"] / best["analyze"], "goal_ratio": 1.5,
              "generate_s": gen_s}
    if ns.json:
        print(json.dumps(result, indent=2))
    else:
        print(f"campaign of {runs} runs ({ns.repetitions} moves each): analyze "
              f"{result['analyze_s']:.2f} s, identify {result['identify_s']:.2f} s, ratio "
              f"{result['ratio']:.2f} (goal <= 1.5)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

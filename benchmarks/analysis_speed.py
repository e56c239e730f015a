"""Speed and memory of the bag analysis against bare rosbags reading of the same bag.

Usage: source scripts/env.sh && python benchmarks/analysis_speed.py [--json] [--seconds S]

Builds a synthetic run (superb_experiments.analysis.synthetic_bags) of at least 3 million
load-cell samples (310 s at 10 kHz by default, a 0.8 g move every 10 s, a 108 Hz mode, noise),
then times, each in a fresh subprocess (best of ``--repeats``):
- ``bare_read_s``: open the bag with rosbags (AnyReader + our typestore) and deserialize every
  message, nothing else;
- ``analyze_s``: ``analyze_run`` on it (the per-run analysis behind ``analyze``), with
  ``peak_rss_mb`` its peak resident set size (resource.getrusage, whole subprocess).
``ratio`` = analyze_s / bare_read_s. Goal: ratio <= 1.5 and memory bounded (independent of length).
The analysis reads only the topics it needs (drive/setpoints only for sweeps), so the output also
gives ``bare_read_analysis_topics_s`` (bare reading of just those topics) and its ratio.
Imports and the typestore are set up before either clock starts.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_output import print_result

BARE = r"""
import resource, sys, time
from rosbags.highlevel import AnyReader
from superb_experiments.recording.reader import run_typestore
store = run_typestore()
t0 = time.perf_counter()
n = 0
topics = sys.argv[2].split(",") if len(sys.argv) > 2 else None
with AnyReader([__import__('pathlib').Path(sys.argv[1])], default_typestore=store) as r:
    conns = [c for c in r.connections if topics is None or c.topic in topics]
    for conn, _, raw in r.messages(conns):
        r.deserialize(raw, conn.msgtype)
        n += 1
dt = time.perf_counter() - t0
rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(dt, rss, n)
"""

ANALYZE = r"""
import resource, sys, time
from superb_experiments.analysis.run import AnalysisOptions, analyze_run
import superb_kinematics.dynamics, superb_kinematics.kinematics
from superb_experiments.recording.reader import run_typestore
run_typestore()  # built before the clock starts, as in the bare read
opts = AnalysisOptions(lowpass_hz=float(sys.argv[2]))
t0 = time.perf_counter()
res = analyze_run(sys.argv[1], opts)
dt = time.perf_counter() - t0
rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(dt, rss, res.samples)
"""


# what analyze_run reads of a profile run (drive/setpoints only for sweeps)
ANALYSIS_TOPICS = "/loadcell/blocks,/joint_states,/experiment/metadata"


def _run(code: str, *args: str) -> tuple[float, float, int]:
    out = subprocess.run([sys.executable, "-c", code, *args], check=True, capture_output=True,
                         text=True).stdout.split()
    return float(out[0]), float(out[1]), int(out[2])


def _interleaved(jobs: dict[str, tuple[str, ...]], repeats: int
                 ) -> dict[str, tuple[float, float, int]]:
    """Run the jobs in turn ``repeats`` times (the machine is shared: noise hits all alike);
    best time, worst peak RSS, count."""
    runs: dict[str, list[tuple[float, float, int]]] = {k: [] for k in jobs}
    for _ in range(repeats):
        for name, (code, *args) in jobs.items():
            runs[name].append(_run(code, *args))
    return {k: (min(r[0] for r in v), max(r[1] for r in v), v[0][2]) for k, v in runs.items()}


def build_bag(root: Path, seconds: float) -> tuple[Path, int, float]:
    from superb_experiments.analysis.synthetic_bags import Mode, SyntheticRunSpec, write_run

    reps = max(1, int((seconds - 1.0) // 10.0))
    spec = SyntheticRunSpec(run_id="long", campaign="bench", repetitions=reps, period_s=10.0,
                            post_s=max(0.5, seconds - 0.3 - reps * 10.0),
                            modes=(Mode(108.0, gain_fx=2e-3, gain_fy=1e-3, gain_mz=4e-4),))
    t0 = time.perf_counter()
    truth = write_run(root, spec)
    return truth.path, truth.samples, time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--seconds", type=float, default=310.0, help="recording length, s")
    ap.add_argument("--repeats", type=int, default=3, help="timing repeats (best is kept)")
    ap.add_argument("--lowpass-hz", type=float, default=0.0,
                    help="also run the zero-phase low-pass in the analysis (0: raw figures)")
    ap.add_argument("--keep", metavar="DIR", help="build the bag in DIR and keep it")
    ap.add_argument("--bag", metavar="RUN", help="use this existing run folder (no build)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="analysis_speed_") as tmp:
        root = Path(args.keep) if args.keep else Path(tmp)
        if args.bag:
            from superb_experiments.analysis.run import analyze_run

            bag, build_s = Path(args.bag), 0.0
            samples = analyze_run(bag).samples
        else:
            bag, samples, build_s = build_bag(root, args.seconds)
        res = _interleaved({"bare": (BARE, str(bag)),
                            "same": (BARE, str(bag), ANALYSIS_TOPICS),
                            "analyze": (ANALYZE, str(bag), str(args.lowpass_hz))}, args.repeats)
        bare_s, bare_rss, n_msgs = res["bare"]
        same_s = res["same"][0]
        an_s, an_rss, an_samples = res["analyze"]
        size_mb = sum(f.stat().st_size for f in bag.iterdir()) / 2**20
    if an_samples != samples:
        print(f"analysis saw {an_samples} samples, the bag holds {samples}", file=sys.stderr)
        return 1
    out = {"samples": samples, "analyze_s": round(an_s, 3), "bare_read_s": round(bare_s, 3),
           "ratio": round(an_s / bare_s, 3), "peak_rss_mb": round(an_rss, 1),
           "bare_read_peak_rss_mb": round(bare_rss, 1), "messages": n_msgs,
           "bare_read_analysis_topics_s": round(same_s, 3),
           "ratio_analysis_topics": round(an_s / same_s, 3),
           "bag_mb": round(size_mb, 1), "build_s": round(build_s, 1),
           "lowpass_hz": args.lowpass_hz}
    print_result(out, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Speed and memory of ``export`` against a bare rosbags read of the same run.

Usage: source scripts/env.sh && python benchmarks/export_speed.py [--json] [--seconds S]
       [--format parquet|csv] [--bag RUN]

Builds a synthetic 5-minute run (analysis.synthetic_bags: 10 kHz load cells in blocks
of 100, 250 Hz joint states, 1 kHz setpoints in batches of 10), then times, each in a fresh
subprocess, interleaved, best of ``--repeats``:
- ``bare_read_s``: open the run with rosbags (AnyReader + our typestore) and deserialize every
  message of the topics the export reads (loadcell/blocks, joint_states, drive/setpoints,
  experiment/metadata), nothing else;
- ``export_s``: ``export_run`` of the run into a temporary folder (all tables written and
  closed), with ``peak_rss_mb`` its peak resident set size.
``ratio`` = export_s / bare_read_s (goal <= 1.5). The ``*_cpu_s`` figures are the processes'
CPU times, steadier than wall time on a shared machine. Imports (rosbags, pyarrow) and the
typestore are set up before either clock starts.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_output import print_result

TOPICS = "/loadcell/blocks,/joint_states,/drive/setpoints,/experiment/metadata"

BARE = r"""
import resource, sys, time
from pathlib import Path
from rosbags.highlevel import AnyReader
from superb_experiments.recording.reader import run_typestore
store = run_typestore()
topics = sys.argv[2].split(",")
t0, c0 = time.perf_counter(), time.process_time()
n = 0
with AnyReader([Path(sys.argv[1])], default_typestore=store) as r:
    conns = [c for c in r.connections if c.topic in topics]
    for conn, _, raw in r.messages(conns):
        r.deserialize(raw, conn.msgtype)
        n += 1
dt, dc = time.perf_counter() - t0, time.process_time() - c0
print(dt, dc, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, n)
"""

EXPORT = r"""
import resource, sys, tempfile, time
import pyarrow, pyarrow.parquet, pyarrow.csv
from superb_experiments.recording.reader import run_typestore
from superb_experiments.export import ExportOptions, export_run
run_typestore()
with tempfile.TemporaryDirectory(prefix="export_speed_") as out:
    t0, c0 = time.perf_counter(), time.process_time()
    res = export_run(sys.argv[1], out, ExportOptions(fmt=sys.argv[2]))
    dt, dc = time.perf_counter() - t0, time.process_time() - c0
print(dt, dc, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, res.rows["loadcells"])
"""


def _run(code: str, *args: str) -> tuple[float, float, float, int]:
    out = subprocess.run([sys.executable, "-c", code, *args], check=True, capture_output=True,
                         text=True).stdout.split()
    return float(out[0]), float(out[1]), float(out[2]), int(out[3])


def build_bag(root: Path, seconds: float) -> tuple[Path, int]:
    from superb_experiments.analysis.synthetic_bags import SyntheticRunSpec, write_run

    reps = max(1, int((seconds - 1.0) // 10.0))
    spec = SyntheticRunSpec(run_id="five_min", campaign="bench", repetitions=reps, period_s=10.0,
                            post_s=max(0.5, seconds - 0.3 - reps * 10.0))
    truth = write_run(root, spec)
    return truth.path, truth.samples


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--seconds", type=float, default=300.0, help="recording length, s")
    ap.add_argument("--repeats", type=int, default=3, help="timing repeats (best is kept)")
    ap.add_argument("--format", choices=("parquet", "csv"), default="parquet")
    ap.add_argument("--keep", metavar="DIR", help="build the run in DIR and keep it")
    ap.add_argument("--bag", metavar="RUN", help="use this existing run folder (no build)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="export_speed_bag_") as tmp:
        t_build = time.perf_counter()
        if args.bag:
            bag, samples = Path(args.bag), -1
        else:
            bag, samples = build_bag(Path(args.keep or tmp), args.seconds)
        build_s = time.perf_counter() - t_build
        runs: dict[str, list[tuple[float, float, float, int]]] = {"bare": [], "export": []}
        for _ in range(args.repeats):  # interleaved: load on the shared machine hits both
            runs["bare"].append(_run(BARE, str(bag), TOPICS))
            runs["export"].append(_run(EXPORT, str(bag), args.format))
        size_mb = sum(f.stat().st_size for f in bag.iterdir()) / 2**20
    best = {k: (min(r[0] for r in v), min(r[1] for r in v), max(r[2] for r in v), v[0][3])
            for k, v in runs.items()}
    bare_s, bare_cpu, bare_rss, n_msgs = best["bare"]
    ex_s, ex_cpu, ex_rss, ex_samples = best["export"]
    if samples >= 0 and ex_samples != samples:
        print(f"export wrote {ex_samples} samples, the run holds {samples}", file=sys.stderr)
        return 1
    out = {"samples": ex_samples, "messages": n_msgs, "format": args.format,
           "export_s": round(ex_s, 3), "bare_read_s": round(bare_s, 3),
           "ratio": round(ex_s / bare_s, 3),
           "export_cpu_s": round(ex_cpu, 3), "bare_read_cpu_s": round(bare_cpu, 3),
           "ratio_cpu": round(ex_cpu / bare_cpu, 3),
           "peak_rss_mb": round(ex_rss, 1), "bare_read_peak_rss_mb": round(bare_rss, 1),
           "bag_mb": round(size_mb, 1), "build_s": round(build_s, 1)}
    print_result(out, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())

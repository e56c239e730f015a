"""``analyze``: reductions, model comparison, sweeps and figures from recorded bags (no ROS).

    ros2 run superb_experiments analyze PATH [--baseline PATH] [--json] [--plots DIR]

PATH is a run folder (a bag plus run.yaml) or a campaign folder of runs. Runs that were not
completed (stop reason aborted, crashed, interrupted, or none) are listed with their status but
left out of the reductions (--include-aborted keeps them). Exit code 0 when every run was
analysed, 2 when a run could not be (the message names the bag and the problem).
"""

from __future__ import annotations

import argparse
import json
import sys

from superb_experiments.analysis.bagsource import BagError
from superb_experiments.analysis.run import AnalysisOptions


def build_parser() -> argparse.ArgumentParser:
    d = AnalysisOptions()
    ap = argparse.ArgumentParser(
        prog="analyze", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("path", help="run folder or campaign folder")
    ap.add_argument("--baseline", help="campaign (or run) folder with the runs to compare "
                    "against (e.g. the unbalanced runs)")
    ap.add_argument("--json", action="store_true", help="print the JSON document instead of "
                    "Markdown tables")
    ap.add_argument("--plots", metavar="DIR", help="write PNG figures into DIR")
    ap.add_argument("--csv", metavar="DIR", help="write runs.csv, reductions.csv, sweeps.csv")
    ap.add_argument("--include-aborted", action="store_true",
                    help="use aborted, crashed, interrupted and incomplete runs in the "
                    "reductions too (they stay flagged)")
    ap.add_argument("--lowpass-hz", type=float, default=d.lowpass_hz,
                    help="zero-phase Butterworth low-pass for the reported maxima, Hz "
                    "(0 = raw; default %(default)s)")
    ap.add_argument("--tare-s", type=float, default=d.tare_s,
                    help="tare window at the start of the recording, s (0 = none; default "
                    "%(default)s)")
    ap.add_argument("--post-s", type=float, default=d.post_s,
                    help="window extends this long after the motion, s (default %(default)s)")
    ap.add_argument("--pre-s", type=float, default=d.pre_s,
                    help="window starts this long before the motion, s (default %(default)s)")
    ap.add_argument("--setpoint-rate", type=float, default=d.setpoint_rate,
                    help="Hz between the cycles batched in one drive/setpoints message "
                    "(default %(default)s)")
    ap.add_argument("--joint-time", choices=("auto", "stamps", "motion"), default=d.joint_time,
                    help="time axis for differentiating joint_states: their stamps, the "
                    "motion's own spacing dq / mean(qd), or auto (the motion's where the stamps "
                    "disagree with it; default %(default)s; docs/analysis.md)")
    ap.add_argument("--model", default=d.model_params,
                    help="superb_kinematics parameter set or YAML path (default %(default)s)")
    ap.add_argument("--min-coherence", type=float, default=d.sweep_min_coherence,
                    help="coherence gate of sweep resonance peaks (default %(default)s)")
    ap.add_argument("--peak-prominence-db", type=float, default=d.sweep_prominence_db,
                    help="prominence of a sweep resonance peak, dB (default %(default)s)")
    ap.add_argument("--min-channels", type=int, choices=(1, 2, 3), default=d.sweep_min_channels,
                    help="a sweep resonance counts when found in at least this many of Fx, Fy, "
                    "Mz (default %(default)s)")
    return ap


def main(argv: list[str] | None = None) -> int:
    try:
        from rclpy.utilities import remove_ros_args

        args_in = remove_ros_args(sys.argv if argv is None else ["analyze", *argv])[1:]
    except ImportError:  # analysis must run without ROS
        args_in = sys.argv[1:] if argv is None else argv
    args = build_parser().parse_args(args_in)
    opts = AnalysisOptions(lowpass_hz=args.lowpass_hz, tare_s=args.tare_s, post_s=args.post_s,
                           pre_s=args.pre_s, setpoint_rate=args.setpoint_rate,
                           model_params=args.model, joint_time=args.joint_time,
                           sweep_min_coherence=args.min_coherence,
                           sweep_prominence_db=args.peak_prominence_db,
                           sweep_min_channels=args.min_channels)
    if opts.lowpass_hz < 0 or opts.tare_s < 0:
        print("analyze: --lowpass-hz and --tare-s must be >= 0", file=sys.stderr)
        return 1
    from superb_experiments.analysis.campaign import analyze_campaign
    from superb_experiments.analysis.report import markdown, to_json, write_csv

    try:
        res = analyze_campaign(args.path, args.baseline, opts,
                               include_excluded=args.include_aborted)
    except BagError as err:
        print(f"analyze: {err}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(to_json(res), indent=2))
    else:
        print(markdown(res), end="")
    if args.csv:
        write_csv(res, args.csv)
    if args.plots:
        from superb_experiments.analysis.plots import plot_campaign

        for p in plot_campaign(res, args.plots, opts.lowpass_hz):
            print(f"analyze: wrote {p}", file=sys.stderr)
    use = "used anyway (--include-aborted)" if args.include_aborted else \
        "left out of the reductions"
    for r in res.excluded:
        print(f"analyze: {r.id}: run {r.status} (stop reason: {r.stop_reason or 'none'}): "
              f"{use}", file=sys.stderr)
    for k in res.skipped:
        print(f"analyze: {k.id}: run {k.status} (stop reason: {k.stop_reason or 'none'}), bag "
              f"not analysable: {k.error}", file=sys.stderr)
    for e in res.errors:
        print(f"analyze: {e}", file=sys.stderr)
    return 2 if res.errors else 0


if __name__ == "__main__":
    sys.exit(main())

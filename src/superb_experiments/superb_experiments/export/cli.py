"""``export``: recorded runs as per-sample tables for pandas, pyarrow, MATLAB (no ROS needed).

    ros2 run superb_experiments export RUN|CAMPAIGN [--format parquet|csv] [--out DIR]

A run folder becomes DIR/<run_id>/ with loadcells (one row per 10 kHz sample: time, sample
index, Fx, Fy, Mz, cell forces, raw counts, saturation), joint_states (one row per message),
setpoints (one row per SYNC cycle, when recorded) and run.json (the run metadata). A campaign
folder becomes DIR/<campaign>/ with one such folder per run plus runs (one row per run with its
status and metadata). Units are in the column names (fx_N, position_actuator_1_rad) and, in
Parquet, in each field's metadata. Exit code 0 when everything was exported, 2 when a run could
not be (the message names the bag and the problem), 1 for bad options or existing files.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from superb_experiments.analysis.bagsource import BagError, is_run_dir
from superb_experiments.export.core import ExportOptions, export_campaign, export_run
from superb_experiments.export.tables import FORMATS

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    d = ExportOptions()
    ap = argparse.ArgumentParser(prog="export", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("path", help="run folder (bag + run.yaml) or campaign folder of runs")
    ap.add_argument("--format", choices=tuple(FORMATS), default=d.fmt,
                    help="table format (default %(default)s)")
    ap.add_argument("--out", default="export", metavar="DIR",
                    help="output folder (default ./%(default)s)")
    ap.add_argument("--overwrite", action="store_true", help="replace existing tables")
    ap.add_argument("--setpoint-rate", type=float, default=d.setpoint_rate,
                    help="Hz between the cycles batched in one drive/setpoints message "
                    "(default %(default)s)")
    ap.add_argument("--quiet", action="store_true", help="no progress lines")
    return ap


class _Progress:
    """A line on stderr at most every ``period`` s: run, percentage of its messages."""

    def __init__(self, period: float = 2.0) -> None:
        self.period = period
        self.last = time.monotonic()

    def __call__(self, run_id: str, done: int, total: int) -> None:
        now = time.monotonic()
        if done < total and now - self.last < self.period:
            return
        self.last = now
        pct = 100.0 * done / total if total else 100.0
        print(f"export: {run_id}: {pct:.0f} % ({done} of {total} messages)", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    try:
        from rclpy.utilities import remove_ros_args

        args_in = remove_ros_args(sys.argv if argv is None else ["export", *argv])[1:]
    except ImportError:  # export must run without ROS
        args_in = sys.argv[1:] if argv is None else argv
    args = build_parser().parse_args(args_in)
    if not args.setpoint_rate > 0:
        print("export: --setpoint-rate must be > 0", file=sys.stderr)
        return 1
    opts = ExportOptions(fmt=args.format, setpoint_rate=args.setpoint_rate,
                         overwrite=args.overwrite)
    progress = None if args.quiet else _Progress()
    path = Path(args.path)
    try:
        if is_run_dir(path):
            res = export_run(path, args.out, opts, progress)
            for name, f in res.files.items():
                print(f"export: wrote {f} ({res.rows[name]} rows)", file=sys.stderr)
            return 0
        results, errors, table = export_campaign(path, args.out, opts, progress)
    except FileExistsError as err:
        print(f"export: {err}", file=sys.stderr)
        return 1
    except BagError as err:
        print(f"export: {err}", file=sys.stderr)
        return 2
    for res in results:
        print(f"export: {res.run_id}: {res.rows.get('loadcells', 0)} samples -> {res.path}",
              file=sys.stderr)
    print(f"export: wrote {table} ({len(results)} runs)", file=sys.stderr)
    for e in errors:
        print(f"export: {e}", file=sys.stderr)
    return 2 if errors else 0


if __name__ == "__main__":
    sys.exit(main())

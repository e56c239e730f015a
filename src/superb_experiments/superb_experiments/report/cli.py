"""``report``: one self-contained HTML page of a campaign, from its bags alone (no ROS).

    ros2 run superb_experiments report CAMPAIGN [--baseline CAMPAIGN] [--out FILE]

The page holds the campaign (plan, dates, commit, as-built, settings), the run log, the
reductions table (with the thesis' measured values for a campaign of the thesis plan), the
reactions of every matched pair against time, the settling times, the Bode plots of the
sweeps, and the identification (which counter-mass to change, by how much, what the model
predicts after it, what could not be identified). With --baseline: the baseline's figures
and tables beside this campaign's, and the change of every comparable reduction.
Figures are inline SVG; the page needs no network and no script (docs/report.md). Exit code
0 when written, 2 when a bag could not be read (the page is written and names it) or when
there is nothing to report (no completed run: nothing is written), 1 for bad options.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from superb_experiments.analysis.options import AnalysisOptions


def build_parser() -> argparse.ArgumentParser:
    d = AnalysisOptions()
    ap = argparse.ArgumentParser(prog="report", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("campaign", help="campaign folder (run folders of bags)")
    ap.add_argument("--baseline", help="campaign folder to compare against (before a change)")
    ap.add_argument("--out", help="HTML file to write (default CAMPAIGN/report.html)")
    ap.add_argument("--lowpass-hz", type=float, default=d.lowpass_hz,
                    help="the analysis' zero-phase low-pass for the maxima and the figures, Hz "
                    "(0 = raw; default %(default)s; as analyze --lowpass-hz)")
    ap.add_argument("--model", default=d.model_params,
                    help="superb_kinematics parameter set or YAML path (default %(default)s)")
    ap.add_argument("--min-coherence", type=float, default=d.sweep_min_coherence,
                    help="coherence below which a sweep's bins are not trusted (default "
                    "%(default)s)")
    ap.add_argument("--cutoff-hz", type=float, default=30.0,
                    help="identify's low-pass, Hz (default %(default)s; as identify "
                    "--cutoff-hz)")
    return ap


def main(argv: list[str] | None = None) -> int:
    try:
        from rclpy.utilities import remove_ros_args

        args_in = remove_ros_args(sys.argv if argv is None else ["report", *argv])[1:]
    except ImportError:  # the report runs without ROS
        args_in = sys.argv[1:] if argv is None else argv
    ns = build_parser().parse_args(args_in)
    if ns.lowpass_hz < 0 or not 0 < ns.min_coherence <= 1 or ns.cutoff_hz < 0:
        print("report: --lowpass-hz and --cutoff-hz must be >= 0, --min-coherence in (0, 1]",
              file=sys.stderr)
        return 1
    from superb_experiments.analysis.bagsource import BagError
    from superb_experiments.report.build import ReportError, build_report
    from superb_experiments.report.render import render

    opts = AnalysisOptions(lowpass_hz=ns.lowpass_hz, model_params=ns.model,
                           sweep_min_coherence=ns.min_coherence)
    t0 = time.monotonic()
    try:
        rep = build_report(ns.campaign, ns.baseline, opts, cutoff_hz=ns.cutoff_hz)
    except (ReportError, BagError) as err:
        print(f"report: {err}", file=sys.stderr)
        return 2
    out = Path(ns.out) if ns.out else Path(ns.campaign) / "report.html"
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(render(rep), encoding="utf-8")
    except OSError as err:
        print(f"report: cannot write {out}: {err}", file=sys.stderr)
        return 2
    errors = [*rep.analysis.errors, *(rep.baseline.analysis.errors if rep.baseline else [])]
    for e in errors:
        print(f"report: not readable: {e}", file=sys.stderr)
    print(f"report: wrote {out} ({out.stat().st_size / 1e6:.2f} MB, "
          f"{time.monotonic() - t0:.1f} s)")
    return 2 if errors else 0


if __name__ == "__main__":
    sys.exit(main())

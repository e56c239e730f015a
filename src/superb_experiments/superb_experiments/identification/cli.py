"""``identify``: which counter-mass to change, and by how much, from a campaign's bags (no ROS).

    ros2 run superb_experiments identify CAMPAIGN [--json] [--plots DIR] [--write-overlay PATH]
    ros2 run superb_experiments identify --design [--target-sigma-g 3] [--max-runs 30]
                                         [--noise-from CAMPAIGN] --out plan.yaml

Fits the base reactions of the campaign's profile runs (balanced and unbalanced) to the model's
inertial parameters, names what the runs cannot identify, and recommends, per counter-mass,
the grams to add or remove at its design position (and an angle off the link), the extra
inertia, and the reactions predicted after the change (docs/identification.md). Reads the bags
only. ``--write-overlay`` writes the recommendation as an as-built overlay (a ``trim``
section) that the simulated rig applies on top of its own (sim_rig as_built:=thesis,PATH).
Exit code 0 with a recommendation for every DoF that has balanced runs, 2 when no profile run
could be used.

``--design`` runs nothing and reads no bags unless ``--noise-from``: it chooses the runs of an
identification campaign (poses, accelerations, directions, repetitions) that bring every
counter-mass' mass error to ``--target-sigma-g`` in the fewest runs, within the planner's
workspace, torque and velocity checks and the load cells' range, prints the predicted
uncertainties and correlations and what the plan cannot identify or separate, and writes the
plan for ``campaign`` (``--out``). Noise: measured at rest in ``--noise-from``'s bags (before
each run's motion), else the simulated DAQ's levels. Exit code 0 when the target is reached,
1 when not (the plan is still written), 2 on bad input.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from superb_kinematics.params import ModelParams

from superb_experiments.analysis.run import AnalysisOptions
from superb_experiments.identification.core import Identification
from superb_experiments.identification.data import DEFAULT_CUTOFF_HZ, CampaignData


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="identify", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("campaign", nargs="?", help="campaign folder (runs of bags); not with "
                    "--design")
    ap.add_argument("--expect", metavar="JSON", help="the --json document of the campaign "
                    "the change came from: compare this campaign's measured force reductions "
                    "with its prediction (key closed_loop)")
    ap.add_argument("--baseline", metavar="CAMPAIGN", help="unbalanced runs from this "
                    "campaign for the reductions (a campaign after a change runs balanced only)")
    ap.add_argument("--lowpass-hz", type=float, default=20.0, help="--expect: the analysis' "
                    "low-pass for the measured reductions (default %(default)s: the rigid-body "
                    "band)")
    ap.add_argument("--design", action="store_true", help="design an identification "
                    "campaign instead (writes a plan, runs nothing)")
    ap.add_argument("--target-sigma-g", type=float, default=3.0, help="--design: target "
                    "standard deviation per counter-mass, g (default %(default)s)")
    ap.add_argument("--max-runs", type=int, default=30, help="--design: at most this many "
                    "runs, repetitions included (default %(default)s)")
    ap.add_argument("--noise-from", metavar="CAMPAIGN", help="--design: measure the noise at "
                    "rest in this campaign's bags (default: the simulated DAQ's levels)")
    ap.add_argument("--out", metavar="PLAN", help="--design: write the plan here (YAML)")
    ap.add_argument("--cell-gain-sigma", type=float, default=None, metavar="FRACTION",
                    help="standard deviation of the x load cells' gains relative to the y "
                    "cell's (default: the +-0.1 %% precision class, 8.2e-4; after a known-load "
                    "calibration: its uncertainty)")
    ap.add_argument("--name", default="identification", help="--design: campaign name of the "
                    "plan (default %(default)s)")
    ap.add_argument("--json", action="store_true", help="print the JSON document")
    ap.add_argument("--plots", metavar="DIR", help="write measured vs fitted reactions (PNG)")
    ap.add_argument("--write-overlay", metavar="PATH", help="write the recommendation as an "
                    "as-built overlay")
    ap.add_argument("--model", default="superb", help="nominal parameter set or YAML path "
                    "(default %(default)s)")
    ap.add_argument("--cutoff-hz", type=float, default=DEFAULT_CUTOFF_HZ,
                    help="zero-phase low-pass of measurement and regressor, Hz "
                    "(default %(default)s)")
    ap.add_argument("--rcond", type=float, default=1e-3, help="singular values below this "
                    "fraction of the largest count as not excited (default %(default)s)")
    return ap


def plot(data: CampaignData, res: Identification, params: ModelParams, out: Path) -> list[Path]:
    """Measured (low-passed) vs identified vs nominal reactions of every run used."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from superb_experiments.identification.regressor import parameter_vector

    est = res.estimate
    if est is None:
        return []
    out.mkdir(parents=True, exist_ok=True)
    files = []
    for d in data.runs:
        r = d.rows
        nominal = r.Y @ parameter_vector(params, r.build)
        fitted = nominal + r.Y @ est.delta[est.block(r.build)]
        meas = r.b + nominal
        fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
        for c, (ax, label) in enumerate(zip(axes, ("Fx [N]", "Fy [N]", "Mz [N m]"),
                                            strict=True)):
            n = np.arange(meas.shape[0])
            ax.plot(n, meas[:, c], color="k", lw=1.0, label="measured")
            ax.plot(n, fitted[:, c], color="tab:blue", lw=1.0, label="identified")
            ax.plot(n, nominal[:, c], color="tab:gray", lw=0.8, ls="--", label="nominal")
            ax.set_ylabel(label)
        axes[0].legend(loc="upper right", fontsize=8)
        axes[0].set_title(f"{r.id} (DoF {r.dof}, {r.build})")
        axes[-1].set_xlabel("joint-state sample in the window")
        path = out / f"identify-{r.id}.png"
        fig.tight_layout()
        fig.savefig(path, dpi=150)
        plt.close(fig)
        files.append(path)
    return files


def run_design(ns: argparse.Namespace) -> int:
    """``--design``: choose, print, write the plan."""
    import numpy as np
    import yaml
    from superb_kinematics.params import load_params

    from superb_experiments.identification.design import design, format_design, noise_of
    from superb_experiments.sequencing.plans import PlanError, parse_plan

    if ns.campaign:
        print("identify: --design takes no CAMPAIGN (use --noise-from)", file=sys.stderr)
        return 2
    if ns.cell_gain_sigma is not None and not ns.cell_gain_sigma > 0:
        print("identify: --cell-gain-sigma must be > 0", file=sys.stderr)
        return 2
    if not ns.target_sigma_g > 0 or ns.max_runs < 1:
        print("identify: --target-sigma-g must be > 0 and --max-runs >= 1", file=sys.stderr)
        return 2
    if not ns.out and not ns.json:
        print("identify: --design needs --out PLAN (or --json)", file=sys.stderr)
        return 2
    params = load_params(ns.model)
    noise = None
    if ns.noise_from:
        from superb_experiments.analysis.campaign import analyze_campaign

        result = analyze_campaign(ns.noise_from, opts=AnalysisOptions(model_params=ns.model))
        rest = []
        for r in result.runs:
            s = r.series
            if r.motion_window_s is None or "t" not in s or len(s["t"]) == 0:
                continue
            t = np.asarray(s["t"])
            pre = t < r.motion_window_s[0] - 0.05
            if pre.sum() >= 200:
                rest.append(np.stack([np.asarray(s[c])[pre] for c in ("fx", "fy", "mz")], -1))
        if not rest:
            print(f"identify: {ns.noise_from}: no run with 0.2 s at rest before its motion",
                  file=sys.stderr)
            return 2
        fs = 1.0 / float(np.median(np.diff(np.asarray(result.runs[0].series["t"]))))
        w = np.concatenate([x - x.mean(axis=0) for x in rest])
        noise = noise_of(w, fs, ns.cutoff_hz, f"at rest in {ns.noise_from} ({len(rest)} runs)")
    d = design(params, ns.target_sigma_g * 1e-3, ns.max_runs, noise, rcond=ns.rcond,
               cutoff_hz=ns.cutoff_hz, cell_gain_sigma=ns.cell_gain_sigma)
    doc = d.plan_document(ns.name)
    try:
        parse_plan(doc, ns.out or "<design>")  # the campaign's own plan reading
    except PlanError as exc:  # pragma: no cover - a design bug
        print(f"identify: the designed plan does not parse: {exc}", file=sys.stderr)
        return 2
    if ns.json:
        print(json.dumps(d.summary(), indent=2))
    else:
        print(format_design(d))
    if ns.out:
        Path(ns.out).write_text(
            "# Designed by `identify --design` (docs/identification.md): run it with\n"
            f"#   ros2 run superb_experiments campaign {ns.out}\n"
            + yaml.safe_dump(doc, sort_keys=False), encoding="utf-8")
        print(f"wrote {ns.out}", file=sys.stderr)
    return 0 if d.reached else 1


def main(argv: list[str] | None = None) -> int:
    ns = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    if ns.design:
        return run_design(ns)
    if not ns.campaign:
        print("identify: CAMPAIGN is required (or --design)", file=sys.stderr)
        return 2
    from superb_kinematics.as_built import write_overlay
    from superb_kinematics.params import load_params

    from superb_experiments.identification.core import format_text, identify
    from superb_experiments.identification.data import load_campaign
    from superb_experiments.identification.recommendation import overlay

    params = load_params(ns.model)
    path = Path(ns.campaign)
    if not path.is_dir():
        print(f"identify: {path} is not a folder", file=sys.stderr)
        return 2
    previous = None
    if ns.expect:
        try:
            previous = json.loads(Path(ns.expect).read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            print(f"identify: --expect {ns.expect}: {exc}", file=sys.stderr)
            return 2
    opts = AnalysisOptions(model_params=ns.model,
                           lowpass_hz=ns.lowpass_hz if previous is not None else 0.0)
    data = load_campaign(params, path, opts, ns.cutoff_hz, baseline=ns.baseline)
    from superb_experiments.identification.core import CELL_GAIN_SIGMA

    res = identify(params, data, rcond=ns.rcond,
                   cell_gain_sigma=ns.cell_gain_sigma or CELL_GAIN_SIGMA)
    summary = res.summary()
    if previous is not None and data.analysis is not None:
        from superb_experiments.identification.closed_loop import compare

        summary["closed_loop"] = compare(previous, data.analysis, ns.lowpass_hz)
    if ns.json:
        print(json.dumps(summary, indent=2))
    else:
        print(format_text(res))
        for c in summary.get("closed_loop", []):
            floor = c["noise_floor_force_reduction"]
            print(f"closed loop DoF {c['dof']} {c['peak_tip_accel_g']} G: measured force "
                  f"reduction {c['measured_force_reduction']:.2%}, predicted "
                  f"{c['predicted_force_reduction']:.2%} +- {c['predicted_sigma']:.2%}, noise "
                  f"floor {'-' if floor is None else f'{floor:.2%}'}: {c['verdict']}")
    if ns.plots and data.runs:
        for f in plot(data, res, params, Path(ns.plots)):
            print(f"wrote {f}", file=sys.stderr)
    if ns.write_overlay:
        if not res.recommendations:
            print("identify: no recommendation to write (see not_identifiable)", file=sys.stderr)
            return 2
        doc = overlay(res.recommendations, res.campaign)
        write_overlay(ns.write_overlay, doc, header=(
            f"Counter-mass changes recommended by `identify` from campaign {res.campaign}.\n"
            "Apply on top of the rig's as-built: sim_rig as_built:=<as-built>,<this file>."))
        print(f"wrote {ns.write_overlay}", file=sys.stderr)
    return 0 if data.runs else 2


if __name__ == "__main__":
    sys.exit(main())

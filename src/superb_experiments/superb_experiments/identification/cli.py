"""``identify``: which counter-mass to change, and by how much, from a campaign's bags (no ROS).

    ros2 run superb_experiments identify CAMPAIGN [--json] [--plots DIR] [--write-overlay PATH]

Fits the base reactions of the campaign's profile runs (balanced and unbalanced) to the model's
inertial parameters, names what the runs cannot identify, and recommends, per counter-mass,
the grams to add or remove at its design position (and an angle off the link), the extra
inertia, and the reactions predicted after the change (docs/identification.md). Reads the bags
only. ``--write-overlay`` writes the recommendation as an as-built overlay (a ``trim``
section) that the simulated rig applies on top of its own (sim_rig as_built:=thesis,PATH).
Exit code 0 with a recommendation for every DoF that has balanced runs, 2 when no profile run
could be used.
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
    ap.add_argument("campaign", help="campaign folder (runs of bags)")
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


def main(argv: list[str] | None = None) -> int:
    ns = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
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
    data = load_campaign(params, path, AnalysisOptions(model_params=ns.model), ns.cutoff_hz)
    res = identify(params, data, rcond=ns.rcond)
    if ns.json:
        print(json.dumps(res.summary(), indent=2))
    else:
        print(format_text(res))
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

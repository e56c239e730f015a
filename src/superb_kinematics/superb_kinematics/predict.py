"""``predict``: plan a single-actuator move and predict torques and base reactions."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

from superb_kinematics.dynamics import base_reactions, reduced_inertia, shaking
from superb_kinematics.params import COUNTER_MASS_READINGS, ModelParams, ParamsError, load_params
from superb_kinematics.profiles import ProfileLimitError, Trajectory, plan_single_actuator


def predict_move(params: ModelParams, dof: int, from_theta_deg: Sequence[float],
                 to_theta_deg: Sequence[float],
                 peak_tip_accel_g: float, rate_hz: float = 10000.0
                 ) -> tuple[dict[str, Any], Trajectory]:
    """Plan the move (balanced feedforward) and compare balanced and unbalanced reactions."""
    traj = plan_single_actuator(params, dof, np.radians(from_theta_deg),
                                np.radians(to_theta_deg), peak_tip_accel_g=peak_tip_accel_g,
                                rate_hz=rate_hz)
    out: dict[str, Any] = {
        "params": params.name, "dof": dof,
        "from_theta_deg": list(map(float, from_theta_deg)),
        "to_theta_deg": list(map(float, to_theta_deg)),
        "duration_s": traj.duration,
        "peak_tip_accel_g": traj.peak_tip_accel_g,
        "peak_torque_nm": traj.peak_torque_nm,
        "max_reduced_inertia": float(reduced_inertia(params, traj.q)[:, dof - 1].max()),
    }
    for build in ("balanced", "unbalanced"):
        s = shaking(*base_reactions(params, traj.q, traj.qd, traj.qdd, build))
        out[build] = {"max_force_n": s.max_force_n, "max_moment_nm": s.max_moment_nm}
    out["force_reduction"] = 1.0 - out["balanced"]["max_force_n"] / out["unbalanced"][
        "max_force_n"]
    out["moment_reduction"] = 1.0 - out["balanced"]["max_moment_nm"] / out["unbalanced"][
        "max_moment_nm"]
    return out, traj


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="predict", description=__doc__)
    parser.add_argument("--params", default="superb", help="superb | ds4 | path to a YAML file")
    parser.add_argument("--counter-mass-reading", default="corrected",
                        choices=COUNTER_MASS_READINGS)
    parser.add_argument("--dof", type=int, choices=(1, 2), required=True)
    parser.add_argument("--from-theta", type=float, nargs=2, required=True, metavar=("T1", "T2"),
                        help="start parallelogram angles, deg")
    parser.add_argument("--to-theta", type=float, nargs=2, required=True, metavar=("T1", "T2"),
                        help="goal parallelogram angles, deg")
    parser.add_argument("--peak-tip-accel", type=float, required=True, metavar="G",
                        help="target peak tip acceleration, G")
    parser.add_argument("--rate", type=float, default=10000.0, help="sample rate, Hz")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    try:
        params = load_params(args.params, counter_mass_reading=args.counter_mass_reading)
        out, _ = predict_move(params, args.dof, args.from_theta, args.to_theta,
                              args.peak_tip_accel, args.rate)
    except (ParamsError, ProfileLimitError) as exc:
        print(f"predict: refused: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(out))
    else:
        print(f"dof {args.dof} move {args.from_theta} -> {args.to_theta} deg")
        print(f"duration {out['duration_s']:.4f} s, peak tip accel "
              f"{out['peak_tip_accel_g']:.3f} G, peak torque {out['peak_torque_nm']:.2f} Nm, "
              f"max reduced inertia {out['max_reduced_inertia']:.4f} kg m^2")
        for build in ("balanced", "unbalanced"):
            print(f"{build:>10}: max force {out[build]['max_force_n']:.4f} N, max moment "
                  f"{out[build]['max_moment_nm']:.4f} Nm (about the origin)")
        print(f"reduction: force {100 * out['force_reduction']:.2f} %, moment "
              f"{100 * out['moment_reduction']:.2f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Speed of the Super-B model: FK+IK poses per second, reactions for a 10,000-sample trajectory.

Usage: PYTHONPATH=src/superb_kinematics python benchmarks/model_speed.py [--json]
Each figure is the best of several repeats (the machine is shared).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from superb_kinematics.dynamics import base_reactions, forward_dynamics, inverse_dynamics
from superb_kinematics.kinematics import (
    inverse_kinematics,
    q_from_theta,
    theta_from_q,
    tip_position,
)
from superb_kinematics.params import load_params
from superb_kinematics.profiles import plan_single_actuator


def _best(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--poses", type=int, default=1_000_000)
    args = parser.parse_args()
    p = load_params("superb")
    rng = np.random.default_rng(0)
    lim = p.limits
    th = np.stack((rng.uniform(*lim.theta1, args.poses), rng.uniform(*lim.theta2, args.poses)),
                  -1)
    q = q_from_theta(p, th)

    def fk_ik() -> None:
        xy = tip_position(p, theta_from_q(p, q))  # FK: q -> xy
        inverse_kinematics(p, xy)                  # IK: xy -> q

    t_fkik = _best(fk_ik, 3)
    traj = plan_single_actuator(p, 1, np.radians([30, 135]), np.radians([60, 135]),
                                peak_tip_accel_g=8.0, rate_hz=1000.0)
    n = 10_000
    idx = np.linspace(0, len(traj.t) - 1, n).astype(int)
    tq, tqd, tqdd = traj.q[idx], traj.qd[idx], traj.qdd[idx]
    t_react = _best(lambda: base_reactions(p, tq, tqd, tqdd, "balanced"), 10)
    t_tau = _best(lambda: inverse_dynamics(p, tq, tqd, tqdd), 10)
    q1, qd1, tau1 = tq[5000], tqd[5000], np.array([10.0, -3.0])
    reps = 2000
    t_fd1 = _best(lambda: [forward_dynamics(p, q1, qd1, tau1) for _ in range(reps)], 3) / reps
    out = {
        "fk_ik_poses_per_s": args.poses / t_fkik,
        "reactions_10k_samples_ms": 1e3 * t_react,
        "inverse_dynamics_10k_samples_ms": 1e3 * t_tau,
        "forward_dynamics_single_us": 1e6 * t_fd1,
    }
    if args.json:
        print(json.dumps(out))
    else:
        print(f"FK+IK: {out['fk_ik_poses_per_s']:.3e} poses/s ({args.poses} poses)")
        print(f"base reactions, 10,000 samples: {out['reactions_10k_samples_ms']:.2f} ms")
        print(f"inverse dynamics, 10,000 samples: {out['inverse_dynamics_10k_samples_ms']:.2f} ms")
        print(f"forward dynamics, one sample: {out['forward_dynamics_single_us']:.1f} us")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

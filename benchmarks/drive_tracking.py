"""Tracking of a thesis-style 8 G single-actuator S-curve on the simulated rig, with and without
the model feedforward in the CiA 402 torque offset (0x60B2).

What runs: the plant (superb_kinematics dynamics, balanced build, friction), the two simulated
CiA 402 drives (PID at 10 kHz + torque offset, lock-step with SYNC) and the production drive
master core (superb_drivers.drive.master, as used by drive_node) on one python-can virtual bus,
SYNC at 1 kHz from the master's setpoint thread. Actuator 1 is locked (thesis protocol);
actuator 2 moves theta2 150 -> 120 deg at theta1 = 45 deg (jerk-limited, planned by
superb_kinematics.profiles.plan_single_actuator for an 8 G peak tip acceleration) and back.

The tracking error is the master's: |setpoint - actual| per SYNC cycle, the actual position
coming back in the TPDO of the following SYNC. The setpoint period statistics are the measured
intervals between SYNC frames sent by the master during the runs.

    python benchmarks/drive_tracking.py --json
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np


def run(peak_g: float, repeats: int) -> dict:
    from superb_drivers.drive.bus import make_bus
    from superb_drivers.drive.limits import model_axis_limits, resample
    from superb_drivers.drive.master import DriveMaster, MasterConfig
    from superb_drivers.sim.drive import SimulatedDriveSet
    from superb_drivers.sim.plant import make_plant
    from superb_kinematics.params import load_params
    from superb_kinematics.profiles import plan_single_actuator

    sys.setswitchinterval(5e-4)
    params = load_params("superb")
    start = np.radians([45.0, 150.0])
    goal = np.radians([45.0, 120.0])
    out_traj = plan_single_actuator(params, 2, start, goal, peak_tip_accel_g=peak_g)
    back_traj = plan_single_actuator(params, 2, goal, start, peak_tip_accel_g=peak_g)
    channel = f"bench_{time.monotonic_ns()}"
    plant = make_plant(params, "balanced", tuple(out_traj.q[0]))
    sim = SimulatedDriveSet(plant, make_bus("virtual", channel), (1, 2)).start()
    l1, l2 = model_axis_limits(params)
    cfg = MasterConfig(limits={"actuator_1": l1, "actuator_2": l2}, following_error_limit=0.2,
                       drive_following_error_window=0.5)
    master = DriveMaster(cfg, make_bus("virtual", channel),
                         lock_actuator=plant.set_locked).start()
    results: dict[str, list[float]] = {"without_feedforward": [], "with_feedforward": []}
    try:
        master.set_lock("actuator_1", True, confirmed=True)
        master.command(1, ["actuator_2"])
        master.wait_cycles(50)
        lost0 = master.lost_sync_cycles
        n_periods0 = len(master.sync_periods())
        for _ in range(repeats):
            for key, ff in (("without_feedforward", False), ("with_feedforward", True)):
                errs = []
                for tr in (out_traj, back_traj):
                    tau = tr.tau_ff[:, 1:2] if ff else None
                    traj = resample(["actuator_2"], tr.t - tr.t[0], tr.q[:, 1:2], tau, 1e-3)
                    r = master.start_profile(traj)
                    if not r.done.wait(10.0):
                        raise RuntimeError("profile did not finish")
                    if not r.success:
                        raise RuntimeError(f"profile failed: {r.message}")
                    errs.append(r.max_tracking_error)
                    master.wait_cycles(100)  # settle
                results[key].append(max(errs))
        periods = master.sync_periods()[n_periods0:]
        lost = master.lost_sync_cycles - lost0
    finally:
        master.close()
        sim.stop()
    without = float(np.max(results["without_feedforward"]))
    with_ff = float(np.max(results["with_feedforward"]))
    return {
        "profile": {"dof": 2, "theta_start_deg": [45.0, 150.0], "theta_goal_deg": [45.0, 120.0],
                    "peak_tip_accel_g": float(out_traj.peak_tip_accel_g),
                    "duration_s": float(out_traj.duration),
                    "peak_torque_nm": float(out_traj.peak_torque_nm),
                    "moves_per_case": 2 * repeats},
        "setpoint_period_nominal_s": cfg.sync_period,
        "setpoint_period_p50_s": float(np.percentile(periods, 50)),
        "setpoint_period_p99_s": float(np.percentile(periods, 99)),
        "lost_sync_cycles": int(lost),
        "sync_cycles_measured": int(periods.size),
        "tracking_error_max_rad": {"without_feedforward": without, "with_feedforward": with_ff},
        "feedforward_reduction_factor": without / with_ff if with_ff > 0 else float("inf"),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    parser.add_argument("--peak-g", type=float, default=8.0, help="peak tip acceleration, g")
    parser.add_argument("--repeats", type=int, default=2, help="out-and-back moves per case")
    ns = parser.parse_args(argv)
    res = run(ns.peak_g, ns.repeats)
    if ns.json:
        print(json.dumps(res, indent=2))
    else:
        for k, v in res.items():
            print(f"{k}: {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""``model_report``: print the key figures of a parameter set (text or one JSON object)."""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

import numpy as np

from superb_kinematics import balance
from superb_kinematics.dynamics import reduced_inertia
from superb_kinematics.kinematics import actuator_pivots, q_from_theta, tip_position
from superb_kinematics.params import COUNTER_MASS_READINGS, ModelParams, ParamsError, load_params
from superb_kinematics.workspace import theta_grid, workspace_bounds

REPORT_POSES_DEG = ((45.0, 135.0), (30.0, 135.0), (45.0, 150.0))


def build_report(params: ModelParams) -> dict[str, Any]:
    """All figures as plain JSON-ready types (SI units, angles in degrees where named _deg)."""
    e1 = balance.eq1_sides(params)
    grid = theta_grid(params, 61)
    cim = balance.cim_inertia_about_origin(params, grid)
    centre = np.radians(REPORT_POSES_DEG[0])
    red = reduced_inertia(params, q_from_theta(params, centre))
    poses = []
    for th in REPORT_POSES_DEG:
        t = np.radians(th)
        poses.append({"theta_deg": list(th),
                      "q_deg": [float(v) for v in np.degrees(q_from_theta(params, t))],
                      "xy_m": [float(v) for v in tip_position(params, t)]})
    cases = {}
    for dof in (1, 2):
        c = balance.case_ii(params, dof)
        cases[f"dof{dof}"] = {"eq9_kgm": c.residual_eq9, "eq10_kgm": c.residual_eq10,
                              "eq11_kgm2": c.residual_eq11, "eq12_kgm2": c.residual_eq12}
    return {
        "params": params.name,
        "counter_mass_reading": params.counter_mass_reading,
        "eq1": {"parallelogram": e1.parallelogram,
                "counter_parallelogram": e1.counter_parallelogram,
                "relative_residual": e1.relative_residual},
        "cim_rotation_inertia": {"min": float(cim.min()), "max": float(cim.max())},
        "reduced_inertia_at_actuator": {"dof1": float(red[0]), "dof2": float(red[1]),
                                        "theta_deg": list(REPORT_POSES_DEG[0])},
        "moving_mass_ratio": balance.moving_mass_ratio(params),
        "moving_mass_kg": {"balanced": balance.moving_mass(params, "balanced"),
                           "unbalanced": balance.moving_mass(params, "unbalanced")},
        "poses": poses,
        "workspace": workspace_bounds(params),
        "ground_angle_deg": [math.degrees(fb.ground_angle) for fb in params.four_bars],
        "theta_m_deg": [math.degrees(v) for v in balance.theta_m(params)],
        "actuator_pivots_m": actuator_pivots(params).tolist(),
        "case_ii_residuals": cases,
    }


def _text(rep: dict[str, Any]) -> str:
    lines = [f"Super-B model report: params={rep['params']} "
             f"(counter masses: {rep['counter_mass_reading']})",
             f"eq. 1  parallelogram {rep['eq1']['parallelogram']:.9g} kg m^2, counter "
             f"{rep['eq1']['counter_parallelogram']:.9g} kg m^2 "
             f"(relative residual {rep['eq1']['relative_residual']:.2e})",
             f"CIM rotation inertia about O: {rep['cim_rotation_inertia']['min']:.6f} .. "
             f"{rep['cim_rotation_inertia']['max']:.6f} kg m^2",
             f"reduced inertia at theta=(45,135) deg: dof1 "
             f"{rep['reduced_inertia_at_actuator']['dof1']:.5f}, dof2 "
             f"{rep['reduced_inertia_at_actuator']['dof2']:.5f} kg m^2 (rotor included)",
             f"moving mass ratio: {rep['moving_mass_ratio']:.3f}",
             f"ground angles gamma: {rep['ground_angle_deg'][0]:.3f}, "
             f"{rep['ground_angle_deg'][1]:.3f} deg; theta_m: {rep['theta_m_deg'][0]:.3f}, "
             f"{rep['theta_m_deg'][1]:.3f} deg"]
    for pose in rep["poses"]:
        lines.append(f"pose theta={pose['theta_deg']} deg -> q=[{pose['q_deg'][0]:.3f}, "
                     f"{pose['q_deg'][1]:.3f}] deg, xy=[{pose['xy_m'][0]:.4f}, "
                     f"{pose['xy_m'][1]:.4f}] m")
    ws = rep["workspace"]
    lines.append(f"workspace x {ws['x_m'][0]:.4f}..{ws['x_m'][1]:.4f} m, "
                 f"y {ws['y_m'][0]:.4f}..{ws['y_m'][1]:.4f} m")
    for dof, c in rep["case_ii_residuals"].items():
        lines.append(f"Case II residuals {dof}: eq9 {c['eq9_kgm']:.3e} kg m, eq10 "
                     f"{c['eq10_kgm']:.3e} kg m, eq11 {c['eq11_kgm2']:.3e}, eq12 "
                     f"{c['eq12_kgm2']:.3e} kg m^2")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="model_report", description=__doc__)
    parser.add_argument("--params", default="superb", help="superb | ds4 | path to a YAML file")
    parser.add_argument("--counter-mass-reading", default="corrected",
                        choices=COUNTER_MASS_READINGS, help="Table I counter-mass reading")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    try:
        params = load_params(args.params, counter_mass_reading=args.counter_mass_reading)
    except ParamsError as exc:
        print(f"model_report: {exc}", file=sys.stderr)
        return 2
    rep = build_report(params)
    print(json.dumps(rep) if args.json else _text(rep))
    return 0


if __name__ == "__main__":
    sys.exit(main())

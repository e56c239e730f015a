"""Thin adapter to the superb_kinematics model: the one place that knows its API.

The analysis needs the tip position and acceleration of a recorded trajectory and the rigid-body
base reactions of a build; both come from superb_kinematics (docs/model.md). Reactions are taken
about the load-cell reference point, the point the load cells report Mz about.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np

G = 9.80665  # m/s^2 per g


class ModelUnavailable(RuntimeError):
    """superb_kinematics (or the part of it the analysis needs) cannot be imported."""


@lru_cache(maxsize=8)
def params(name: str = "superb") -> Any:
    try:
        from superb_kinematics.params import load_params
    except Exception as err:
        raise ModelUnavailable(f"superb_kinematics.params: {err}") from err
    return load_params(name)


def q_from_theta(p: Any, theta: np.ndarray) -> np.ndarray:
    from superb_kinematics.kinematics import q_from_theta as _q

    return _q(p, np.asarray(theta, dtype=float))


def tip_position(p: Any, q: np.ndarray) -> np.ndarray:
    """Tip position (..., 2) in m (base frame) from actuator positions q (..., 2): the position
    part of the forward kinematics (no rates)."""
    try:
        from superb_kinematics.kinematics import theta_from_q
        from superb_kinematics.kinematics import tip_position as _tip
    except Exception as err:
        raise ModelUnavailable(f"superb_kinematics.kinematics: {err}") from err
    return _tip(p, theta_from_q(p, q))


def tip_acceleration(p: Any, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """Tip acceleration (..., 2) in m/s^2 (base frame) from actuator q, qd, qdd (..., 2)."""
    try:
        from superb_kinematics.kinematics import forward_kinematics
    except Exception as err:
        raise ModelUnavailable(f"superb_kinematics.kinematics: {err}") from err
    return forward_kinematics(p, q, qd, qdd).xy_dd


def base_reactions(p: Any, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                   build: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rigid-body (Fx, Fy, Mz) on the base about the load-cell reference point, N and N m."""
    try:
        from superb_kinematics.dynamics import base_reactions as _br
    except Exception as err:
        raise ModelUnavailable(f"superb_kinematics.dynamics: {err}") from err
    return _br(p, q, qd, qdd, build=build, point="load_cells")


def inverse_dynamics(p: Any, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                     build: str) -> np.ndarray:
    from superb_kinematics.dynamics import inverse_dynamics as _id

    return _id(p, q, qd, qdd, build=build)


def load_cell_split(p: Any, fx: np.ndarray, fy: np.ndarray,
                    mz: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Base wrench -> (y cell, x cell at -lever, x cell at +lever) readings, N."""
    from superb_kinematics.dynamics import load_cell_forces

    return load_cell_forces(p, fx, fy, mz)


def x_cell_offset(p: Any) -> float:
    return float(p.load_cells.x_cell_offset)


def cell_range(p: Any) -> float:
    return float(p.load_cells.range_n)

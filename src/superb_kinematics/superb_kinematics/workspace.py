"""Workspace of the Super-B: the box of parallelogram angles given by the joint limits."""

from __future__ import annotations

import numpy as np

from superb_kinematics.kinematics import q_from_theta, singularity_margin, tip_position
from superb_kinematics.params import ModelParams


def in_workspace(params: ModelParams, theta: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """True where theta (..., 2) lies inside the joint limits and away from singularities."""
    theta = np.asarray(theta, dtype=float)
    lim = params.limits
    ok = ((theta[..., 0] >= lim.theta1[0] - tol) & (theta[..., 0] <= lim.theta1[1] + tol)
          & (theta[..., 1] >= lim.theta2[0] - tol) & (theta[..., 1] <= lim.theta2[1] + tol))
    margin = singularity_margin(params, q_from_theta(params, theta)).min(axis=-1)
    return ok & (margin >= lim.min_singularity_margin)


def theta_grid(params: ModelParams, n: int = 101) -> np.ndarray:
    """Regular (n, n, 2) grid of theta over the joint-limit box (rad)."""
    lim = params.limits
    t1 = np.linspace(lim.theta1[0], lim.theta1[1], n)
    t2 = np.linspace(lim.theta2[0], lim.theta2[1], n)
    g1, g2 = np.meshgrid(t1, t2, indexing="ij")
    return np.stack((g1, g2), axis=-1)


def workspace_bounds(params: ModelParams, n: int = 201) -> dict[str, list[float]]:
    """Axis-aligned bounds of the tip workspace (base frame, m): {"x_m": [min, max], "y_m": ...}."""
    xy = tip_position(params, theta_grid(params, n))
    return {"x_m": [float(xy[..., 0].min()), float(xy[..., 0].max())],
            "y_m": [float(xy[..., 1].min()), float(xy[..., 1].max())]}

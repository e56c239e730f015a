"""Kinematics of the Super-B: actuator angles q <-> parallelogram angles theta <-> tip XY.

Frames (docs/model.md):
- Mechanism frame M: the frame of thesis eq. 21-24. Beam i lies along e(theta_i), the tip is at
  L1 e(theta1) + L2 e(theta2). The actuator of DoF 1 sits at P1 = -L4 e(gamma1), that of DoF 2 is
  its mirror image in the y axis. q_k = psi_3thk is the absolute angle of link 3 (from P_k toward
  the coupler joint) in M.
- Base frame B: the frame of eq. 25, M rotated by 180 deg. All XY outputs (tip, forces) are in B.

The inverted four-bars are antiparallelograms on the crossed branch. Their closed form is used:
the coupler joint A of link 1 is the mirror image, in the line O-B, of the parallelogram-branch
solution (B is the link-3 tip). That gives psi1 = 2 atan2(B) - q, smooth everywhere, with exact
first and second derivatives. All functions broadcast over leading axes: q, theta (..., 2).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from superb_kinematics.balance import dof_first_moment
from superb_kinematics.params import ModelParams

TWO_PI = 2.0 * np.pi


class KinematicsError(ValueError):
    """A pose cannot be reached (outside the parallelogram's reach)."""


@dataclass(frozen=True, eq=False)
class Geometry:
    """Constants derived once per parameter set (cached)."""

    lengths: np.ndarray        # (2,) parallelogram L1, L2
    link_offset: np.ndarray    # (2,) psi1_k = theta_k + link_offset_k (link 1 of four-bar k)
    pivots: np.ndarray         # (2, 2) actuator pivot P_k in frame M
    crank: np.ndarray          # (2,) l1 = l3 of each four-bar
    coupler: np.ndarray        # (2,) l2 = l4
    theta_ref: np.ndarray      # (2,) centre of the theta workspace (for angle wrapping)
    q_ref: np.ndarray          # (2,) q at theta_ref


@lru_cache(maxsize=64)
def geometry(params: ModelParams) -> Geometry:
    """Derived kinematic constants of ``params`` (computed once, cached by identity)."""
    L = np.array([params.beams["beam_1"].length, params.beams["beam_2"].length])
    offs = []
    for dof, fb in zip((1, 2), params.four_bars, strict=True):
        if fb.theta_m is not None:  # as built: link 1 welded at theta_m (eq. 24) to its beam
            offs.append(np.pi - fb.theta_m)
            continue
        s = dof_first_moment(params, dof, "balanced")
        offs.append(np.arctan2(s[1], s[0]) + np.pi)
    fb1, fb2 = params.four_bars
    g1, g2 = fb1.ground_angle, fb2.ground_angle
    pivots = np.array([[-fb1.l4 * np.cos(g1), -fb1.l4 * np.sin(g1)],
                       [fb2.l4 * np.cos(g2), -fb2.l4 * np.sin(g2)]])
    lim = params.limits
    theta_ref = np.array([0.5 * (lim.theta1[0] + lim.theta1[1]),
                          0.5 * (lim.theta2[0] + lim.theta2[1])])
    geo = Geometry(lengths=L, link_offset=np.array(offs), pivots=pivots,
                   crank=np.array([fb1.l1, fb2.l1]), coupler=np.array([fb1.l2, fb2.l2]),
                   theta_ref=theta_ref, q_ref=np.zeros(2))
    q_ref = _wrap(_link1_to_crank(geo, theta_ref + geo.link_offset), np.zeros(2))
    object.__setattr__(geo, "q_ref", q_ref)
    return geo


def _wrap(angle: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """Angle wrapped into (centre - pi, centre + pi]."""
    return centre - np.remainder(centre - angle + np.pi, TWO_PI) + np.pi


def _link1_to_crank(geo: Geometry, psi1: np.ndarray) -> np.ndarray:
    """Crossed-branch inverse: link-3 angle q from link-1 angle psi1 (unwrapped)."""
    ax = geo.crank * np.cos(psi1) - geo.pivots[:, 0]
    ay = geo.crank * np.sin(psi1) - geo.pivots[:, 1]
    return 2.0 * np.arctan2(ay, ax) - psi1


@dataclass(frozen=True)
class FourBarState:
    """Angles of both four-bars and their derivatives with respect to their own q_k.

    Every array is (..., 2): index 0 is DoF 1, index 1 DoF 2. ``theta`` = psi1 - link_offset.
    """

    q: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    ddtheta: np.ndarray
    coupler: np.ndarray       # psi2: absolute angle of the coupler, from link-1 joint to link 3
    dcoupler: np.ndarray
    ddcoupler: np.ndarray


def four_bar_state(params: ModelParams, q: np.ndarray, derivatives: bool = True) -> FourBarState:
    """Angles of both inverted four-bars at actuator angles q, with d/dq and d2/dq2."""
    geo = geometry(params)
    q = np.asarray(q, dtype=float)
    px, py = geo.pivots[:, 0], geo.pivots[:, 1]
    l3 = geo.crank
    c, s = np.cos(q), np.sin(q)
    bx = px + l3 * c
    by = py + l3 * s
    beta = np.arctan2(by, bx)
    psi1 = 2.0 * beta - q
    theta = _wrap(psi1 - geo.link_offset, geo.theta_ref)
    if not derivatives:
        z = np.zeros_like(theta)
        return FourBarState(q, theta, z, z, z, z, z)
    # B' = l3 e_perp(q), B'' = -l3 e(q)
    b1x, b1y = -l3 * s, l3 * c
    b2x, b2y = -l3 * c, -l3 * s
    nb2 = bx * bx + by * by
    cr = bx * b1y - by * b1x
    dt = bx * b1x + by * b1y
    dbeta = cr / nb2
    ddbeta = (bx * b2y - by * b2x) / nb2 - 2.0 * dt * cr / (nb2 * nb2)
    dpsi1 = 2.0 * dbeta - 1.0
    ddpsi1 = 2.0 * ddbeta
    # Coupler C = B - A, A = l1 e(psi1)
    l1 = geo.crank
    c1, s1 = np.cos(psi1), np.sin(psi1)
    cx = bx - l1 * c1
    cy = by - l1 * s1
    c1x = b1x + l1 * s1 * dpsi1
    c1y = b1y - l1 * c1 * dpsi1
    c2x = b2x + l1 * (s1 * ddpsi1 + c1 * dpsi1**2)
    c2y = b2y + l1 * (-c1 * ddpsi1 + s1 * dpsi1**2)
    nc2 = cx * cx + cy * cy
    ccr = cx * c1y - cy * c1x
    cdt = cx * c1x + cy * c1y
    psi2 = np.arctan2(cy, cx)
    dpsi2 = ccr / nc2
    ddpsi2 = (cx * c2y - cy * c2x) / nc2 - 2.0 * cdt * ccr / (nc2 * nc2)
    return FourBarState(q, theta, dpsi1, ddpsi1, psi2, dpsi2, ddpsi2)


def theta_from_q(params: ModelParams, q: np.ndarray) -> np.ndarray:
    """Parallelogram angles theta (..., 2) from actuator angles q (..., 2), rad."""
    return four_bar_state(params, q, derivatives=False).theta


def q_from_theta(params: ModelParams, theta: np.ndarray) -> np.ndarray:
    """Actuator angles q (..., 2) from parallelogram angles theta (..., 2), rad."""
    geo = geometry(params)
    theta = np.asarray(theta, dtype=float)
    return _wrap(_link1_to_crank(geo, theta + geo.link_offset), geo.q_ref)


def tip_position(params: ModelParams, theta: np.ndarray) -> np.ndarray:
    """End-effector XY (..., 2) in the base frame (eq. 25): -(L1 e(theta1) + L2 e(theta2))."""
    L = geometry(params).lengths
    theta = np.asarray(theta, dtype=float)
    t1, t2 = theta[..., 0], theta[..., 1]
    x = -(L[0] * np.cos(t1) + L[1] * np.cos(t2))
    y = -(L[0] * np.sin(t1) + L[1] * np.sin(t2))
    return np.stack((x, y), axis=-1)


def theta_from_tip(params: ModelParams, xy: np.ndarray) -> np.ndarray:
    """Parallelogram angles for a tip XY (base frame), on the branch 0 < theta2 - theta1 < pi.

    Raises :class:`KinematicsError` if any point is out of reach.
    """
    L1, L2 = geometry(params).lengths
    xy = np.asarray(xy, dtype=float)
    rx, ry = -xy[..., 0], -xy[..., 1]  # frame M
    rho2 = rx * rx + ry * ry
    cosd = (rho2 - L1 * L1 - L2 * L2) / (2.0 * L1 * L2)
    if not np.all(np.isfinite(cosd)) or np.any(np.abs(cosd) > 1.0):
        raise KinematicsError("tip position out of reach of the parallelogram")
    d = np.arccos(cosd)
    t1 = np.arctan2(ry, rx) - np.arctan2(L2 * np.sin(d), L1 + L2 * np.cos(d))
    theta = np.stack((t1, t1 + d), axis=-1)
    return _wrap(theta, geometry(params).theta_ref)


@dataclass(frozen=True)
class KinematicState:
    """Joint and tip state. XY quantities are in the base frame (eq. 25), SI units."""

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    theta: np.ndarray
    theta_d: np.ndarray
    theta_dd: np.ndarray
    xy: np.ndarray
    xy_d: np.ndarray
    xy_dd: np.ndarray


def _tip_rates(L: np.ndarray, theta: np.ndarray, thd: np.ndarray,
               thdd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    c, s = np.cos(theta), np.sin(theta)
    # xy = -sum L e(theta); xy_d = -sum L thd e_perp; xy_dd = -sum L (thdd e_perp - thd^2 e)
    vx = np.sum(L * thd * s, axis=-1)
    vy = -np.sum(L * thd * c, axis=-1)
    ax = np.sum(L * (thdd * s + thd * thd * c), axis=-1)
    ay = np.sum(L * (-thdd * c + thd * thd * s), axis=-1)
    return np.stack((vx, vy), axis=-1), np.stack((ax, ay), axis=-1)


def forward_kinematics(params: ModelParams, q: np.ndarray, qd: np.ndarray | None = None,
                       qdd: np.ndarray | None = None) -> KinematicState:
    """Full forward kinematics: q, qd, qdd (..., 2) -> theta rates and tip XY, velocity, accel."""
    q = np.asarray(q, dtype=float)
    qd = np.zeros_like(q) if qd is None else np.asarray(qd, dtype=float)
    qdd = np.zeros_like(q) if qdd is None else np.asarray(qdd, dtype=float)
    fs = four_bar_state(params, q)
    thd = fs.dtheta * qd
    thdd = fs.dtheta * qdd + fs.ddtheta * qd * qd
    L = geometry(params).lengths
    v, a = _tip_rates(L, fs.theta, thd, thdd)
    return KinematicState(q, qd, qdd, fs.theta, thd, thdd, tip_position(params, fs.theta), v, a)


def inverse_kinematics(params: ModelParams, xy: np.ndarray, xy_d: np.ndarray | None = None,
                       xy_dd: np.ndarray | None = None) -> KinematicState:
    """Inverse kinematics: tip XY (base frame), velocity, acceleration -> q, qd, qdd."""
    xy = np.asarray(xy, dtype=float)
    theta = theta_from_tip(params, xy)
    q = q_from_theta(params, theta)
    if xy_d is None and xy_dd is None:  # positions only: skip the rate computations
        z = np.zeros_like(q)
        return KinematicState(q, z, z, theta, z, z, xy, z, z)
    xy_d = np.zeros_like(xy) if xy_d is None else np.asarray(xy_d, dtype=float)
    xy_dd = np.zeros_like(xy) if xy_dd is None else np.asarray(xy_dd, dtype=float)
    L = geometry(params).lengths
    # theta rates: solve the 2x2 parallelogram Jacobian d(xy)/d(theta) = [L_k sin, -L_k cos]
    c, s = np.cos(theta), np.sin(theta)
    j11, j12 = L[0] * s[..., 0], L[1] * s[..., 1]
    j21, j22 = -L[0] * c[..., 0], -L[1] * c[..., 1]
    det = j11 * j22 - j12 * j21
    thd = np.stack(((j22 * xy_d[..., 0] - j12 * xy_d[..., 1]) / det,
                    (-j21 * xy_d[..., 0] + j11 * xy_d[..., 1]) / det), axis=-1)
    _, a0 = _tip_rates(L, theta, thd, np.zeros_like(thd))  # centripetal part
    rhs = xy_dd - a0
    thdd = np.stack(((j22 * rhs[..., 0] - j12 * rhs[..., 1]) / det,
                     (-j21 * rhs[..., 0] + j11 * rhs[..., 1]) / det), axis=-1)
    fs = four_bar_state(params, q)
    qd = thd / fs.dtheta
    qdd = (thdd - fs.ddtheta * qd * qd) / fs.dtheta
    return KinematicState(q, qd, qdd, theta, thd, thdd, xy, xy_d, xy_dd)


def jacobian(params: ModelParams, q: np.ndarray) -> np.ndarray:
    """Tip Jacobian d(xy)/dq (..., 2, 2) in the base frame; column k belongs to q_k."""
    fs = four_bar_state(params, q)
    L = geometry(params).lengths
    c, s = np.cos(fs.theta), np.sin(fs.theta)
    col = L * fs.dtheta
    jac = np.empty((*fs.theta.shape[:-1], 2, 2))
    jac[..., 0, :] = col * s
    jac[..., 1, :] = -col * c
    return jac


def singularity_margin(params: ModelParams, q: np.ndarray) -> np.ndarray:
    """Per four-bar (..., 2): min(|sin(coupler - link 1)|, |sin(coupler - link 3)|).

    The first sine vanishes where the actuator loses control of link 1 (the coupler lines up
    with link 1), the second at a dead point (coupler in line with link 3). 1 is best.
    """
    fs = four_bar_state(params, q)
    psi1 = fs.theta + geometry(params).link_offset
    return np.minimum(np.abs(np.sin(fs.coupler - psi1)), np.abs(np.sin(fs.coupler - fs.q)))


def actuator_pivots(params: ModelParams) -> np.ndarray:
    """Actuator pivot positions (2, 2) in the base frame (eq. 25)."""
    return -geometry(params).pivots

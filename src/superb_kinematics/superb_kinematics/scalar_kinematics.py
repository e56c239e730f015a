"""Forward kinematics of one sample in plain ``math``: the per-message path of kinematics_node.

:func:`forward_kinematics_sample` computes what
:func:`superb_kinematics.kinematics.forward_kinematics` computes for a single pose (q, qd, qdd of
both actuators -> theta and its rates, the tip position, velocity and acceleration in the base
frame), with the same formulas in the same order, on Python floats. Each numpy ufunc call on a
2-element array costs about a microsecond of overhead, so for one sample the vectorised function
is mostly overhead; use it for batches, this one per message. The constants come from
:func:`sample_geometry`, derived once per parameter set from
:func:`superb_kinematics.kinematics.geometry`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

from superb_kinematics.kinematics import KinematicsError, geometry
from superb_kinematics.params import ModelParams

_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True, slots=True)
class SampleGeometry:
    """Kinematic constants of one parameter set as floats (m, rad); index 1 is DoF 1, 2 DoF 2."""

    L1: float        # parallelogram beam 1 length
    L2: float        # parallelogram beam 2 length
    px1: float       # actuator pivot P_1 in frame M
    py1: float
    px2: float       # actuator pivot P_2 in frame M
    py2: float
    crank1: float    # l1 = l3 of four-bar 1
    crank2: float    # l1 = l3 of four-bar 2
    offset1: float   # psi1_k = theta_k + offset_k
    offset2: float
    theta_ref1: float  # theta is wrapped into (theta_ref - pi, theta_ref + pi]
    theta_ref2: float


@lru_cache(maxsize=64)
def sample_geometry(params: ModelParams) -> SampleGeometry:
    """The constants of :func:`forward_kinematics_sample` for ``params`` (cached by identity)."""
    geo = geometry(params)
    return SampleGeometry(
        L1=float(geo.lengths[0]), L2=float(geo.lengths[1]),
        px1=float(geo.pivots[0, 0]), py1=float(geo.pivots[0, 1]),
        px2=float(geo.pivots[1, 0]), py2=float(geo.pivots[1, 1]),
        crank1=float(geo.crank[0]), crank2=float(geo.crank[1]),
        offset1=float(geo.link_offset[0]), offset2=float(geo.link_offset[1]),
        theta_ref1=float(geo.theta_ref[0]), theta_ref2=float(geo.theta_ref[1]))


class TipSample(NamedTuple):
    """One forward-kinematics sample: theta (rad, rad/s, rad/s^2) and the tip in the base frame
    (eq. 25) as position (m), velocity (m/s) and acceleration (m/s^2)."""

    theta1: float
    theta2: float
    theta1_d: float
    theta2_d: float
    theta1_dd: float
    theta2_dd: float
    x: float
    y: float
    vx: float
    vy: float
    ax: float
    ay: float


def _crank(px: float, py: float, l3: float, offset: float, theta_ref: float,
           q: float) -> tuple[float, float, float]:
    """theta, d theta/dq, d2 theta/dq2 of one crossed-branch four-bar at actuator angle q."""
    c, s = math.cos(q), math.sin(q)
    bx = px + l3 * c
    by = py + l3 * s
    psi1 = 2.0 * math.atan2(by, bx) - q
    theta = theta_ref - (theta_ref - (psi1 - offset) + math.pi) % _TWO_PI + math.pi
    b1x, b1y = -l3 * s, l3 * c
    b2x, b2y = -l3 * c, -l3 * s
    nb2 = bx * bx + by * by
    if nb2 == 0.0:
        raise KinematicsError("link-3 tip on the four-bar's ground pivot: theta undefined")
    cr = bx * b1y - by * b1x
    dt = bx * b1x + by * b1y
    dbeta = cr / nb2
    ddbeta = (bx * b2y - by * b2x) / nb2 - 2.0 * dt * cr / (nb2 * nb2)
    return theta, 2.0 * dbeta - 1.0, 2.0 * ddbeta


def forward_kinematics_sample(geo: SampleGeometry, q1: float, q2: float, qd1: float = 0.0,
                              qd2: float = 0.0, qdd1: float = 0.0,
                              qdd2: float = 0.0) -> TipSample:
    """Forward kinematics of one sample: actuator angles q (rad), rates qd (rad/s) and
    accelerations qdd (rad/s^2) -> :class:`TipSample`.

    Equals :func:`superb_kinematics.kinematics.forward_kinematics` for every finite input,
    inside the workspace or not, to rounding (numpy's and libm's sin and cos may differ in the
    last bit; the results then differ by a few ulp of the terms summed); like it, it does not check
    the workspace limits (:func:`superb_kinematics.workspace.in_workspace` does). Raises
    :class:`KinematicsError` (a ``ValueError``) if an input is not finite, where the vectorised
    function returns NaN, or if a link-3 tip lies on its ground pivot (possible only if l1 = l4).
    """
    if not (math.isfinite(q1) and math.isfinite(q2) and math.isfinite(qd1)
            and math.isfinite(qd2) and math.isfinite(qdd1) and math.isfinite(qdd2)):
        raise KinematicsError("q, qd and qdd must be finite")
    t1, d1, dd1 = _crank(geo.px1, geo.py1, geo.crank1, geo.offset1, geo.theta_ref1, q1)
    t2, d2, dd2 = _crank(geo.px2, geo.py2, geo.crank2, geo.offset2, geo.theta_ref2, q2)
    thd1, thd2 = d1 * qd1, d2 * qd2
    thdd1 = d1 * qdd1 + dd1 * qd1 * qd1
    thdd2 = d2 * qdd2 + dd2 * qd2 * qd2
    L1, L2 = geo.L1, geo.L2
    c1, s1 = math.cos(t1), math.sin(t1)
    c2, s2 = math.cos(t2), math.sin(t2)
    # xy = -sum L e(theta); xy_d = -sum L thd e_perp; xy_dd = -sum L (thdd e_perp - thd^2 e)
    return TipSample(
        t1, t2, thd1, thd2, thdd1, thdd2,
        -(L1 * c1 + L2 * c2), -(L1 * s1 + L2 * s2),
        L1 * thd1 * s1 + L2 * thd2 * s2,
        -(L1 * thd1 * c1 + L2 * thd2 * c2),
        L1 * (thdd1 * s1 + thd1 * thd1 * c1) + L2 * (thdd2 * s2 + thd2 * thd2 * c2),
        L1 * (-thdd1 * c1 + thd1 * thd1 * s1) + L2 * (-thdd2 * c2 + thd2 * thd2 * s2))
